"""`import dirl_cli`, and everything in dirl_cli.spec and dirl_cli.graph, stay light; the
package's own imports form no circle."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import HEAVY, imported_heavy

PACKAGE = Path(__file__).resolve().parents[1] / "dirl_cli"


LIGHT = {
    "the package": ["dirl_cli"],
    "spec and graph": [
        "dirl_cli.spec",
        "dirl_cli.spec.ast",
        "dirl_cli.spec.parser",
        "dirl_cli.spec.printer",
        "dirl_cli.spec.semantics",
        "dirl_cli.graph",
        "dirl_cli.graph.abstract",
        "dirl_cli.graph.build",
        "dirl_cli.graph.dot",
        "dirl_cli.graph.semantics",
        "dirl_cli.graph.render",
    ],
    "task files, the search": ["dirl_cli.task.config", "dirl_cli.planning.dijkstra"],
    "predicates": [
        "dirl_cli.predicates",
        "dirl_cli.predicates.program",
        "dirl_cli.predicates.bind",
        "dirl_cli.predicates.fetch",
    ],
    "catalog and views": [
        "dirl_cli.task.catalog", "dirl_cli.task.defaults", "dirl_cli.envs.rooms.worldview", "dirl_cli.methods.diagnose"
    ],
    "commands": ["dirl_cli.cli"],
    "sweeps, DiRL, ARS": [
        "dirl_cli.sweep", "dirl_cli.cli.sweep", "dirl_cli.methods.dirl", "dirl_cli.algos.ars"
    ],
    "the rooms world": [
        "dirl_cli.envs.rooms.sim", "dirl_cli.envs.rooms.predicates", "dirl_cli.envs.rooms.abilities"
    ],
    "the Fetch modules (MuJoCo only when stepped)": [
        "dirl_cli.envs.fetch", "dirl_cli.predicates.fetch", "dirl_cli.algos.td3"
    ],
    "SPECTRL and TLTL (numpy)": [
        "dirl_cli.methods.spectrl_monitor",
        "dirl_cli.methods.tltl_robustness",
        "dirl_cli.algos.rollout_ars",
        "dirl_cli.methods.spectrl",
        "dirl_cli.methods.tltl",
    ],
    "reward machines": ["dirl_cli.rm", "dirl_cli.rm.build", "dirl_cli.rm.step", "dirl_cli.rm.dot"],
}  # fmt: skip
"""Groups of modules that import none of HEAVY (torch, gymnasium, mujoco, ray, matplotlib)."""


@pytest.mark.parametrize("group", sorted(LIGHT))
def test_no_heavy_imports(group):
    heavy = imported_heavy(LIGHT[group])
    assert heavy == [], f"{group}: {LIGHT[group]} imported {heavy}"


def test_graph_of_a_gymnasium_task_builds_no_env():
    """`dirl graph TASK --dot` needs only the spec: no gymnasium, no mujoco, no env built."""
    code = (
        "import sys\n"
        "from dirl_cli.cli import app\n"
        "try:\n"
        "    app(['graph', 'specs/pointmass/two-goals.yaml', '--dot'])\n"
        "except SystemExit as e:\n"
        "    assert not e.code, e.code\n"
        f"heavy = [m for m in {HEAVY!r} if m in sys.modules]\n"
        "print('HEAVY=' + ','.join(heavy))\n"
    )
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root
    )
    assert "digraph" in out.stdout
    assert out.stdout.strip().endswith("HEAVY="), out.stdout.splitlines()[-1]


@pytest.mark.parametrize(
    "module",
    [
        "dirl_cli.lifecycle.evaluate",
        "dirl_cli.task.bind",
        "dirl_cli.export",
        "dirl_cli.cli.graph",
        "dirl_cli.cli.export",
    ],
)
def test_readers_do_not_import_the_trainer(module):
    code = f"import sys\nimport {module}\nprint('dirl_cli.lifecycle.train' in sys.modules)\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", f"{module} imports dirl_cli.lifecycle.train"


def _modules() -> dict[str, Path]:
    out = {}
    for f in PACKAGE.rglob("*.py"):
        parts = list(f.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f
    return out


def _imports(mods: dict[str, Path]) -> dict[str, set[tuple[str, bool]]]:
    """Each module's imports of dirl_cli modules: (module, at module level?)."""
    out: dict[str, set[tuple[str, bool]]] = {}
    for name, f in mods.items():
        tree = ast.parse(f.read_text(), str(f))
        top = {id(n) for n in tree.body}
        found = out.setdefault(name, set())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                assert node.level == 0, f"{f}:{node.lineno}: relative import"
                targets = [
                    f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in mods else node.module
                    for a in node.names
                ]
            else:
                continue
            for t in targets:
                if t.split(".")[0] != "dirl_cli":
                    continue
                while t not in mods:  # `dirl_cli.x.name` -> the module dirl_cli.x
                    t = t.rsplit(".", 1)[0]
                if t != name:
                    found.add((t, id(node) in top))
    return out


def _cycle(adj: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph, or None (depth-first search for a back edge)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        state[u] = 1
        stack.append(u)
        for v in sorted(adj.get(u, ())):
            if state.get(v) == 1:
                return [*stack[stack.index(v) :], v]
            if v not in state and (c := visit(v)) is not None:
                return c
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(adj):
        if u not in state and (c := visit(u)) is not None:
            return c
    return None


def _layer(module: str) -> str:
    """A subpackage (dirl_cli.envs) or a top-level module (dirl_cli.__main__)."""
    return ".".join(module.split(".")[:2])


_BELOW_METHODS = {"core", "spec", "graph", "predicates", "rm", "files", "envs", "algos",
                  "planning", "plots", "run", "task", "store"}  # fmt: skip
ALLOWED: dict[str, set[str]] = {
    "core": set(),
    "spec": {"core"},
    "graph": {"core", "spec"},
    "predicates": {"core", "spec"},
    "files": {"core", "spec"},
    "rm": {"core", "spec", "graph", "predicates"},
    "envs": {"core", "spec", "graph", "predicates", "files"},
    "examples": {"core", "predicates", "envs"},
    "algos": {"core", "spec", "files", "envs"},
    "planning": {"core", "spec", "graph", "predicates", "envs", "algos"},
    "plots": {"core", "spec", "graph", "predicates", "files", "envs"},
    "task": {"core", "spec", "graph", "predicates", "files", "envs", "algos"},
    "run": {"core", "spec", "graph", "predicates", "files", "envs", "task"},
    "store": {"core", "spec", "graph", "files", "envs", "algos", "run"},
    "methods": _BELOW_METHODS - {"methods"},
    "lifecycle": _BELOW_METHODS | {"methods"},
    "export": _BELOW_METHODS | {"methods", "lifecycle"},
    "sweep": _BELOW_METHODS | {"methods", "lifecycle"},
    "views": _BELOW_METHODS | {"methods", "lifecycle", "export", "sweep"},
    "cli": _BELOW_METHODS | {"methods", "lifecycle", "export", "sweep", "views"},
    "__main__": {"cli"},
}
"""The arrows between dirl_cli's packages, lowest first: a package imports only those it
names here (docs/architecture.md draws them). A new package needs its line."""


def test_cycle_finder_finds_cycles():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_imports_form_a_dag():
    """No circle among the files (module-level and function-level imports alike), nor
    among the subpackages and top-level modules (a function-level import counts too)."""
    imports = _imports(_modules())
    assert "dirl_cli.export.torchscript" in imports  # the scan sees the package
    files = {m: {t for t, _ in ts} for m, ts in imports.items()}
    assert _cycle(files) is None, " -> ".join(_cycle(files) or [])
    layers: dict[str, set[str]] = {}
    for m, ts in files.items():
        layers.setdefault(_layer(m), set()).update(_layer(t) for t in ts if _layer(t) != _layer(m))
    assert _cycle(layers) is None, " -> ".join(_cycle(layers) or [])


def test_packages_import_only_the_allowed_arrows():
    """Every import between two packages (module-level or in a function) is an arrow of
    ALLOWED, the table itself is a DAG, and dirl_cli's root holds only the package's face
    and its entry point."""
    assert _cycle({k: set(v) for k, v in ALLOWED.items()}) is None
    root = sorted(f.name for f in PACKAGE.glob("*.py"))
    assert root == ["__init__.py", "__main__.py"], root
    wrong = []
    for m, ts in _imports(_modules()).items():
        src = m.split(".")[1] if m != "dirl_cli" else "dirl_cli"
        assert src == "dirl_cli" or src in ALLOWED, f"{m}: package {src} has no line in ALLOWED"
        for t, _ in ts:
            dst = t.split(".")[1] if t != "dirl_cli" else "dirl_cli"
            # the face (``__version__`` only) is imported before any submodule anyway
            if dst != src and "dirl_cli" not in (src, dst) and dst not in ALLOWED[src]:
                wrong.append(f"{m} imports {t} ({src} -> {dst} is not allowed)")
    assert not wrong, "\n".join(sorted(wrong))


def test_spec_and_graph_import_no_heavy_package_anywhere():
    """Not even in a function: every import in dirl_cli/spec and dirl_cli/graph, read from
    the source (the subprocess test above sees module-level imports only)."""
    for sub in ("spec", "graph"):
        for f in (PACKAGE / sub).rglob("*.py"):
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                names = (
                    [a.name for a in node.names]
                    if isinstance(node, ast.Import)
                    else [node.module or ""]
                    if isinstance(node, ast.ImportFrom)
                    else []
                )
                for n in names:
                    assert n.split(".")[0] not in HEAVY, f"{f}:{node.lineno} imports {n}"
                    assert not n.startswith(
                        ("dirl_cli.envs", "dirl_cli.algos", "dirl_cli.export")
                    ), f"{f}:{node.lineno} imports {n} (a higher layer)"


def test_export_imports_neither_the_trainer_nor_a_simulator():
    code = (
        "import sys, dirl_cli.export, dirl_cli.plots\n"
        "print(','.join(m for m in ('dirl_cli.lifecycle.train', 'gymnasium', 'mujoco') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"dirl_cli.export imported {out.stdout.strip()}"


# ------------------------------------------------------------------ entry points

# the functions of a registry module that import what its table names, and the table
# fields they import; entry points a registry *resolves* count as imports of its callers
_RESOLVERS = {
    ("dirl_cli.core.registry", "method"): "method classes",
    ("dirl_cli.envs.registry", "make_sim"): "simulators",
    ("dirl_cli.envs.registry", "predicate_registry"): "predicates",
    ("dirl_cli.envs.registry", "check_env_file"): "file checks",
    ("dirl_cli.envs.registry", "check_env"): "build checks",
    ("dirl_cli.envs.abilities", "get"): "world abilities",
    ("dirl_cli.envs.registry", "run_plotter"): "run plots",
}
_ENTRY_METHODS = {"create": "method classes", "config_class": "configs", "learn_fn": "learners"}

# (module, kind of entry point) left out of the graph, each with why; every one must still
# be there (test_known_entry_point_cycles_are_still_there), so a fixed one is removed here
KNOWN_CYCLES: dict[tuple[str, str], str] = {}


def _entry_targets() -> dict[str, set[str]]:
    """What each kind of entry point resolves to: the modules named by the registries."""
    from dirl_cli.core.registry import LEARNERS, METHODS
    from dirl_cli.envs.registry import ENV_KINDS

    def mod(ref: str | None) -> set[str]:
        return {ref.partition(":")[0]} if ref else set()

    out: dict[str, set[str]] = {}
    for e in METHODS.values():
        out.setdefault("method classes", set()).update(mod(e.cls))
        out.setdefault("configs", set()).update(mod(e.config))
    for e in LEARNERS.values():
        out.setdefault("learners", set()).update(mod(e.learn))
        out["configs"].update(mod(e.config))
    for k in ENV_KINDS.values():
        out.setdefault("simulators", set()).update(mod(k.sim))
        out.setdefault("predicates", set()).update(mod(k.predicates))
        out.setdefault("file checks", set()).update(mod(k.check_file))
        out.setdefault("build checks", set()).update(mod(k.check_built))
        for ref in k.abilities.values():
            out.setdefault("world abilities", set()).update(mod(ref))
        out.setdefault("run plots", set()).update(mod(k.plot_run))
    return out


def _entry_edges(mods: dict[str, Path], known: bool = False) -> dict[str, set[str]]:
    """module -> the modules it imports through a registry's entry points: a call of a
    resolving function (``registry.method``, ``envs.registry.make_sim`` ...) or of an entry's
    ``create`` / ``config_class`` / ``learn_fn``, anywhere in the module; without
    ``known``, not those of :data:`KNOWN_CYCLES`."""
    targets = _entry_targets()
    out: dict[str, set[str]] = {}
    for name, f in mods.items():
        if name in ("dirl_cli.core.registry", "dirl_cli.envs.registry"):
            continue  # the tables themselves: their callers resolve
        tree = ast.parse(f.read_text(), str(f))
        local = {
            a.asname or a.name: _RESOLVERS[node.module, a.name]
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom)
            for a in node.names
            if (node.module, a.name) in _RESOLVERS
        }
        kinds = set()
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            fn = node.func
            if isinstance(fn, ast.Name) and fn.id in local:
                kinds.add(local[fn.id])
            elif isinstance(fn, ast.Attribute) and fn.attr in _ENTRY_METHODS:
                kinds.add(_ENTRY_METHODS[fn.attr])
        if not known:
            kinds = {k for k in kinds if (name, k) not in KNOWN_CYCLES}
        found = {t for k in kinds for t in targets[k] if t in mods and t != name}
        if found:
            out[name] = found
    return out


def test_entry_points_are_seen():
    """The scan finds the resolvers this test depends on (a renamed one would hide edges)."""
    edges = _entry_edges(_modules())
    assert "dirl_cli.task.method_config" in edges["dirl_cli.task.config"]
    assert "dirl_cli.methods.dirl" in edges["dirl_cli.lifecycle.train"]
    assert "dirl_cli.envs.rooms.sim" in edges["dirl_cli.task.bind"]
    assert "dirl_cli.algos.ars" in edges["dirl_cli.methods.edges"]


def _graph(known: bool = False) -> dict[str, set[str]]:
    mods = _modules()
    files = {m: {t for t, _ in ts} for m, ts in _imports(mods).items()}
    for m, ts in _entry_edges(mods, known).items():
        files.setdefault(m, set()).update(ts)
    return files


def test_known_entry_point_cycles_are_still_there():
    """Each allowance of KNOWN_CYCLES still names a resolver that closes a circle."""
    mods = _modules()
    with_known, without = _entry_edges(mods, known=True), _entry_edges(mods)
    for (module, kind), why in KNOWN_CYCLES.items():
        extra = with_known.get(module, set()) - without.get(module, set())
        assert extra, f"{module} resolves no {kind} any more: remove it from KNOWN_CYCLES"
        graph = _graph()
        graph[module] = graph.get(module, set()) | extra
        assert _cycle(graph), f"{module} -> {kind} closes no circle: remove it ({why})"


def test_imports_and_entry_points_form_a_dag():
    """No circle among the files when an entry point a module resolves (a method, learner,
    config class, simulator ... named by a registry) counts as an import of that module:
    a lazy import is still an import, and a circle through it is a layering error."""
    files = _graph()
    assert _cycle(files) is None, " -> ".join(_cycle(files) or [])


@pytest.mark.parametrize(
    "method", sorted(__import__("dirl_cli.core.registry").core.registry.METHODS)
)
def test_loading_a_task_imports_no_method(method, tmp_path):
    """`config.load_task` of a rooms task whose train.method is METHOD, in a fresh
    process: no module of dirl_cli.methods, no binding or training, nothing heavy."""
    src = (PACKAGE.parent / "specs" / "rooms9" / "phi2.yaml").read_text()
    task = tmp_path / "specs" / "rooms9" / "t.yaml"
    task.parent.mkdir(parents=True)
    task.write_text(src.replace("train:\n", f"train:\n  method: {method}\n", 1))
    code = (
        "import sys\n"
        "from dirl_cli.task.config import load_task\n"
        f"t = load_task({str(task)!r})\n"
        f"assert t.train.method == {method!r}, t.train.method\n"
        "bad = [m for m in sys.modules if m.startswith('dirl_cli.methods')\n"
        "       or m in ('dirl_cli.task.bind', 'dirl_cli.lifecycle.train')\n"
        f"       or m.split('.')[0] in {HEAVY!r}]\n"
        "print(','.join(sorted(bad)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"loading a {method} task imported {out.stdout.strip()}"
