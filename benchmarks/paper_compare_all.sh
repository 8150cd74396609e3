#!/usr/bin/env bash
# The paper's comparison with the other baselines (Figure 3 layout, issue 12): QRM, CRM, HRM
# and R-avi on 9 rooms phi1..phi5 and 16 rooms (all doors open) phi1..phi5, 3 seeds, through
# `dirl compare`, INTO the comparison directories of benchmarks/paper_compare.sh (DiRL,
# SPECTRL, TLTL), whose rows are kept: curves.csv and results.csv gain the new runs, and
# the plots are redrawn with all seven methods. Finished runs are reused on a rerun.
#   9 rooms:  every method capped at the reference code's QRM/CRM/HRM budgets
#             (2, 2, 3.2, 1.5, 3.2 M env steps; 7-21x DiRL's largest mean).
#   16 rooms: capped at 5 M env steps, as SPECTRL and TLTL there (3.3x DiRL's largest mean on
#             phi5, more on the others); the reference's RM budgets are 3.3, 5.2, 9, 17, 21 M.
# R-avi refuses 9 rooms phi1 and 16 rooms phi5 (overlapping regions: a `refused` row, no
# curve); under a budget it runs rounds until the budget, not its 30 rounds.
# Usage (from the repo root): bash benchmarks/paper_compare_all.sh [OUT]; then
#   python benchmarks/summarize_compare.py OUT/rooms9/curves.csv
# Settings by environment variable: METHODS (qrm,crm,hrm,ravi), SEEDS (0-2), JOBS (2),
# ENVS ("rooms9 rooms16-open"), SPECS (phi[1-5]), R9_BUDGET and R16_BUDGET (any
# `dirl compare --budget`, e.g. auto:3 = 3x DiRL's largest mean steps per task).
set -euo pipefail
OUT=${1:-benchmarks/results/paper_compare}
PY=${PYTHON:-python}
METHODS=${METHODS:-qrm,crm,hrm,ravi}
SEEDS=${SEEDS:-0-2}
JOBS=${JOBS:-2}
SPECS=${SPECS:-phi[1-5]}
R9_BUDGET=${R9_BUDGET:-phi1=2e6,phi2=2e6,phi3=3.2e6,phi4=1.5e6,phi5=3.2e6}
R16_BUDGET=${R16_BUDGET:-5e6}
for env in ${ENVS:-rooms9 rooms16-open}; do
  budget=$R9_BUDGET
  [ "$env" = rooms9 ] || budget=$R16_BUDGET
  # shellcheck disable=SC2086  # SPECS is a glob
  "$PY" -m dirl_cli compare $(ls specs/$env/$SPECS.yaml) --methods "$METHODS" \
    --budget "$budget" --seeds "$SEEDS" --out "$OUT/$env" --jobs "$JOBS"
done
