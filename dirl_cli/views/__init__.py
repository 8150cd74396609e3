"""What a person reads of a world or a run besides the numbers: a run's or a comparison's
self-contained HTML page (``report``) and what random rollouts of a new world show
(``probe``, ``dirl probe``).

May import: every library package (not cli).
"""
