"""The edge store (a step of splitting it: all of it is still ``edge_store.py``; this face
re-exports its public names so callers keep ``from dirl_cli.store import EdgeStore``)."""

from dirl_cli.store.edge_store import *  # noqa: F403
from dirl_cli.store.edge_store import fcntl, shutil  # noqa: F401
