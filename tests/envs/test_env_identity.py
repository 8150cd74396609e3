"""A run of an env file without `name:` reopens in every run command (issue 18).

The env is named after its file's stem at training; the run's copy is `env.yaml`, so the
copy must carry that name, and a run written before it did is read with the manifest's.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("torch")  # export

from dirl_cli.envs.identity import named_env_text
from dirl_cli.lifecycle.train import train
from dirl_cli.task.config import load_env_file, load_task
from tests.conftest import RUN_COMMANDS
from tests.conftest import cli as run_cli

ROOT = Path(__file__).resolve().parents[2]

ROOMS_ENV = "kind: rooms\ngrid: [3, 3]\n"
GYM_ENV = (
    "# a point mass, no name\nkind: gymnasium\nenv_id: dirl_cli.examples.pointmass:PointMassEnv\n"
    "predicates: dirl_cli.examples.pointmass.predicates\n"
)
WORLDS = {
    "rooms": (ROOMS_ENV, "reach(1, 0)", []),
    "gymnasium": (GYM_ENV, "near(3, 0)", ["--trust-code"]),
}
TASK = """env: ../envs/{stem}.yaml
spec: {spec}
train: {{episodes_per_edge: 600, steps_per_edge: 15, estimate_episodes: 20}}
eval: {{episodes: 10, horizon: 40}}
seed: 1
"""
COMMANDS = RUN_COMMANDS


def cli(capsys, *args) -> tuple[int, str]:
    """``dirl ARGS`` in this process: (exit code, stdout and stderr together)."""
    code, out, err = run_cli(capsys, *args)
    return code, out + err


@pytest.fixture(scope="module", params=sorted(WORLDS))
def unnamed_run(request, tmp_path_factory):
    env_text, spec, flags = WORLDS[request.param]
    base = tmp_path_factory.mktemp(f"unnamed-{request.param}")
    (base / "envs").mkdir()
    (base / "specs").mkdir()
    (base / "envs" / "maze-of-mine.yaml").write_text(env_text)
    (base / "specs" / "task.yaml").write_text(TASK.format(stem="maze-of-mine", spec=spec))
    task = load_task(base / "specs" / "task.yaml")
    assert task.env.name == "maze-of-mine"
    run = base / "run"
    assert train(task, run).complete
    return run, flags


def test_the_copy_carries_the_name(unnamed_run):
    run, _ = unnamed_run
    assert load_env_file(run / "env.yaml").name == "maze-of-mine"
    assert json.loads((run / "manifest.json").read_text())["env"]["name"] == "maze-of-mine"


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_reopens(unnamed_run, command, capsys, tmp_path):
    run, flags = unnamed_run
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    args = [a.format(run=copy) for a in COMMANDS[command]] + flags
    if command == "export":
        args += ["--output", str(tmp_path / "policy.pt")]
    code, text = cli(capsys, *args)
    assert code == 0, text
    assert "not the environment" not in text


def test_a_run_copied_without_its_name_still_reopens(unnamed_run, capsys, tmp_path):
    """A run written before the copy carried the name: its manifest's name is the identity."""
    run, flags = unnamed_run
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    text = (copy / "env.yaml").read_text()
    (copy / "env.yaml").write_text(
        "".join(line for line in text.splitlines(keepends=True) if not line.startswith("name:"))
    )
    m = json.loads((copy / "manifest.json").read_text())
    import hashlib

    m["env_sha256"] = hashlib.sha256((copy / "env.yaml").read_bytes()).hexdigest()
    (copy / "manifest.json").write_text(json.dumps(m))
    code, out = cli(capsys, "eval", copy, "--episodes", "5", *flags)
    assert code == 0, out


@pytest.mark.parametrize(
    "text",
    [
        "kind: rooms\ngrid: [2, 2]\n",
        "# c\n\n---\nkind: rooms\ngrid: [2, 2]\n",
        "{kind: rooms, grid: [2, 2]}\n",
        "kind: rooms\nname:\ngrid: [2, 2]\n",
    ],
)
def test_named_env_text_keeps_the_mapping(text, tmp_path):
    out = named_env_text(text, "my world")
    p = tmp_path / "env.yaml"
    p.write_text(out)
    env = load_env_file(p)
    assert env.name == "my world" and env.grid == (2, 2)
    assert named_env_text(out, "other") == out  # a named file is copied as it is


def test_missing_env_path_is_clean_with_a_hint(tmp_path, capsys):
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs" / "maze5.yaml").write_text(ROOMS_ENV)
    (tmp_path / "specs").mkdir()
    task = tmp_path / "specs" / "t.yaml"
    task.write_text("env: ../envs/maze25.yaml\nspec: reach(1, 0)\n")
    code, text = cli(capsys, "check", task)
    assert code == 1
    line = text.strip().splitlines()[0]
    assert "envs/../envs" not in line and ".yaml.yaml" not in line
    assert str(tmp_path / "envs" / "maze25.yaml") in line and "maze5.yaml" in line
