"""Reward machines import neither torch nor gymnasium nor mujoco."""

import subprocess
import sys

HEAVY = ("torch", "gymnasium", "mujoco", "gymnasium_robotics")
MODULES = ["dirl_cli.rm", "dirl_cli.rm.build", "dirl_cli.rm.step", "dirl_cli.rm.dot"]


def test_no_heavy_imports():
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in MODULES)
        + f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
