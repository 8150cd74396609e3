"""The lazy Dijkstra search of DiRL (paper, Algorithm 1) and the path policy."""
