"""Hostile inputs through the real `dirl` entry point (issues 9 and 19): `dirl check`, `dirl
train`, `dirl graph [--rm]`, `dirl compare --plot` on foreign folders and `dirl compare` /
`dirl sweep` argument vectors (stopped before any job runs).

The default run checks a slice of the generated inputs in process and a few in
subprocesses; ``pytest -m fuzz tests/fuzz`` runs the full set (``DIRL_FUZZ_N``, default
10,000; ``DIRL_FUZZ_REPORT=path.json`` writes the tally).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import warnings

import pytest
import yaml

from tests.fuzz import generate, runner

SLICE = 300
MAX_RSS_MIB = 1024


def _assert_clean(tally: runner.Tally) -> None:
    bad = [f"seed {o.seed} ({o.kind}): {o.problem}" for o in tally.bad]
    assert not bad, "\n".join(bad[:10])
    assert tally.peak_rss_mib < MAX_RSS_MIB, tally.summary()


def test_generator_is_deterministic_and_covers_every_class():
    assert generate.case(7) == generate.case(7)
    kinds = {generate.case(s).kind for s in range(len(generate.CLASSES))}
    assert kinds == {c.__name__ for c in generate.CLASSES}
    step = len(generate.CLASSES)
    mutated = {generate.case(s).files.get("envs/mutant.yaml") for s in range(1, 100 * step, step)}
    assert len(mutated) > 10  # mutations differ


_FRESH_SLICE = """
import json, sys
from pathlib import Path
from tests.fuzz import runner
seeds = [int(x) for x in sys.argv[2].split(",") if x] if "," in sys.argv[2] else range(int(sys.argv[2]))
tally = runner.run_many(seeds, runner.workspace(Path(sys.argv[1])))
bad = [f"seed {o.seed} ({o.kind}): {o.problem}" for o in tally.bad]
print(json.dumps({"bad": bad, "summary": tally.summary()}))
"""


def _fresh_slice(where, seeds: str) -> dict:
    """The inputs ``seeds`` (a count, or seeds joined by commas) in a fresh process."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    where.mkdir(parents=True, exist_ok=True)
    out = subprocess.run(
        [sys.executable, "-c", _FRESH_SLICE, str(where), seeds],
        capture_output=True, text=True, cwd=root, timeout=1200,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_fuzz_slice_through_dirl_check(tmp_path):
    """The slice in a fresh process of its own, so that its peak memory is its own (a
    process's peak only grows: in the test process it would be every earlier test's).

    Twice in about fifteen clean-clone CI runs the slice's peak passed 1 GiB (1024.1 and
    1027.2 MiB) where it is 210-230 MiB otherwise, not reproduced since. A peak over the
    bound runs the inputs that raised it most again, alone, in a fresh process: if they
    pass the bound again, the test fails naming them; if not, it warns with both peaks and
    the rises (docs/benchmarks.md, "The fuzz slice's memory bound")."""
    got = _fresh_slice(tmp_path / "slice", str(SLICE))
    assert not got["bad"], "\n".join(got["bad"][:10])
    s = got["summary"]
    if s["peak_rss_mib"] >= MAX_RSS_MIB:
        seeds = ",".join(str(r["seed"]) for r in s["largest_rises_mib"]) + ","
        again = _fresh_slice(tmp_path / "again", seeds)["summary"]
        detail = json.dumps({"slice": {k: s[k] for k in ("peak_rss_mib", "largest_rises_mib")},
                             "alone": {k: again[k] for k in ("peak_rss_mib", "largest_rises_mib")}})  # fmt: skip
        assert again["peak_rss_mib"] < MAX_RSS_MIB, (
            f"the inputs that raised the peak do it alone: {detail}"
        )
        warnings.warn(
            f"the fuzz slice's peak RSS passed {MAX_RSS_MIB} MiB, its inputs alone did not: {detail}",
            stacklevel=2,
        )
    assert s["max_cpu_seconds"] < runner.HANG_S
    assert 0 < s["accepted"] < SLICE  # the slice both passes and refuses inputs
    for name, k in s["by_class"].items():
        assert k["refused"] > 0, name


@pytest.mark.parametrize(
    "seed", [k for k, c in enumerate(generate.CLASSES) if c is not generate.argv]
)
def test_fuzz_subprocess(tmp_path, seed):
    """One input of each class through the installed console entry point in a subprocess
    (not the argument vectors: an accepted one would start its jobs)."""
    cases = runner.workspace(tmp_path)
    seed += len(generate.CLASSES) * 17  # inputs the in-process slice does not cover first
    c = generate.case(seed)
    target = generate.write(c, cases / "c")
    env = {**os.environ, "PYTHONPATH": str(generate.ROOT)}
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "dirl_cli", *runner.case_args(c, target, cases / "c")],
        capture_output=True,
        text=True,
        errors="replace",
        timeout=60,
        env=env,
        cwd=generate.ROOT,
    )
    assert time.monotonic() - t0 < 60
    assert r.returncode in (0, 1), r.stderr
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    assert "\x1b" not in r.stderr + r.stdout  # no escape sequence reaches the terminal


_OK = re.compile(r"^ok .*: env \S+ \(rooms\), \d+ vertices, (\d+) edges", re.M)


def _shrunk(path):
    """The accepted task file with a tiny training budget (ARS, 4 directions, 8 units)."""
    from dirl_cli.files.yamlio import load_yaml

    data = load_yaml(path).data
    train = data.get("train") or {}
    ars = train.get("ars") or {}
    ars.update(directions=2, top=1, hidden=[8], check_episodes=10)
    train.update(algo="ars", ars=ars, estimate_episodes=10, steps_per_edge=10)
    train.pop("td3", None)
    data["train"] = train
    data.pop("eval", None)
    path.write_text(yaml.safe_dump(data), encoding="utf-8")


def train_accepted(seeds, cases, limit: int) -> list[str]:
    """Run `dirl train` (budget-shrunk) on up to ``limit`` accepted rooms task files; returns
    the problems."""
    problems, trained = [], 0
    for s in seeds:
        c = generate.case(s)
        target = generate.write(c, cases / f"t{s}")
        code, out, _, problem = runner.run_cli(["check", str(target)])
        m = _OK.search(out)
        if code != 0 or problem or not m or int(m.group(1)) > 8 or target.suffix != ".yaml":
            continue
        _shrunk(target)
        code, out, err, problem = runner.run_cli(
            [
                "train",
                str(target),
                "--out",
                str(cases / f"run{s}"),
                "--episodes-per-edge",
                "8",
                "--quiet",
            ],
            hang_s=120,
        )
        if problem or code not in (0, 1):
            problems.append(f"seed {s}: {problem or code} {err[-300:]}")
        trained += 1
        if trained == limit:
            break
    assert trained == limit, f"only {trained} accepted rooms tasks to train"
    return problems


def test_fuzz_train_on_accepted_inputs(tmp_path):
    cases = runner.workspace(tmp_path)
    seeds = range(1, 500 * len(generate.CLASSES), len(generate.CLASSES))  # mutated shipped files
    assert not train_accepted(seeds, cases, limit=2)


def _report(summary: dict) -> None:
    if os.environ.get("DIRL_FUZZ_REPORT"):
        with open(os.environ["DIRL_FUZZ_REPORT"], "w") as f:
            json.dump(summary, f, indent=2)


@pytest.mark.fuzz
def test_fuzz_full(tmp_path):
    """``DIRL_FUZZ_N`` inputs from seed ``DIRL_FUZZ_START`` (default 0: shards of one run
    take disjoint ranges), then ``dirl train`` on ``DIRL_FUZZ_TRAIN`` (default 20) accepted
    rooms tasks."""
    n = int(os.environ.get("DIRL_FUZZ_N", "10000"))
    start = int(os.environ.get("DIRL_FUZZ_START", "0"))
    n_train = int(os.environ.get("DIRL_FUZZ_TRAIN", "20"))
    cases = runner.workspace(tmp_path)
    t0 = time.monotonic()
    tally = runner.Tally()
    for lo in range(start, start + n, 500):  # the report is rewritten as the run goes
        runner.run_many(range(lo, min(start + n, lo + 500)), cases, tally)
        _report({**tally.summary(), "wall_seconds": round(time.monotonic() - t0, 1)})
    step = len(generate.CLASSES)
    train_problems = (
        train_accepted(range(1, 10_000 * step, step), cases, limit=n_train) if n_train else []
    )
    summary = {
        **tally.summary(),
        "seeds": [start, start + n],
        "wall_seconds": round(time.monotonic() - t0, 1),
        "trained": n_train,
        "train_problems": train_problems,
        "peak_rss_mib": round(max(tally.peak_rss_mib, runner.rss_mib()), 1),
    }
    _report(summary)
    print(json.dumps(summary, indent=2))
    _assert_clean(tally)
    assert summary["peak_rss_mib"] < MAX_RSS_MIB
    assert not train_problems


def test_generator_reaches_every_setting_of_the_task_file():
    """Every field of the train, eval, learner and method config classes gets a hostile value
    within the full run's seeds (``DIRL_FUZZ_N``'s default, 10,000), a new field included."""
    from dataclasses import fields

    from dirl_cli.core.registry import LEARNERS, METHODS
    from dirl_cli.task.config import EvalConfig, TrainConfig

    classes = {"train": TrainConfig, "eval": EvalConfig}
    classes |= {f"train.{n}": e.config_class() for n, e in (LEARNERS | METHODS).items() if e.config}
    want = {(sec, f.name) for sec, cls in classes.items() for f in fields(cls) if f.init}
    want.add(("", "seed"))
    assert ("train.ars", "giveup_window") in want and ("train", "edge_retries") in want
    step, k = len(generate.CLASSES), generate.CLASSES.index(generate.adversarial_number)
    written = set()
    for seed in range(k, 10_000, step):
        text = generate.case(seed).files.get("num.yaml")
        if text is None:
            continue  # an env file
        tail = text.split("\n", 2)[2]  # after `env:` and `spec:`
        m = re.fullmatch(r"train:\n  (?:algo|method): (\S+)\n  \1:\n    (\w+): .*\n", tail, re.S)
        if m:
            written.add((f"train.{m[1]}", m[2]))
        elif m := re.fullmatch(r"(train|eval):\n  (\w+): .*\n", tail, re.S):
            written.add((m[1], m[2]))
        else:
            m = re.fullmatch(r"(\w+): .*\n", tail, re.S)
            written.add(("", m[1]))
    assert want <= written, sorted(want - written)
    assert written <= want, sorted(written - want)  # no setting the config refuses by name
