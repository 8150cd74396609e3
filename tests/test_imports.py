"""`import dirl_cli`, and everything in dirl_cli.spec and dirl_cli.graph, stay light."""

import subprocess
import sys

import pytest

HEAVY = ("torch", "gymnasium", "mujoco", "gymnasium_robotics", "ray", "matplotlib")


@pytest.mark.parametrize(
    "modules",
    [
        ["dirl_cli"],
        [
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
        ["dirl_cli.config", "dirl_cli.planning.dijkstra", "dirl_cli.predicates.rooms"],
        ["dirl_cli.sweep", "dirl_cli.cli.sweep", "dirl_cli.methods.dirl", "dirl_cli.algos.ars"],
    ],
)
def test_no_heavy_imports(modules):
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in modules)
        + f"heavy = [m for m in {HEAVY!r} if m in sys.modules]\n"
        + "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{modules} imported {out.stdout.strip()}"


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
    ["dirl_cli.evaluate", "dirl_cli.bind", "dirl_cli.export", "dirl_cli.cli.graph", "dirl_cli.cli.export"],
)
def test_readers_do_not_import_the_trainer(module):
    code = f"import sys\nimport {module}\nprint('dirl_cli.train' in sys.modules)\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", f"{module} imports dirl_cli.train"
