"""The trust model covers every env kind: any env-file field its definition declares as
naming code (``code_field``: a gym id with a module part, a predicates module, the toy
kind's ``plugin``) is refused from a run folder without `--trust-code`, before anything is
imported. A marker module creates a file when imported; no command may create it.
(tests/envs/test_kind_conformance.py runs the check over every declared field of every
kind.)"""

from __future__ import annotations

import sys

import pytest

pytest.importorskip("torch")

from dirl_cli.config import load_task
from dirl_cli.envs.registry import ENV_KINDS
from dirl_cli.train import train
from tests.envs import toy_world
from tests.test_run_integrity import (
    COMMANDS,
    ROOT,
    cli,
    manifest,
    rehash,
    save_manifest,
)

TASK = f"""name: tiny
env: {ROOT / "envs" / "rooms9.yaml"}
spec: reach(1, 0)
train: {{episodes_per_edge: 600, estimate_episodes: 20}}
eval: {{episodes: 5, horizon: 40}}
"""

ENVS = {
    "fetch": ("kind: fetch\ngym_id: {mod}:FetchPickAndPlace-v4\n", "`gym_id` makes it import module `{mod}`"),
    "gymnasium": ("kind: gymnasium\nenv_id: {mod}:Env\npredicates: {mod}\n", "imports module `{mod}` and calls `Env`"),
    "rooms": ("kind: rooms\ngrid: [3, 3]\nentry_point: {mod}:Rooms\n", "unknown key `entry_point`"),
    "toy": ("kind: toy\nplugin: {mod}:Thing\n", "`plugin` makes it import module `{mod}`"),
}  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def toy_registered():
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(ENV_KINDS, toy_world.KIND, toy_world.ENTRY)  # a kind added by one entry
        yield


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    base = tmp_path_factory.mktemp("trust")
    (base / "tiny.yaml").write_text(TASK)
    assert train(load_task(base / "tiny.yaml"), base / "run").complete
    return base / "run"


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("kind", list(ENVS))
def test_no_env_kind_imports_code_from_a_foreign_run(
    run, tmp_path, monkeypatch, capsys, kind, command
):
    import shutil

    mod = f"dirl_marker_{kind}_{command}"
    marker = tmp_path / "MARKER"
    (tmp_path / f"{mod}.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    d = tmp_path / "run"
    shutil.copytree(run, d)
    text, words = ENVS[kind]
    (d / "env.yaml").write_text(text.format(mod=mod))
    if kind != "rooms":  # the attacker records the env and the hashes of what they wrote
        from dirl_cli.config import load_env_file
        from dirl_cli.dataclass_yaml import to_plain

        env = load_env_file(d / "env.yaml")
        m = manifest(d)
        m["env"] = {"kind": env.kind, **to_plain(env)}
        save_manifest(d, m)
    rehash(d)
    code, _, err = cli(capsys, *[a.format(run=d) for a in COMMANDS[command]])
    assert code == 1 and not marker.exists() and mod not in sys.modules, err
    assert words.format(mod=mod) in err, err
    if kind != "rooms":
        assert f"`kind: {kind}`" in err and "pass --trust-code" in err, err
