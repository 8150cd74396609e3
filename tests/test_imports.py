"""`import dirl_cli`, and everything in dirl_cli.spec and dirl_cli.graph, stay light."""

import subprocess
import sys

import pytest

HEAVY = ("torch", "gymnasium", "mujoco", "gymnasium_robotics")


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
        ["dirl_cli.catalog", "dirl_cli.defaults", "dirl_cli.worldview", "dirl_cli.diagnose"],
        ["dirl_cli.cli"],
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
