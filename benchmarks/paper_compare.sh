#!/usr/bin/env bash
# The paper's comparison (Figure 3 layout): DiRL, SPECTRL and TLTL on 9 rooms phi1..phi5 and
# 16 rooms (all doors open) phi1..phi5, 3 seeds, through `dirl compare` (finished runs reused).
#   9 rooms:  baselines at the reference's iterations (3.5-7.35 M env steps), DiRL at k = 3000,
#             10000, 30000 (one point per k, the paper's way).
#   16 rooms: baselines capped at 5 M env steps (3.3x DiRL's largest mean, 1.5 M on phi5; 2x its largest single run, 2.5 M),
#             DiRL at k = 6000, 24000, 72000; then phi3..phi5 again at the reference's
#             iterations (11.6-15.8 M env steps with evaluations) into OUT/rooms16-open-ref.
# Usage (from the repo root): bash benchmarks/paper_compare.sh [OUT]; then
#   python benchmarks/summarize_compare.py OUT/rooms9/curves.csv
set -euo pipefail
OUT=${1:-runs/paper_compare}
PY=${PYTHON:-python}
R9=$(ls specs/rooms9/phi[1-5].yaml)
R16=$(ls specs/rooms16-open/phi[1-5].yaml)
"$PY" -m dirl_cli compare $R9 --methods dirl,spectrl,tltl --dirl-budgets 3000,10000,30000 \
  --seeds 0-2 --out "$OUT/rooms9" --jobs 2
"$PY" -m dirl_cli compare $R16 --methods dirl,spectrl,tltl --dirl-budgets 6000,24000,72000 \
  --budget 5000000 --seeds 0-2 --out "$OUT/rooms16-open" --jobs 2
"$PY" -m dirl_cli compare specs/rooms16-open/phi{3,4,5}.yaml --methods tltl,spectrl \
  --seeds 0-2 --out "$OUT/rooms16-open-ref" --jobs 2
