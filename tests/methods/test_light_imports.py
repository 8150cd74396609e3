"""The baselines' monitor, robustness and learner are numpy only."""

import subprocess
import sys

HEAVY = ("torch", "gymnasium", "mujoco", "gymnasium_robotics")
MODULES = [
    "dirl_cli.methods.spectrl_monitor",
    "dirl_cli.methods.tltl_robustness",
    "dirl_cli.algos.rollout_ars",
    "dirl_cli.methods.spectrl",
    "dirl_cli.methods.tltl",
]


def test_no_heavy_imports():
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in MODULES)
        + f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
