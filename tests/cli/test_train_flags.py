"""`dirl train`'s bad flags: each a one-line error and exit code 1, before any run directory."""

from __future__ import annotations

import pytest

from tests.conftest import ROOT, cli

TASK = ROOT / "specs" / "rooms9" / "phi1.yaml"


@pytest.mark.parametrize(
    "args, message",
    [
        ([], "give a task file"),
        ([TASK, "--trust-code"], "--trust-code is for --resume RUN_DIR"),
        (["--resume", "{tmp}/run", "--seed", "1"], "--resume takes the run directory alone"),
        (["--resume", "{tmp}/run", TASK], "--resume takes the run directory alone"),
        ([TASK, "--seed", "x"], "--seed"),
        ([TASK, "--seed", str(2**63)], "--seed"),
        ([TASK, "--episodes-per-edge", str(10**9 + 1)], "--episodes-per-edge"),
        ([TASK, "--episodes-per-edge", "1.5"], "--episodes-per-edge"),
        ([TASK, "--workers", "1025"], "--workers"),
        ([TASK, "--workers", "0"], "--workers must be"),
        ([TASK, "--method", "dirll"], "did you mean"),
        ([TASK, "--store", "{tmp}/s", "--no-store"], "exclude each other"),
        ([TASK, "--bogus"], "--bogus"),
        ([TASK, "--out"], "--out"),
    ],
)  # fmt: skip
def test_bad_train_flags_are_one_line_errors(args, message, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("DIRL_STORE", "off")
    monkeypatch.chdir(tmp_path)  # where a default run directory (runs/...) would go
    code, out, err = cli(capsys, "train", *[str(a).format(tmp=tmp_path) for a in args])
    assert code == 1, (args, out, err)
    assert message in err and err.startswith("error: "), (args, err)
    assert len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []  # no run directory, no store
