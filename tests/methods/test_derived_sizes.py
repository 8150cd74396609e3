"""Sizes derived from settings x the task's machine (CRM: buffer x live machine states, HRM:
buffer x options) are refused before anything is allocated, at `dirl check` and at `dirl
train`, with a message naming the settings; no run directory is written."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.fuzz import runner

ROOT = Path(__file__).resolve().parents[2]
STEPS = "; ".join(f"reach({i % 3}, {(i // 3) % 3})" for i in range(1, 24))


@pytest.mark.parametrize(
    "method, setting, words",
    [
        ("crm", "buffer_size: 10000000", "crm keeps `train.crm.buffer_size` x live machine states = 10,000,000 x 23"),
        ("crm", "buffer_size: 1000, batch_size: 1000000", "crm keeps `train.crm.batch_size` x live machine states = 1,000,000 x 23"),
        ("hrm", "buffer_size: 10000000", "hrm keeps `train.hrm.buffer_size` x options = 10,000,000 x 23"),
    ],
)  # fmt: skip
@pytest.mark.parametrize("command", ["check", "train"])
def test_a_derived_size_beyond_the_bound_is_refused_first(
    tmp_path, method, setting, words, command
):
    task = tmp_path / "t.yaml"
    task.write_text(
        f"env: {ROOT / 'envs' / 'rooms9.yaml'}\nspec: {STEPS}\n"
        f"train: {{method: {method}, {method}: {{{setting}}}}}\n"
    )
    args = [command, str(task)] + (["--out", str(tmp_path / "run")] if command == "train" else [])
    code, _, err, problem = runner.run_cli(args)
    assert (code, problem) == (1, ""), err
    assert words in err and "at most 2.0 GiB: lower" in err, err
    assert not (tmp_path / "run").exists()


def test_shipped_tasks_fit_every_rm_method():
    from dirl_cli.core.errors import DirlError
    from dirl_cli.core.registry import method
    from dirl_cli.envs.registry import require_extra
    from dirl_cli.lifecycle.train import override
    from dirl_cli.task.bind import bind_task
    from dirl_cli.task.catalog import shipped_tasks
    from dirl_cli.task.config import load_task

    for path in shipped_tasks().values():
        task = load_task(path)
        try:
            require_extra(task.env.kind)
        except DirlError:
            continue  # no simulator here for its dimensions
        for m in ("qrm", "crm", "hrm"):
            bound = bind_task(override(task, method=m))
            try:
                method(m).check(bound)
            finally:
                bound.close()
