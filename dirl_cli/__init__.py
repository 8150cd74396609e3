"""dirl: learn control policies from SPECTRL specifications with DiRL.

Importing this package is cheap: it pulls in neither torch, gymnasium nor mujoco.
The packages, lowest first (docs/architecture.md draws their arrows): ``core`` (errors,
limits, the method and learner tables), ``spec`` (text -> AST, semantics), ``graph`` (AST ->
abstract graph), ``files`` (hostile files read safely), ``predicates`` and ``envs`` (worlds
and what they can do), ``algos`` (learners), ``planning`` (the lazy Dijkstra search),
``run`` (the run directory), ``task`` (task files bound to their world), ``store`` (the edge
store), ``methods`` (DiRL and the baselines), ``lifecycle`` (train, evaluate), then
``export``, ``sweep``, ``views`` and ``cli``.
"""

__version__ = "0.1.0"


def _quiet_robotics_notice() -> None:
    """gymnasium-robotics prints a four-line notice about its Adroit environments' rewards
    on import (from ``farama_notifications``), in every command and worker that imports it,
    however it is imported (a plugin id, a user's factory); no dirl world uses Adroit, so
    that notice is dropped before it is read. Nothing else of that package changes."""
    try:
        from farama_notifications import notifications
    except Exception:  # not installed: nothing to quiet
        return
    versions = notifications.get("gymnasium_robotics")
    if isinstance(versions, dict):
        for v in [v for v, text in versions.items() if "Adroit" in str(text)]:
            del versions[v]


_quiet_robotics_notice()
