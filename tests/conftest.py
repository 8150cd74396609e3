"""Helpers the tests share: the CLI in a child process, a Ctrl-C at a curve point, tiny
tasks (a file, or a shipped task with a method's small settings), a Python that cannot
import torch, and what a fresh Python imports."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from dirl_cli.run.callbacks import TrainCallback

ROOT = Path(__file__).resolve().parents[1]
PHI2 = ROOT / "specs" / "rooms9" / "phi2.yaml"
HEAVY = ("torch", "gymnasium", "mujoco", "gymnasium_robotics", "ray", "matplotlib")


@pytest.fixture(autouse=True)
def _no_default_edge_store(monkeypatch):
    """No test writes to the user's cache, and none reuses another's edges: the default edge
    store is off (``DIRL_STORE=off``, inherited by child processes); a test that wants a
    store passes ``--store`` (or sets ``DIRL_STORE``) itself."""
    monkeypatch.setenv("DIRL_STORE", "off")


def dirl(
    *args: Any, cwd: Path | None = None, env: dict | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """``python -m dirl_cli ARGS`` in the repository (or ``cwd``), output captured."""
    return subprocess.run(
        [sys.executable, "-m", "dirl_cli", *map(str, args)],
        capture_output=True, text=True, cwd=cwd or ROOT, env=env, timeout=timeout,
    )  # fmt: skip


RUN_COMMANDS = {
    "eval": ["eval", "{run}", "--episodes", "5"],
    "export": ["export", "{run}", "--verify", "0"],
    "graph": ["graph", "{run}", "--format", "json"],
    "resume": ["train", "--resume", "{run}", "--quiet"],
}
"""The commands that open a run directory (``{run}``: its path), as ``cli`` arguments."""


def cli(capsys: Any, *args: Any) -> tuple[int, str, str]:
    """Run ``dirl ARGS`` in this process: (exit code, stdout, stderr)."""
    from dirl_cli.cli import app

    try:
        app([str(a) for a in args])
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err


class StopAfter(TrainCallback):
    """Ctrl-C at the n-th call of ``event``, a :class:`TrainCallback` hook (``on_curve``:
    after the n-th curve point, saved by then; ``on_edge_end``, ``on_start`` ...)."""

    def __init__(self, n: int = 1, event: str = "on_curve"):
        if not callable(getattr(TrainCallback, event, None)):
            raise ValueError(f"TrainCallback has no hook `{event}`")
        self.n, self.seen = n, 0
        setattr(self, event, self._count)

    def _count(self, *args: Any, **kwargs: Any) -> None:
        self.seen += 1
        if self.seen == self.n:
            raise KeyboardInterrupt


class TrainedEdges(TrainCallback):
    """Records the key of every edge a run starts training (not one read from the run or
    the edge store), in order; a retry starts its edge again."""

    def __init__(self):
        self.keys: list[str] = []

    def on_edge_start(self, edge, budget, cached):
        if not cached:
            self.keys.append(edge.key)


def write_task(
    path: Path,
    train: dict[str, Any],
    *,
    spec: str = "reach(2, 0) or reach(0, 2)",
    evaluate: dict[str, Any] | None = None,
    **more: Any,
) -> Path:
    """A small task file named ``tiny`` in 9 rooms at ``path``, with ``train`` and ``eval``
    sections as given (and any other top-level keys)."""
    doc = {"name": "tiny", "env": str(ROOT / "envs" / "rooms9.yaml"), "spec": spec,
           "train": train, "eval": evaluate or {"episodes": 50, "horizon": 60}, **more}  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def tiny_task(method: str, settings: dict[str, Any], seed: int = 0, task_file: Path = PHI2):
    """A shipped task (9-rooms phi2) trained by ``method`` with its settings changed by
    ``settings``."""
    from dirl_cli.lifecycle.train import override
    from dirl_cli.task.config import load_task

    task = override(load_task(task_file), method=method, seed=seed)
    cfg = dataclasses.replace(task.method_config, **settings)
    return dataclasses.replace(task, method_config=cfg)


def evaluate_run(run_dir: Path, episodes: int, seed: int = 0, **kwargs: Any):
    """``dirl eval``'s result for a run directory (its simulator closed afterwards)."""
    from dirl_cli.lifecycle.evaluate import evaluate, load_run

    run = load_run(run_dir)
    try:
        return evaluate(run, episodes, seed=seed, **kwargs)
    finally:
        run.close()


TORCH_BLOCKER = """import sys
class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            sys.stderr.write(f"TORCH-IMPORT-ATTEMPT {name}\\n")
            raise ImportError(f"torch is blocked in this test ({name})")
        return None
sys.meta_path.insert(0, _NoTorch())
"""


def no_torch_env(tmp_path: Path) -> dict[str, str]:
    """Environment variables under which Python cannot import torch (an attempt writes
    ``TORCH-IMPORT-ATTEMPT`` to stderr); checked before it is returned."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(TORCH_BLOCKER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    probe = subprocess.run(
        [sys.executable, "-c", "import torch"], capture_output=True, text=True, env=env
    )
    assert probe.returncode != 0 and "TORCH-IMPORT-ATTEMPT" in probe.stderr  # the blocker works
    return env


def imported_heavy(modules: list[str], heavy: tuple[str, ...] = HEAVY) -> list[str]:
    """The packages of ``heavy`` that importing ``modules`` in a fresh Python imports."""
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in modules)
        + f"print(','.join(m for m in {heavy!r} if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    return [m for m in out.stdout.strip().split(",") if m]
