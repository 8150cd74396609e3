"""``dirl report``: one self-contained HTML page per run (DiRL, a baseline without edges)
and per ``dirl compare`` and ``dirl sweep`` folder; every string from the run escaped; and, where Debian's
Chromium is installed (/usr/bin/chromium), the page loaded headless: every section in
the DOM, no request leaves the page, load under 2 s, a screenshot that is not blank."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest
import yaml

from dirl_cli.cli import app
from dirl_cli.views.report import FOLDER_SECTIONS, RUN_SECTIONS

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
HOSTILE = "<script>alert(1)</script><img src=x onerror=alert(2)>&amp;\"'"
TASK = {
    "env": str(ROOT / "envs" / "rooms9.yaml"),
    "spec": "reach(2, 0); reach(2, 2)",
    "train": {"method": "dirl", "ars": {"directions": 4, "top": 2}, "episodes_per_edge": 300,
              "estimate_episodes": 20,
              "qrm": {"env_steps": 600, "eval_every": 200, "eval_episodes": 5,
                      "learning_starts": 100, "train_every": 100, "gradient_steps": 5,
                      "hidden": [8, 8]}},
    "eval": {"episodes": 5},
    "seed": 1,
}  # fmt: skip


def dirl(*args) -> None:
    try:
        app([str(a) for a in args])
    except SystemExit as e:
        assert e.code in (0, None)


@pytest.fixture(scope="module")
def pages(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("report")
    task = base / "task.yaml"
    task.write_text(yaml.safe_dump({**TASK, "name": "report"}, sort_keys=False))
    out = {}
    for method in ("dirl", "qrm"):
        run = base / f"run-{method}"
        dirl("train", task, "--out", run, "-q", "--no-store", "--method", method)
        if method == "dirl":  # a hostile string in the record: the page must escape it
            m = json.loads((run / "manifest.json").read_text())
            next(iter(m["edges"].values()))["stop"] = HOSTILE
            (run / "manifest.json").write_text(json.dumps(m))
        dirl("report", run, "-o", base / f"{method}.html")
        out[method] = base / f"{method}.html"
    cmp = base / "cmp"
    dirl("compare", task, "--methods", "dirl,qrm", "--seeds", "0", "--out", cmp,
         "--no-store", "--backend", "serial", "-q")  # fmt: skip
    dirl("report", cmp)
    out["compare"] = cmp / "report.html"
    sweep = base / "sweep"
    dirl("sweep", task, "--seeds", "0", "--out", sweep, "--no-store", "--backend", "serial", "-q")
    dirl("report", sweep, "-o", base / "sweep.html")
    out["sweep"] = base / "sweep.html"
    return out


def sections(text: str) -> list[str]:
    return re.findall(r'<section id="([a-z]+)"', text)


@pytest.mark.parametrize(("page", "expected"), [
    ("dirl", RUN_SECTIONS), ("qrm", RUN_SECTIONS), ("compare", FOLDER_SECTIONS),
    ("sweep", FOLDER_SECTIONS),
])  # fmt: skip
def test_page_is_self_contained_with_every_section(pages, page, expected):
    text = pages[page].read_text()
    assert sections(text) == list(expected)
    # nothing fetched: no external URL in any src or href, pictures inline
    assert not re.search(r'(src|href)="(?!data:image/png;base64,)', text)
    assert text.count('src="data:image/png;base64,') >= (3 if page == "dirl" else 1)


def test_strings_from_the_run_are_escaped(pages):
    text = pages["dirl"].read_text()
    assert HOSTILE not in text and "<img src=x" not in text
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert text.count("<script>") == 1  # the page's own load-time note


def test_dirl_page_says_the_judged_success_and_path(pages):
    text = pages["dirl"].read_text()
    assert "judged success" in text and "95% CI" in text and "u0 -&gt; u1 -&gt; u2" in text
    assert "sha256" in text and "version: numpy" in text


def test_compare_page_has_the_results_table(pages):
    text = pages["compare"].read_text()
    assert "<td>qrm</td>" in text and "<td>dirl</td>" in text


@pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium (apt-get install chromium)")
@pytest.mark.parametrize(("page", "expected"), [
    ("dirl", RUN_SECTIONS), ("qrm", RUN_SECTIONS), ("compare", FOLDER_SECTIONS),
    ("sweep", FOLDER_SECTIONS),
])  # fmt: skip
def test_headless_chromium_loads_every_section_under_2s(pages, page, expected, tmp_path):
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             f"--user-data-dir={tmp_path / 'profile'}"]  # fmt: skip
    url = pages[page].resolve().as_uri()
    dom = subprocess.run([str(CHROMIUM), *flags, "--dump-dom", url], capture_output=True,
                         text=True, timeout=120).stdout  # fmt: skip
    assert sections(dom) == list(expected), dom[:500]
    load = re.search(r'data-load-ms="(\d+)"', dom)
    assert load is not None and int(load.group(1)) < 2000, load
    shot = tmp_path / "shot.png"
    subprocess.run([str(CHROMIUM), *flags, "--window-size=1200,3000", f"--screenshot={shot}",
                    url], capture_output=True, timeout=120)  # fmt: skip
    import numpy as np
    from matplotlib.image import imread

    img = imread(shot)
    colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50  # text, tables and pictures drawn, not a blank page


def test_a_damaged_run_is_one_line_and_an_interrupted_one_a_page(pages, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(pages["dirl"].parent / "run-dirl", run)
    weights = next((run / "edges").iterdir())
    weights.write_bytes(weights.read_bytes()[:-8])
    with pytest.raises(SystemExit) as e:
        app(["report", str(run)])
    err = capsys.readouterr().err
    assert e.value.code == 1 and err.count("\n") == 1 and "Traceback" not in err, err
    assert not (run / "report.html").exists()
    stopped = tmp_path / "stopped"
    shutil.copytree(pages["dirl"].parent / "run-dirl", stopped)
    m = json.loads((stopped / "manifest.json").read_text())
    m["status"] = "interrupted"
    (stopped / "manifest.json").write_text(json.dumps(m))
    dirl("report", stopped)
    text = (stopped / "report.html").read_text()
    assert sections(text) == list(RUN_SECTIONS) and "no rollouts:" in text


def test_not_a_run_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        app(["report", str(tmp_path / "nothing")])
    err = capsys.readouterr().err
    assert e.value.code == 1 and err.count("\n") == 1 and "Traceback" not in err
