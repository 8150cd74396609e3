"""Write `dirl report` pages for run directories and compare/sweep folders and load each in
headless Chromium (/usr/bin/chromium): the sections found in the DOM, the page's own load
time (performance.now() at its load event), the file size.

    python -m benchmarks.report_pages RUN_OR_FOLDER ... [--trust-code]
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dirl_cli.views.report import FOLDER_SECTIONS, RUN_SECTIONS, is_folder, write_report

CHROMIUM = "/usr/bin/chromium"


def check(source: Path, trust_code: bool) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "report.html"
        t0 = time.perf_counter()
        write_report(source, page, trust_code=trust_code)
        wrote = time.perf_counter() - t0
        dom = subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
             f"--user-data-dir={tmp}/profile", "--dump-dom", page.as_uri()],
            capture_output=True, text=True, timeout=120,
        ).stdout  # fmt: skip
        size = page.stat().st_size
    found = re.findall(r'<section id="([a-z]+)"', dom)
    want = list(FOLDER_SECTIONS if is_folder(source) else RUN_SECTIONS)
    load = re.search(r'data-load-ms="(\d+)"', dom)
    ms = int(load.group(1)) if load else None
    ok = found == want and ms is not None and ms < 2000
    return (
        f"{'ok ' if ok else 'BAD'} {source}: sections {','.join(found)}; load {ms} ms; "
        f"{size / 1024:.0f} KiB; written in {wrote:.1f} s"
    )


def main(argv: list[str]) -> int:
    trust = "--trust-code" in argv
    lines = [check(Path(a), trust) for a in argv if a != "--trust-code"]
    print("\n".join(lines))
    return 0 if all(x.startswith("ok") for x in lines) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
