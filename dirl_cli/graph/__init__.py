"""Abstract graphs (paper, Section 3 and appendix "Reduction to Abstract Reachability")."""

from dirl_cli.graph.abstract import AbstractGraph, Always, Edge, Safety, Then, Vertex
from dirl_cli.graph.build import build_graph

__all__ = ["AbstractGraph", "Always", "Edge", "Safety", "Then", "Vertex", "build_graph"]
