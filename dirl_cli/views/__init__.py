"""What a person reads of a world or a run besides the numbers: a world's text map
(``worldview``) and a run's or a comparison's self-contained HTML page (``report``).

May import: every library package (not cli).
"""
