"""dirl: learn control policies from SPECTRL specifications with DiRL.

Importing this package is cheap: it pulls in neither torch, gymnasium nor mujoco.
The layers, lowest first: ``spec`` (text -> AST, semantics), ``graph`` (AST -> abstract
graph), ``predicates`` and ``envs`` (worlds), ``algos`` (edge learners), ``planning``
(the lazy Dijkstra search), then ``train``/``evaluate``/``checkpoint``/``export`` and ``cli``.
"""

__version__ = "0.1.0"
