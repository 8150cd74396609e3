"""The docs cannot rot: every shell command shown in docs/*.md runs here.

Convention (also written down at the end of docs/getting-started.md):

* In a ```console block, a line starting with ``$ `` is a command (a trailing ``\\``
  continues it on the next line); other lines are sample output, not compared. A ```bash
  block runs only when marked ``<!-- test: run -->``, each line a command.
* An HTML comment on the line before a block changes it: ``<!-- test: skip (why) -->``,
  ``<!-- test: needs PROGRAM -->`` (skipped when PROGRAM is not installed),
  ``<!-- test: exit N -->`` (every command must exit with N), ``<!-- test: file NAME -->``
  (any other block: its text is written to NAME before the commands after it run).
* Each page runs top to bottom in a fresh temporary directory holding copies of envs/ and
  specs/ and a link to examples/. ``dirl ...`` commands run in this process (no start-up
  cost); anything else runs with bash, with this interpreter's bin/ first on PATH.
* Sample output (the lines after a command) must match what the command prints with every
  number masked (``tests/docs_samples.py``, which also regenerates the samples at the full
  budgets: ``python -m tests.docs_samples``).
* Budgets shrink, visibly (the substitutions are printed): ``dirl train`` gets
  ``--episodes-per-edge`` from TRAIN_BUDGETS, ``dirl eval`` at most EVAL_EPISODES
  ``--episodes``, ``dirl export`` ``--verify 4``. A shrunk ``dirl train`` that finds no
  path is retried with the seeds RETRY_SEEDS: the commands must work, the docs' numbers
  come from the full budgets.

Also here: ``dirl graph --render`` with and without Graphviz, and that docs/file-formats.md
names every field of the task and env files and every key of a run's manifest.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.docs_samples import drift, samples

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

TRAIN_BUDGETS = {  # task file -> --episodes-per-edge the test uses (the docs show the full budgets)
    # the full budget (0.1 M env steps at 12 directions, issue 30): at 12000 the search ends
    # before it trains u2's edge, which the page's sample shows
    "specs/rooms9/phi5.yaml": 30000,
    "my-phi5.yaml": 30000,  # getting-started's edited phi5: the same budget reuses phi5's edges
    "specs/pointmass/two-goals.yaml": 1200,
}
DEFAULT_TRAIN_BUDGET = 6000  # rooms edges stop early once solved
RETRY_SEEDS = (1, 2, 3)  # a shrunk `dirl train` that finds no path is retried with these seeds
EVAL_EPISODES = 200
EXPORT_VERIFY = 4
MARKER = re.compile(r"^<!--\s*test:\s*(.*?)\s*-->$")


@dataclass
class Block:
    lang: str
    line: int  # 1-based line of the opening fence
    text: str
    marker: str = ""
    commands: list[tuple[int, str]] = field(default_factory=list)  # (line, command)


def parse_blocks(text: str) -> list[Block]:
    """Fenced blocks with the marker comment just before them and their commands."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = re.match(r"^(`{3,})\s*([\w+-]*)", lines[i])
        if not m:
            i += 1
            continue
        fence, lang, start = m.group(1), m.group(2), i
        j = i + 1
        while j < len(lines) and not lines[j].startswith(fence):
            j += 1
        body = lines[i + 1 : j]
        k = start - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mk = MARKER.match(lines[k].strip()) if k >= 0 else None
        b = Block(lang, start + 1, "\n".join(body) + "\n", mk.group(1) if mk else "")
        if lang == "console":
            cmd, at = None, 0
            for n, ln in enumerate(body, start=start + 2):
                if cmd is not None:
                    cmd += "\n" + ln
                elif ln.startswith("$ "):
                    cmd, at = ln[2:], n
                else:
                    continue
                if cmd.endswith("\\"):
                    cmd = cmd[:-1]
                    continue
                b.commands.append((at, cmd.replace("\n", " ")))
                cmd = None
        elif lang == "bash" and b.marker == "run":
            b.commands = [
                (start + 2 + n, ln)
                for n, ln in enumerate(body)
                if ln.strip() and not ln.startswith("#")
            ]
        blocks.append(b)
        i = j + 1
    return blocks


def shrink(argv: list[str]) -> tuple[list[str], list[str]]:
    """``dirl`` arguments with the test's smaller budgets, and what was changed."""
    args, notes = list(argv), []
    if not args:
        return args, notes
    cmd = args[0]
    if cmd == "train" and "--episodes-per-edge" not in args and "--resume" not in args:
        task = next((a for a in args[1:] if a.endswith((".yaml", ".yml"))), "")
        n = TRAIN_BUDGETS.get(task, DEFAULT_TRAIN_BUDGET)
        args += ["--episodes-per-edge", str(n)]
        notes.append(f"--episodes-per-edge {n}")
    if cmd == "eval":
        if "--episodes" in args:
            i = args.index("--episodes") + 1
            if int(args[i]) > EVAL_EPISODES:
                notes.append(f"--episodes {args[i]} -> {EVAL_EPISODES}")
                args[i] = str(EVAL_EPISODES)
        else:
            args += ["--episodes", str(EVAL_EPISODES)]
            notes.append(f"--episodes {EVAL_EPISODES}")
    if cmd == "export" and "--verify" not in args:
        args += ["--verify", str(EXPORT_VERIFY)]
        notes.append(f"--verify {EXPORT_VERIFY}")
    return args, notes


def run_dirl(argv: list[str]) -> tuple[int, str]:
    """``dirl ARGV`` in this process: (exit code, stdout + stderr)."""
    from dirl_cli.cli import app

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        try:
            app(argv)
            code = 0
        except SystemExit as e:
            code = int(e.code or 0)
    return code, buf.getvalue()


def run_shell(cmd: str, cwd: Path) -> tuple[int, str]:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(cwd), env.get("PYTHONPATH", "")) if p)
    env.setdefault("MPLBACKEND", "Agg")
    proc = subprocess.run(
        ["bash", "-c", cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )
    return proc.returncode, proc.stdout + proc.stderr


def pages() -> list[Path]:
    return sorted(DOCS.glob("*.md"))


def _missing_extra(argv: list[str], cwd: Path) -> str | None:
    """The pip extra a documented command needs and this install lacks, if any."""
    import importlib.util

    needs = []
    for a in argv[1:] if argv and argv[0].startswith("python") else ():
        if a.endswith(".py") and (cwd / a).is_file():  # a script of the page: what it imports
            text = (cwd / a).read_text(encoding="utf-8")
            for module, extra in (("onnxruntime", "onnx"), ("matplotlib", "plot")):
                if re.search(rf"^\s*(import|from) {module}\b", text, re.M):
                    needs.append((module, extra))
    if "--plot" in argv:
        needs.append(("matplotlib", "plot"))
    if "onnx" in argv or any("onnx" in a for a in argv[:1]):
        needs.append(("onnx", "onnx"))
    if any("fetch" in a for a in argv):
        needs.append(("mujoco", "fetch"))
    for module, extra in needs:
        if importlib.util.find_spec(module) is None:
            return extra
    return None


def _workdir(tmp: Path) -> Path:
    for name in ("envs", "specs"):
        shutil.copytree(ROOT / name, tmp / name)
    (tmp / "examples").symlink_to(ROOT / "examples", target_is_directory=True)
    return tmp


@pytest.mark.parametrize("page", pages(), ids=lambda p: p.name)
def test_commands_in_docs_run(page: Path, tmp_path, monkeypatch):
    blocks = parse_blocks(page.read_text(encoding="utf-8"))
    if not any(b.commands or b.marker.startswith("file ") for b in blocks):
        pytest.skip(f"{page.name} shows no commands")
    cwd = _workdir(tmp_path)
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    page_lines = page.read_text(encoding="utf-8").splitlines()
    ran = 0
    for b in blocks:
        sample_at = (
            {s.line + 1: s for s in samples(page_lines, b.line)} if b.lang == "console" else {}
        )
        marker = b.marker
        if marker.startswith("skip"):
            continue
        if marker.startswith("needs "):
            if shutil.which(marker.split()[1]) is None:
                print(f"{page.name}:{b.line}: skipped, `{marker.split()[1]}` is not installed")
                continue
        if marker.startswith("file "):
            target = cwd / marker.split(maxsplit=1)[1]
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(b.text, encoding="utf-8")
            continue
        want = int(marker.split()[1]) if marker.startswith("exit ") else 0
        for line, cmd in b.commands:
            argv = shlex.split(cmd)
            extra = _missing_extra(argv, cwd)
            if extra:
                print(f"{page.name}:{line}: skipped, needs the `{extra}` extra")
                continue
            simple = argv and argv[0] == "dirl" and not re.search(r"[|&;<>$`]", cmd)
            if simple:
                args, notes = shrink(argv[1:])
                code, out = run_dirl(args)
                for seed in RETRY_SEEDS if notes and args[0] == "train" else ():
                    if code == 0 or "no path to a final vertex" not in out:
                        break
                    print(
                        f"{page.name}:{line}: no path at the shrunk budget; retrying, --seed {seed}"
                    )
                    if "--out" in args:
                        shutil.rmtree(cwd / args[args.index("--out") + 1], ignore_errors=True)
                    retry = [
                        a
                        for i, a in enumerate(args)
                        if a != "--seed" and (i == 0 or args[i - 1] != "--seed")
                    ]
                    code, out = run_dirl([*retry, "--seed", str(seed)])
                    notes = [*notes, f"--seed {seed}"]
                shown = "dirl " + " ".join(args)
            else:
                notes = []
                code, out = run_shell(cmd, cwd)
                shown = cmd
            print(
                f"{page.name}:{line}: $ {shown}"
                + (f"   [test: {', '.join(notes)}]" if notes else "")
            )
            assert code == want, (
                f"{page.name}:{line}: `{cmd}` exited {code} (expected {want}):\n{out[-4000:]}"
            )
            why = drift(sample_at[line], out) if line in sample_at else None
            assert why is None, (
                f"{page.name}:{line}: the sample output of `{cmd}` is stale (numbers aside): {why}\n"
                "regenerate the samples with: python -m tests.docs_samples"
            )
            ran += 1
    print(f"{page.name}: {ran} commands ran")


def test_parse_blocks_convention():
    text = "\n".join(
        [
            "intro",
            "",
            "<!-- test: skip (slow) -->",
            "```console",
            "$ dirl train x.yaml \\",
            "  --seed 1",
            "out",
            "```",
            "<!-- test: file a.py -->",
            "```python",
            "print(1)",
            "```",
            "```console",
            "$ python a.py",
            "1",
            "$ ls",
            "```",
            "```bash",
            "not run",
            "```",
            "<!-- test: run -->",
            "```bash",
            "# comment",
            "echo hi",
            "```",
            "",
        ]
    )
    b = parse_blocks(text)
    assert [x.lang for x in b] == ["console", "python", "console", "bash", "bash"]
    assert b[0].marker == "skip (slow)" and [(n, c.split()) for n, c in b[0].commands] == [
        (5, ["dirl", "train", "x.yaml", "--seed", "1"])
    ]
    assert b[1].marker == "file a.py" and b[1].text == "print(1)\n"
    assert [c for _, c in b[2].commands] == ["python a.py", "ls"]
    assert b[3].commands == [] and [c for _, c in b[4].commands] == ["echo hi"]
    args, notes = shrink(["eval", "runs/x", "--episodes", "1000"])
    assert args[-1] == str(EVAL_EPISODES) and notes
    args, _ = shrink(["train", "specs/rooms9/phi5.yaml", "--out", "r"])
    assert args[-2:] == ["--episodes-per-edge", str(TRAIN_BUDGETS["specs/rooms9/phi5.yaml"])]
    assert shrink(["train", "--resume", "r"])[0] == ["train", "--resume", "r"]


# ------------------------------------------------------------------ dirl graph --render


def test_render_without_graphviz(monkeypatch, tmp_path, capsys):
    from dirl_cli.cli import app
    from dirl_cli.graph import render

    monkeypatch.setattr(render.shutil, "which", lambda name: None)
    out = tmp_path / "g.svg"
    with pytest.raises(SystemExit) as e:
        app(["graph", str(ROOT / "specs" / "rooms9" / "phi5.yaml"), "--render", str(out)])
    err = capsys.readouterr().err
    assert e.value.code == 1 and "needs the Graphviz `dot` program" in err and "--dot" in err
    assert "\n" not in err.strip() and not out.exists()


def test_render_bad_name_and_graphviz_failure(monkeypatch, tmp_path):
    from dirl_cli.core.errors import DirlError
    from dirl_cli.graph import render

    with pytest.raises(DirlError, match=r"needs a \.svg, \.png or \.pdf"):
        render.render_dot("digraph {}", tmp_path / "g.gif")
    fake = tmp_path / "dot"
    fake.write_text("#!/bin/sh\necho 'syntax error in line 1' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setattr(render.shutil, "which", lambda name: str(fake))
    with pytest.raises(DirlError, match="Graphviz failed: syntax error in line 1"):
        render.render_dot("digraph {", tmp_path / "g.svg")
    assert list(tmp_path.iterdir()) == [fake]  # nothing half-written


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz `dot` is not installed")
@pytest.mark.parametrize("suffix", [".svg", ".png"])
def test_render_with_graphviz(tmp_path, suffix):
    from dirl_cli.cli import app

    out = tmp_path / "sub" / f"phi5{suffix}"
    app(
        ["graph", str(ROOT / "specs" / "rooms9" / "phi5.yaml"), "--render", str(out)],
        standalone_mode=False,
    )
    data = out.read_bytes()
    assert data.startswith(b"\x89PNG") if suffix == ".png" else b"<svg" in data
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".tmp")]


# ------------------------------------------------------------------ file-formats.md is complete


def _field_names(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls) if f.name not in ("kind", "name")]


def test_file_formats_names_every_field():
    from dirl_cli.algos.ars import ARSConfig
    from dirl_cli.algos.td3 import TD3Config
    from dirl_cli.envs.defs import FetchEnvDef, GymnasiumEnvDef
    from dirl_cli.envs.rooms.envdef import RoomsEnvDef
    from dirl_cli.task.config import TASK_KEYS, EvalConfig, TrainConfig

    text = (DOCS / "file-formats.md").read_text(encoding="utf-8")
    missing = [
        f"{c.__name__}.{n}"
        for c in (
            TrainConfig,
            EvalConfig,
            ARSConfig,
            TD3Config,
            RoomsEnvDef,
            FetchEnvDef,
            GymnasiumEnvDef,
        )
        for n in _field_names(c)
        if f"`{n}`" not in text
    ]
    missing += [f"task key {k}" for k in TASK_KEYS if f"`{k}`" not in text]
    assert not missing, (
        f"docs/file-formats.md does not mention: {', '.join(missing)} (the learners' settings are "
        "listed by name under `ars` / `td3`; the task and env keys have tables)"
    )


def test_file_formats_names_every_manifest_key(tmp_path):
    from dirl_cli.lifecycle.train import override, train
    from dirl_cli.task.config import load_task

    task = override(
        load_task(ROOT / "specs" / "rooms9" / "phi2.yaml"), episodes_per_edge=DEFAULT_TRAIN_BUDGET
    )
    m = train(task, tmp_path / "run").to_json()
    text = (DOCS / "file-formats.md").read_text(encoding="utf-8")
    keys = set(m) | {f"edges.{k}" for rec in m["edges"].values() for k in rec}
    missing = sorted(k for k in keys if f"`{k.split('.')[-1]}`" not in text)
    assert not missing, (
        f"docs/file-formats.md does not describe manifest keys: {', '.join(missing)}"
    )
    assert json.loads((tmp_path / "run" / "manifest.json").read_text())["format"] in text
