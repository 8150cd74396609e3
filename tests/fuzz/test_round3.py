"""Issue 33's hostile inputs (tests/fuzz/round3.py): every field of the gymnasium, rooms and
Fetch env kinds through `dirl check`, and damaged edge store records and run directories
(bytes, JSON edits, FIFOs, self links, hard links out, 3 GiB sparse files) through `dirl
store ls/du/gc`, `dirl eval`, `graph`, `export` and `train --resume`.

The default run checks a slice; ``pytest -m fuzz tests/fuzz/test_round3.py`` runs
``DIRL_FUZZ_R3_N`` inputs (default 5,000) from ``DIRL_FUZZ_R3_START`` and writes the tally
to ``DIRL_FUZZ_R3_REPORT`` when set.
"""

from __future__ import annotations

import json
import os

import pytest

from tests.fuzz import round3, runner

SLICE = 70
MAX_RSS_MIB = 1024


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("r3")
    return runner.workspace(tmp), round3.templates(tmp)


def _assert_clean(tally: runner.Tally, before_mib: float = 0.0) -> None:
    """No bad outcome; the process's peak RSS under 1 GiB, or (in a test session whose
    earlier tests raised the peak already) less than 512 MiB above where it was."""
    bad = [f"seed {o.seed} ({o.kind}): {o.problem}" for o in tally.bad]
    assert not bad, "\n".join(bad[:10])
    peak = tally.peak_rss_mib
    assert peak < MAX_RSS_MIB or peak - before_mib < MAX_RSS_MIB / 2, tally.summary()


def test_the_generator_is_deterministic_and_covers_every_class():
    assert round3.case(11).args == round3.case(11).args
    kinds = {round3.case(s).kind for s in range(100)}
    assert kinds == {"gym_env", "rooms_env", "store_record", "run_dir", "fetch_env"}


def test_round3_slice(prepared):
    cases, tmpl = prepared
    before = runner.rss_mib()
    tally = round3.run_many(range(SLICE), cases, tmpl)
    _assert_clean(tally, before)
    s = tally.summary()
    assert s["max_cpu_seconds"] < runner.HANG_S
    for name in ("gym_env", "rooms_env", "run_dir"):  # a damaged store is listed: exit 0
        assert s["by_class"][name]["refused"] > 0, s


@pytest.mark.fuzz
def test_round3_full(prepared):
    cases, tmpl = prepared
    n = int(os.environ.get("DIRL_FUZZ_R3_N", "5000"))
    start = int(os.environ.get("DIRL_FUZZ_R3_START", "0"))
    tally = round3.run_many(range(start, start + n), cases, tmpl)
    report = os.environ.get("DIRL_FUZZ_R3_REPORT")
    if report:
        doc = {**tally.summary(), "bad": [f"{o.seed} {o.kind}: {o.problem}" for o in tally.bad]}
        with open(report, "w") as f:
            json.dump(doc, f, indent=1)
    _assert_clean(tally)
