"""Methods: a specification -> learning problems -> a final policy. One registry.

A *method* decides which learning problems a spec poses and how their policies combine
(DiRL: one problem per edge of the abstract graph, chosen by a lazy Dijkstra search, and
a path policy). A *learner* (:mod:`dirl_cli.algos`) solves one problem. Methods are
looked up by name in :data:`METHODS` (``train.method:`` in a task file, ``dirl train
--method``), imported only when used.

Adding a method (SPECTRL, TLTL, QRM/CRM/HRM, R-avi ...) is one file ``methods/NAME.py``
defining a class that satisfies :class:`~dirl_cli.methods.base.Method`, and one line in :data:`dirl_cli.core.registry.METHODS`.
Its settings, if it has any, are a config dataclass (``train.NAME: {...}`` in a task file)
whose fields declare their ranges with :mod:`dirl_cli.files.dataclass_yaml`;
``config.load_task`` fills
and checks it, and the method reads it as ``ctx.task.method_config``.
"""

from dirl_cli.core.registry import METHODS, MethodEntry, method

__all__ = ["METHODS", "MethodEntry", "method"]
