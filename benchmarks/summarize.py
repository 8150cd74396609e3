"""Markdown tables from a benchmark or `dirl sweep` results.csv (dirl_cli.sweep.results).

python benchmarks/summarize.py benchmarks/out/rooms/results.csv
"""

from __future__ import annotations

import sys

from dirl_cli.sweep import read_csv, summary_markdown

if __name__ == "__main__":
    print(summary_markdown(read_csv(sys.argv[1])), end="")
