"""The run directory: every file and folder of a run (``layout``), its typed record
(``record``: the manifest and edge records, validated on read), atomic writes of JSON,
tensors and arrays (``checkpoint``), what opening someone else's run checks
(``integrity``, ``tensorcheck``: hashes, shapes, ``--trust-code``) and the callbacks that
are its only writer (``callbacks``: RunSaver, TensorBoard).

May import: core, files, graph, envs.
"""
