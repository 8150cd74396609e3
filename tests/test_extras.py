"""An optional extra that is not installed never ends a command in a traceback.

Each extra's modules are made unimportable in a child process (an import hook, as
tests/test_torch_free.py blocks torch). A command that only *also* draws (``dirl sweep``,
``dirl compare``) does its work and skips the plots with one line saying how to get them;
a command asked for what the extra makes (``--plot``, ``--format onnx``, ``--backend
ray``, a Fetch task) refuses in one line naming ``pip install "dirl[EXTRA]"``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

BLOCKER = """import sys
BLOCKED = {blocked!r}
class _Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{{name}} is blocked in this test")
        return None
sys.meta_path.insert(0, _Blocked())
"""

TASK = f"""name: tiny
env: {ROOT / "envs" / "rooms9.yaml"}
spec: reach(1, 0)
train: {{episodes_per_edge: 300, estimate_episodes: 20}}
eval: {{episodes: 5, horizon: 40}}
"""


def run_without(tmp_path: Path, blocked: tuple[str, ...], *args) -> subprocess.CompletedProcess:
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(BLOCKER.format(blocked=blocked))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    return subprocess.run(
        [sys.executable, "-m", "dirl_cli", *map(str, args)],
        capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300,
    )  # fmt: skip


def refused_in_one_line(p: subprocess.CompletedProcess, extra: str) -> bool:
    return (
        p.returncode == 1
        and "Traceback" not in p.stderr
        and p.stderr.startswith("error: ")
        and p.stderr.count("\n") == 1
        and f'pip install "dirl[{extra}]"' in p.stderr
    )


@pytest.fixture
def task(tmp_path) -> Path:
    (tmp_path / "tiny.yaml").write_text(TASK)
    return tmp_path / "tiny.yaml"


def test_without_matplotlib_sweep_and_compare_skip_their_plots(tmp_path, task):
    no_plot = ("matplotlib",)
    common = ["--seeds", "0", "--backend", "serial", "--eval-episodes", "5"]
    p = run_without(tmp_path, no_plot, "sweep", task, *common, "--out", tmp_path / "sw")
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert 'plots skipped: matplotlib is not installed; pip install "dirl[plot]"' in p.stderr
    assert (tmp_path / "sw" / "results.csv").is_file() and not list((tmp_path / "sw").glob("*.png"))
    cmp = tmp_path / "cmp"
    p = run_without(tmp_path, no_plot, "compare", task, "--methods", "dirl", *common, "--out", cmp)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert 'pip install "dirl[plot]"' in p.stderr and (cmp / "curves.csv").is_file()
    assert not list(cmp.glob("*.png"))
    p = run_without(tmp_path, no_plot, "compare", "--plot", "--out", cmp)
    assert refused_in_one_line(p, "plot"), p.stderr
    run = next((tmp_path / "sw" / "runs").iterdir())
    p = run_without(tmp_path, no_plot, "eval", run, "--episodes", "3", "--plot", tmp_path / "e.png")
    assert refused_in_one_line(p, "plot"), p.stderr
    p = run_without(tmp_path, no_plot, "show", "rooms9", "--plot", tmp_path / "w.png")
    assert refused_in_one_line(p, "plot"), p.stderr


def test_without_onnx_an_onnx_export_is_refused_in_one_line(tmp_path, task):
    from dirl_cli.lifecycle.train import train
    from dirl_cli.task.config import load_task

    run = tmp_path / "run"
    train(load_task(task), run)
    p = run_without(tmp_path, ("onnx", "onnxruntime"), "export", run, "--format", "onnx")
    assert refused_in_one_line(p, "onnx"), p.stderr
    assert not (run / "export").exists()
    p = run_without(tmp_path, ("onnx", "onnxruntime"), "export", run, "--verify", "1")
    assert p.returncode == 0 or refused_in_one_line(p, "onnx"), p.stderr  # TorchScript


def test_without_ray_the_ray_backend_is_refused_in_one_line(tmp_path, task):
    args = ["sweep", task, "--seeds", "0", "--out", tmp_path / "ray"]
    p = run_without(tmp_path, ("ray",), *args, "--backend", "ray")
    assert refused_in_one_line(p, "ray"), p.stderr
    p = run_without(tmp_path, ("ray",), *args, "--eval-episodes", "5", "--no-plots")
    assert p.returncode == 0 and "backend process" in p.stdout, p.stderr  # the default falls back


def test_without_mujoco_a_fetch_task_is_refused_in_one_line(tmp_path):
    blocked = ("mujoco", "gymnasium_robotics")
    task = ROOT / "specs" / "fetch" / "pick-and-place-static.yaml"
    p = run_without(tmp_path, blocked, "train", task, "--out", tmp_path / "run")
    assert refused_in_one_line(p, "fetch"), p.stderr
    assert not (tmp_path / "run").exists()
    p = run_without(tmp_path, blocked, "show", "fetch", "--plot", tmp_path / "f.png")
    assert "Traceback" not in p.stderr and p.returncode in (0, 1), p.stderr


def test_an_installed_but_broken_extra_is_one_line_not_a_traceback(tmp_path, task):
    """matplotlib found (find_spec) but failing to import, as one built for another numpy:
    `dirl compare` skips its plots naming the import's error, `--plot` refuses in one line."""
    broken = tmp_path / "broken" / "matplotlib"
    broken.mkdir(parents=True)
    (broken / "__init__.py").write_text(
        'raise ImportError("numpy.core.multiarray failed to import")\n'
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(broken.parent), str(ROOT)])}

    def run(*args) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "dirl_cli", *map(str, args)],
            capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300,
        )  # fmt: skip

    cmp = tmp_path / "cmp"
    common = ["--seeds", "0", "--backend", "serial", "--eval-episodes", "5"]
    p = run("compare", task, "--methods", "dirl", *common, "--out", cmp)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert "plots skipped: matplotlib is installed but does not import (ImportError:" in p.stderr
    assert (cmp / "curves.csv").is_file() and not list(cmp.glob("*.png"))
    p = run("compare", "--plot", "--out", cmp)
    assert refused_in_one_line(p, "plot") and "does not import" in p.stderr, p.stderr
