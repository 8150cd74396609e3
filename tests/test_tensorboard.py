"""``dirl train --tensorboard DIR``: the event files, read back with TensorBoard's own
reader, hold exactly the run's curve files (``curve.jsonl``; DiRL's ``logs/*.jsonl`` and
the search's estimates in ``manifest.json``) for DiRL, QRM and SPECTRL on a tiny rooms task;
without the extra, one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dirl_cli.cli import app
from dirl_cli.run.checkpoint import read_manifest

pytest.importorskip("tensorboard")

from tensorboard.backend.event_processing.event_accumulator import (
    EventAccumulator,
)

ROOT = Path(__file__).resolve().parents[1]
TINY = {
    "dirl": {"episodes_per_edge": 300, "estimate_episodes": 20},
    "qrm": {"qrm": {"env_steps": 600, "eval_every": 200, "eval_episodes": 5,
                    "learning_starts": 100, "train_every": 100, "gradient_steps": 5,
                    "hidden": [8, 8]}},
    "spectrl": {"spectrl": {"iterations": 4, "eval_every": 2, "eval_episodes": 10,
                            "directions": 4, "top": 2}},
}  # fmt: skip


def train_with_tb(tmp_path: Path, method: str) -> tuple[Path, dict[str, list]]:
    doc = {"env": str(ROOT / "envs" / "rooms9.yaml"), "spec": "reach(2, 0); reach(2, 2)",
           "name": f"tb-{method}",
           "train": {"method": method, "ars": {"directions": 4, "top": 2}, **TINY[method]},
           "eval": {"episodes": 5}, "seed": 1}  # fmt: skip
    task = tmp_path / "task.yaml"
    task.write_text(yaml.safe_dump(doc, sort_keys=False))
    run, tb = tmp_path / f"run-{method}", tmp_path / "tb"
    try:
        app(["train", str(task), "--out", str(run), "-q", "--tensorboard", str(tb)])
    except SystemExit as e:
        assert e.code in (0, None)
    assert (tb / run.name).is_dir()  # the run's name is the TensorBoard run
    acc = EventAccumulator(str(tb / run.name), size_guidance={"scalars": 0})
    acc.Reload()
    scalars = {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}
    return run, scalars


def f32(x) -> float:
    return float(np.float32(x))


def curve_rows(run: Path) -> list[dict]:
    return [json.loads(line) for line in (run / "curve.jsonl").read_text().splitlines()]


def check_curve(run: Path, scalars: dict[str, list]) -> None:
    rows = curve_rows(run)
    assert rows
    assert scalars["curve/success"] == [(r["env_steps"], f32(r["success"])) for r in rows]
    assert scalars["curve/ci95/low"] == [(r["env_steps"], f32(r["ci95"][0])) for r in rows]
    assert scalars["curve/ci95/high"] == [(r["env_steps"], f32(r["ci95"][1])) for r in rows]
    assert scalars["curve/episodes"] == [(r["env_steps"], f32(r["episodes"])) for r in rows]


@pytest.mark.parametrize("method", ["qrm", "spectrl"])
def test_baseline_curves_equal_curve_jsonl(tmp_path, method):
    run, scalars = train_with_tb(tmp_path, method)
    check_curve(run, scalars)
    assert len(curve_rows(run)) > 1  # a curve, env steps on x
    assert not [t for t in scalars if t.startswith(("edge ", "search/"))]


def test_dirl_edge_curves_equal_logs_and_search_estimates(tmp_path):
    run, scalars = train_with_tb(tmp_path, "dirl")
    check_curve(run, scalars)  # the judged success and its interval
    m = read_manifest(run)
    assert m.status == "complete" and len(m.edges) >= 2
    for rec in m.edges.values():
        assert not rec.retries
        rows = [json.loads(x) for x in (run / rec.log).read_text().splitlines()]
        tag = f"edge u{rec.src}->u{rec.dst}"
        for field in ("success_rate", "mean_return", "closest", "sigma_r", "iteration"):
            assert scalars[f"{tag}/{field}"] == [(r["env_steps"], f32(r[field])) for r in rows]
        # the search's estimate of the edge and its interval, once, when it was learned
        (est,) = scalars[f"search/{tag}"]
        assert est[1] == f32(rec.estimate)
        assert scalars[f"search/{tag}/low"][0][1] == f32(rec.ci95[0])
        assert scalars[f"search/{tag}/high"][0][1] == f32(rec.ci95[1])
    assert scalars["search/vertex u0"] == [(0, 1.0)]  # the start vertex, before any step
    (path,) = scalars["search/path"]
    assert path == (m.total_env_steps, f32(m.path_lower_bound))


def test_without_the_extra_one_line(tmp_path, monkeypatch, capsys):
    import dirl_cli.core.extras as extras

    real = extras.missing
    monkeypatch.setattr(extras, "missing", lambda *ms: [m for m in ms if m == "tensorboard"]
                        or real(*ms))  # fmt: skip
    task = ROOT / "specs" / "rooms9" / "phi1.yaml"
    with pytest.raises(SystemExit) as e:
        app(["train", str(task), "--out", str(tmp_path / "r"), "--tensorboard", str(tmp_path)])
    err = capsys.readouterr().err
    assert e.value.code == 1 and err.count("\n") == 1, err
    assert 'pip install "dirl[tensorboard]"' in err and not (tmp_path / "r").exists()


@pytest.mark.parametrize("command", ["sweep", "compare"])
def test_sweep_and_compare_pass_it_to_every_job(tmp_path, command):
    doc = {"env": str(ROOT / "envs" / "rooms9.yaml"), "spec": "reach(2, 0)", "name": "tbs",
           "train": {"ars": {"directions": 4, "top": 2}, **TINY["dirl"]},
           "eval": {"episodes": 5}, "seed": 1}  # fmt: skip
    task = tmp_path / "task.yaml"
    task.write_text(yaml.safe_dump(doc, sort_keys=False))
    out, tb = tmp_path / "out", tmp_path / "tb"
    try:
        app([command, str(task), "--seeds", "0,1", "--out", str(out), "--backend", "serial",
             "--no-store", "-q", "--tensorboard", str(tb), "--methods", "dirl"])  # fmt: skip
    except SystemExit as e:
        assert e.code in (0, None)
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == 2 and sorted(p.name for p in tb.iterdir()) == runs
    for name in runs:
        acc = EventAccumulator(str(tb / name))
        acc.Reload()
        rows = curve_rows(out / "runs" / name)
        got = [(e.step, e.value) for e in acc.Scalars("curve/success")]
        assert got == [(r["env_steps"], f32(r["success"])) for r in rows]
