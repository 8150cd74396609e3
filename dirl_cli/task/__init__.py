"""Task and env files: a task file -> a typed :class:`~dirl_cli.task.config.TaskConfig`
(``config``, the methods' settings in ``method_config``, env files in ``envfile``, the
measured defaults of a world in ``defaults``), the shipped worlds and tasks
(``catalog``), the starter file of ``dirl init`` (``starter``), a task bound to its world
(``bind``: spec, graph, compiled predicates, a lazy simulator), its rollouts judged by the spec (``rollouts``) and its subgoals that
no state satisfies (``regions``).

May import: core, files, spec, graph, predicates, envs, algos (learner settings).
"""
