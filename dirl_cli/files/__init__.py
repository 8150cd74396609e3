"""Hostile files read safely: bounded YAML with positions and alias budgets (``yamlio``,
``alias_budget``), bounded JSON (``jsonio``), typed dataclasses filled from YAML with
declared ranges and located errors (``dataclass_yaml``, ``checks``), path text
(``paths``) and a spec's place in its file (``specpos``).

May import: core, spec.
"""
