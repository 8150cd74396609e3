#!/usr/bin/env bash
# SPECTRL and TLTL on 9-rooms phi2, phi3, phi5, seeds 0-1, the reference's iterations.
# Usage (from the repo root): bash benchmarks/baselines_rooms9.sh [OUT]
set -euo pipefail
OUT=${1:-benchmarks/results/baselines_rooms9}
PY=${PYTHON:-python}
for seed in 0 1; do
  for spec in phi2 phi5 phi3; do
    for method in spectrl tltl; do
      d="$OUT/$method-$spec-s$seed"
      [ -f "$d/summary.json" ] && continue
      "$PY" -m dirl_cli.methods.baselines "specs/rooms9/$spec.yaml" --method "$method" \
        --seed "$seed" --out "$d" > "$d.log" 2>&1 || { mkdir -p "$d"; echo "failed: $d" >&2; }
    done
  done
done
