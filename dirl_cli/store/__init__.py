"""The edge store: DiRL edge policies kept across runs, addressed by their key. ``keys.py``
writes an edge's inputs down and hashes them (canonical JSON, the seed words of its random
streams, code digests, a world's identity, :class:`EdgeKey`); ``records.py`` is the record
format and its checks (:class:`StoredEdge`, bounds, file headers, the log reader);
``locks.py`` the lock per key; ``edge_store.py`` the store itself (:class:`EdgeStore`: its
folder, reading a record checked in full, writing one atomically); ``maintenance.py`` what
``dirl store ls``, ``du`` and ``gc`` do. It imports only core, spec, graph, files, envs,
algos and run (a record's policy class is its learner's, through ``core.registry``); this
face re-exports what methods, the CLI, tests and benchmarks use."""

from dirl_cli.store.edge_store import ENV_VAR, MARKER, OFF, EdgeStore, Refused, default_dir
from dirl_cli.store.keys import (
    EDGE_VERSION,
    STATE_FIELDS,
    EdgeKey,
    canonical,
    code_digest,
    digest,
    key_words,
    make_key,
    world_identity,
)
from dirl_cli.store.locks import STALE_S, lock_is_held, remove_stale_lock
from dirl_cli.store.maintenance import (
    TEMP_GRACE_S,
    Cleaned,
    Listed,
    collect,
    dir_size,
    list_records,
    parse_age,
)
from dirl_cli.store.records import (
    FILES,
    FORMAT,
    MAX_LOG_BYTES,
    MAX_RECORD_BYTES,
    MAX_WALL_S,
    TRAIN_STEPS_FACTOR,
    StoredEdge,
)

__all__ = [
    "EDGE_VERSION",
    "ENV_VAR",
    "FILES",
    "FORMAT",
    "MARKER",
    "MAX_LOG_BYTES",
    "MAX_RECORD_BYTES",
    "MAX_WALL_S",
    "OFF",
    "STALE_S",
    "STATE_FIELDS",
    "TEMP_GRACE_S",
    "TRAIN_STEPS_FACTOR",
    "Cleaned",
    "EdgeKey",
    "EdgeStore",
    "Listed",
    "Refused",
    "StoredEdge",
    "canonical",
    "code_digest",
    "collect",
    "default_dir",
    "digest",
    "dir_size",
    "key_words",
    "list_records",
    "lock_is_held",
    "make_key",
    "parse_age",
    "remove_stale_lock",
    "world_identity",
]
