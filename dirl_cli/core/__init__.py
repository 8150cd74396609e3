"""The ground floor every package may use: dirl's exceptions (``errors``), the limits every
entry point shares (``limits``), the plain-data tables of methods and learners
(``registry``: names -> ``module:attr`` references, imported only when used), optional
extras (``extras``), interval statistics (``stats``) and the marking of env fields that
name code (``codefields``).

May import: nothing of dirl_cli (tests/test_imports.py, ``ALLOWED``).
"""
