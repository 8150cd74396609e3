"""The run directory, as one object: :class:`~dirl_cli.run.run.Run` (``run``) creates a
new run (refusing to clobber), opens an existing one (its record checked, its task read
after the trust and integrity checks), verifies, reads and saves it. It is made of
every file and folder of a run (``layout``), its typed record (``record``: the manifest and
edge records, validated on read), atomic writes of JSON, tensors and arrays
(``checkpoint``), what opening someone else's run checks (``integrity``, ``tensorcheck``:
hashes, shapes, ``--trust-code``) and the callbacks that are its only writer
(``callbacks``: RunSaver, TensorBoard); the methods use those pieces for their own files,
every other package goes through ``Run``.

May import: core, spec, graph, predicates, files, envs, task (a run holds a task file).
"""
