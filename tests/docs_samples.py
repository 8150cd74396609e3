"""The sample outputs of docs/*.md, regenerated from real runs by one script:

    python -m tests.docs_samples            # rewrite every page's samples (full budgets)
    python -m tests.docs_samples --check    # only list samples that differ beyond their
                                            # numbers; exit 1 if any

In a ```console block the lines after a ``$ command`` are its sample output. A command whose
sample is empty stays without one; a sample that ends with a line ``...`` keeps that many
first lines of the output. The pages run as tests/test_docs.py runs them (same temporary
directory, markers and files) but with the docs' own budgets, so the numbers shown are the
full runs' (the wall times are this machine's).

tests/test_docs.py checks every sample against its (shrunk) run with :func:`mask`: all
numbers hidden, the words and the shape must match, so a message that changes makes the
test fail until this script is rerun.
"""

from __future__ import annotations

import os
import re
import shlex
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

NUMBER = re.compile(r"[-+]?\d[\d,]*(?:\.\d+)?(?:e[-+]?\d+)?")
ELLIPSIS = "..."
HEARTBEAT = re.compile(r"^\s+\.\.\. ")  # `dirl train`'s timed progress lines (every 10 s)


HEX = re.compile(r"\b(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{8,64}\b")
"""A hex digest (an edge store key): it changes with every number that went into it."""


def mask(line: str) -> str:
    """A line with every number and hex digest replaced by ``#``, trailing blanks dropped."""
    return NUMBER.sub("#", HEX.sub("#", line)).rstrip()


@dataclass
class Sample:
    line: int  # 0-based index of the command's line in the page
    cmd: str
    first: int  # 0-based index of the first output line
    lines: list[str]  # the sample as shown (may end with "...")

    def shown(self) -> list[str]:
        """The output lines the sample claims, without a closing ``...``."""
        return self.lines[:-1] if self.lines and self.lines[-1].strip() == ELLIPSIS else self.lines

    def render(self, output: str) -> list[str]:
        """The sample for ``output``, truncated the way the page truncates it."""
        out = [s for s in output.rstrip("\n").splitlines() if not HEARTBEAT.match(s)]
        if self.lines and self.lines[-1].strip() == ELLIPSIS:
            k = len(self.lines) - 1
            return out[:k] + ([ELLIPSIS] if len(out) > k else [])
        return out


def samples(page_lines: list[str], block_line: int) -> list[Sample]:
    """The commands of the console block whose fence is at 1-based ``block_line``."""
    out: list[Sample] = []
    i = block_line  # first line inside the fence
    cur: Sample | None = None
    while i < len(page_lines) and not page_lines[i].startswith("```"):
        ln = page_lines[i]
        if ln.startswith("$ "):
            start, cmd = i, ln[2:]
            while cmd.endswith("\\") and i + 1 < len(page_lines):
                i += 1
                cmd = cmd[:-1] + " " + page_lines[i]
            cur = Sample(start, cmd, i + 1, [])
            out.append(cur)
        elif cur is not None:
            cur.lines.append(ln)
        i += 1
    return out


def _steady(lines: list[str]) -> list[str]:
    return [mask(s) for s in lines if not HEARTBEAT.match(s)]


def drift(sample: Sample, output: str) -> str | None:
    """Why ``output`` does not match the sample once numbers are masked (None: it matches).

    Timed progress lines are left out on both sides: how many there are depends on speed.
    """
    want = _steady(sample.shown())
    if not want:
        return None
    got = _steady(output.rstrip("\n").splitlines())[: len(want)]
    if got == want:
        return None
    for w, g in zip(want, [*got, *[""] * len(want)], strict=False):
        if w != g:
            return f"the page shows\n    {w}\nthe command now prints\n    {g}"
    return None  # pragma: no cover


def regenerate(page: Path, check: bool = False) -> list[str]:
    """Run ``page``'s commands at full budgets; rewrite (or, with ``check``, list) stale samples."""
    from tests.test_docs import _missing_extra, _workdir, parse_blocks, run_dirl, run_shell

    text = page.read_text(encoding="utf-8")
    lines = text.splitlines()
    stale: list[str] = []
    edits: list[tuple[Sample, list[str]]] = []
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        cwd = _workdir(Path(tmp))
        os.chdir(cwd)
        try:
            for b in parse_blocks(text):
                if b.marker.startswith("skip"):
                    continue
                if b.marker.startswith("file "):
                    target = cwd / b.marker.split(maxsplit=1)[1]
                    target.parent.mkdir(parents=True, exist_ok=True)
                    target.write_text(b.text, encoding="utf-8")
                    continue
                by_line = {s.line + 1: s for s in samples(lines, b.line)}
                for line, cmd in b.commands:
                    argv = shlex.split(cmd)
                    if _missing_extra(argv, cwd):
                        continue
                    simple = argv and argv[0] == "dirl" and not re.search(r"[|&;<>$`]", cmd)
                    _, out = run_dirl(argv[1:]) if simple else run_shell(cmd, cwd)
                    s = by_line.get(line)
                    if s is None or not s.lines:
                        continue
                    new = s.render(out)
                    if check and drift(s, out) is not None:  # numbers aside
                        stale.append(f"{page.name}:{line}: {cmd}")
                    elif not check and new != s.lines:
                        stale.append(f"{page.name}:{line}: {cmd}")
                        edits.append((s, new))
        finally:
            os.chdir(here)
    if not check and edits:
        for s, new in sorted(edits, key=lambda e: -e[0].first):
            lines[s.first : s.first + len(s.lines)] = new
        page.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return stale


def main(argv: list[str]) -> int:
    # no default edge store: a page's runs must not reuse edges of this machine's cache
    # (a page that shows the store names its own folder with --store)
    os.environ["DIRL_STORE"] = "off"
    root = Path(__file__).resolve().parents[1]
    check = "--check" in argv
    stale = []
    for page in sorted((root / "docs").glob("*.md")):
        stale += regenerate(page, check)
    for s in stale:
        print(("stale: " if check else "updated: ") + s)
    return 1 if check and stale else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
