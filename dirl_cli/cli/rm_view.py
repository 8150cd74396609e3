"""``dirl graph FILE --rm``: the reward machine compiled from a task's specification."""

from __future__ import annotations

import json
from pathlib import Path

from dirl_cli.cli.common import console, is_run_dir, read_text, write_output
from dirl_cli.core.errors import DirlError


def load_spec_source(path: Path, trust_code: bool = False):
    """(specification, title, the file its positions refer to, that file's text) from a
    task file, a .spectrl file or a run directory."""
    if is_run_dir(path):
        from dirl_cli.run.run import Run

        task = Run.open(path).task(trust_code=trust_code)
        return task.spec, task.name, task.spec_path, task.spec_source
    if path.is_dir():
        raise DirlError(f"{path}: a directory without manifest.json is not a run directory")
    if path.suffix in (".yaml", ".yml"):
        from dirl_cli.task.config import load_task

        task = load_task(path)
        return task.spec, task.name, task.spec_path, task.spec_source
    from dirl_cli.spec import parse_spec

    text = read_text(path)
    return parse_spec(text, path=path), path.stem, path, text


def rich_view(m) -> None:
    from rich.table import Table

    from dirl_cli.rm.dot import state_note
    from dirl_cli.spec.printer import to_text

    st = Table(title="reward machine states")
    st.add_column("state", justify="right")
    st.add_column("role")
    st.add_column("waits for (loop reward: its value)")
    st.add_column("letters to done", justify="right")
    for u in range(m.n_states):
        roles = ["initial"] if u == m.initial else []
        roles += [r for r in (m.role(u),) if r not in ("", "initial")]
        role = ", ".join(roles)
        d = m.distance[u]
        st.add_row(f"q{u}", role, state_note(m, u), "-" if d is None else str(d))
    console.print(st)
    tt = Table(title="transitions")
    tt.add_column("edge")
    tt.add_column("guard")
    tt.add_column("kind")
    tt.add_column("reward")
    for t in m.transitions:
        tt.add_row(f"q{t.src} -> q{t.dst}", to_text(m.guard_pred(t)), t.kind, m.reward_text(t))
    console.print(tt)
    console.print(
        f"{m.n_states} states, {len(m.transitions)} transitions; terminal: "
        + ("-" if m.terminal is None else f"q{m.terminal}")
        + "; sink: "
        + ("-" if m.sink is None else f"q{m.sink}")
        + f"; progress edges pay {m.progress_reward:g}, q(b) is b's quantitative value"
    )


def show_machine(
    file: Path, fmt: str, out: Path | None, render: Path | None, trust_code: bool = False
) -> None:
    """Print, write or render the reward machine of ``file``'s specification."""
    from dirl_cli.rm import compile_machine
    from dirl_cli.rm.dot import to_dot

    spec, title, spec_path, source = load_spec_source(file, trust_code)
    machine = compile_machine(spec, path=spec_path, source=source)
    if render is not None:
        from dirl_cli.graph.render import render_dot

        render_dot(to_dot(machine, name=title), render)
    elif fmt == "dot":
        write_output(to_dot(machine, name=title), out)
    elif fmt == "json":
        write_output(json.dumps(machine.to_json(), indent=2) + "\n", out)
    elif out is not None:
        raise DirlError("-o needs --dot or --format json|dot")
    else:
        rich_view(machine)
