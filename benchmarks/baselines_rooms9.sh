#!/usr/bin/env bash
# SPECTRL and TLTL on 9-rooms phi2, phi3, phi5, seeds 0-1, the reference's iterations, through
# `dirl compare` (the registry's methods; finished runs are reused).
# Usage (from the repo root): bash benchmarks/baselines_rooms9.sh [OUT]
# (benchmarks/results/baselines_rooms9 holds the first measurement, made by the driver that
# these methods replaced; benchmarks/summarize_baselines.py reads that layout.)
set -euo pipefail
OUT=${1:-runs/baselines_rooms9}
PY=${PYTHON:-python}
"$PY" -m dirl_cli compare specs/rooms9/phi2.yaml specs/rooms9/phi5.yaml specs/rooms9/phi3.yaml \
  --methods spectrl,tltl --seeds 0-1 --out "$OUT"
