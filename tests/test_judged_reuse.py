"""The end of training judges the final policy, says so and its result; `dirl eval` with the
same policy, episodes, horizon and seed reuses it (and `--fresh` draws the very same); a
`--plot` that cannot draw is refused before any rollout (issue 18)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

pytest.importorskip("gymnasium")

from tests.conftest import cli

TASK = """env: pointmass
spec: near(3, 0)
train: {episodes_per_edge: 600, steps_per_edge: 15, estimate_episodes: 50}
eval: {episodes: 40, horizon: 30}
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    base = tmp_path_factory.mktemp("judged")
    (base / "t.yaml").write_text(TASK)
    from dirl_cli.lifecycle.train import train
    from dirl_cli.task.config import load_task

    assert train(load_task(base / "t.yaml"), base / "run").complete
    return base / "run"


def test_training_says_it_judges_and_the_result(tmp_path, capsys):
    (tmp_path / "t.yaml").write_text(TASK)
    code, out, err = cli(capsys, "train", tmp_path / "t.yaml", "--out", tmp_path / "r")
    assert code == 0, err
    text = out + err
    assert "judging the final policy on 40 fresh rollouts" in text
    row = json.loads((tmp_path / "r" / "curve.jsonl").read_text().splitlines()[-1])
    assert f"judged: success {row['success']:.3f}" in text and "horizon 30" in text


def test_eval_reuses_the_judged_rollouts_and_fresh_agrees(run, capsys):
    code, out, err = cli(capsys, "eval", run, "--trust-code", "--json")
    assert code == 0, err
    reused = json.loads(out)
    assert reused["reused_from_training"] is True
    code, out, err = cli(capsys, "eval", run, "--trust-code", "--json", "--fresh")
    fresh = json.loads(out)
    assert fresh["reused_from_training"] is False
    for k in ("success_rate", "successes", "episodes", "horizon", "per_edge", "ci95"):
        assert reused[k] == fresh[k], k
    code, out, _ = cli(capsys, "eval", run, "--trust-code", "--seed", "3", "--json")
    assert json.loads(out)["reused_from_training"] is False  # another seed: drawn anew
    code, out, _ = cli(capsys, "eval", run, "--trust-code", "--episodes", "7", "--json")
    assert json.loads(out)["reused_from_training"] is False


def test_eval_reuse_ignores_a_row_that_does_not_add_up(run, capsys, tmp_path):
    import shutil

    d = tmp_path / "run"
    shutil.copytree(run, d)
    rows = (d / "curve.jsonl").read_text().splitlines()
    row = json.loads(rows[-1])
    row["success"] = 1.0
    row["stage_reached"] = [40, 0]
    (d / "curve.jsonl").write_text("\n".join([*rows[:-1], json.dumps(row)]) + "\n")
    code, out, _ = cli(capsys, "eval", d, "--trust-code", "--json")
    assert code == 0 and json.loads(out)["reused_from_training"] is False


def test_eval_plot_refused_before_any_rollout(run, capsys, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import hashlib
    import shutil

    code, _, err = cli(capsys, "eval", run, "--trust-code", "--plot", tmp_path / "p.png")
    assert code == 0 and (tmp_path / "p.png").stat().st_size > 0, err  # drawn on (x, y)
    d = tmp_path / "run"
    shutil.copytree(run, d)
    env = d / "env.yaml"
    env.write_text(
        "".join(line for line in env.read_text().splitlines(True) if not line.startswith("plot:"))
    )
    m = json.loads((d / "manifest.json").read_text())
    m["env_sha256"] = hashlib.sha256(env.read_bytes()).hexdigest()
    m["env"]["plot"] = None
    (d / "manifest.json").write_text(json.dumps(m))
    import dirl_cli.lifecycle.evaluate as ev

    calls = []
    real = ev.rollout
    monkeypatch.setattr(ev, "rollout", lambda *a, **k: calls.append(1) or real(*a, **k))
    t = time.perf_counter()
    code, _, err = cli(capsys, "eval", d, "--trust-code", "--plot", tmp_path / "q.png")
    assert code == 1 and calls == [] and "add `plot: {x: DIM, y: DIM}`" in err, err
    assert err.strip().count("\n") == 0 and time.perf_counter() - t < 30


def test_show_plot_without_render_is_one_line(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    root = Path(__file__).resolve().parents[1]
    env = tmp_path / "pm.yaml"
    env.write_text(
        "kind: gymnasium\nenv_id: dirl_cli.examples.pointmass:PointMassEnv\n"
        "predicates: dirl_cli.examples.pointmass.predicates\n"
    )
    code, _, err = cli(capsys, "show", env, "--plot", tmp_path / "x.png")
    assert code == 1
    assert err.strip().count("\n") == 0 and "Traceback" not in err
    assert "`plot: {x: DIM, y: DIM}`" in err
    code, _, err = cli(
        capsys,
        "show",
        root / "specs" / "pointmass" / "two-goals.yaml",
        "--plot",
        tmp_path / "y.png",
    )
    assert code == 0 and (tmp_path / "y.png").stat().st_size > 0, err
