#!/usr/bin/env bash
# The box cues' value on simulated pairs (the model card's section "Box cues"): two simulated
# sets per GNSS level, seed 1 (reported) and seed 2 (development: the tolerances' out-of-fold
# check and every threshold's fit), 300 pairs in 12 runs each, default box noise (5 deg yaw,
# 0.1 size). Resumable (coid simulate resumes). Usage: scripts/box-cues.sh [OUT] (about 25
# minutes on two shared cores). Prints the tolerance tables and the with/without table.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/box-cues}"
coid="${COID:-.venv/bin/coid}"; py="${PYTHON:-.venv/bin/python}"
for seed in 1 2; do
  for g in "1.2 0.2" "3 3"; do
    set -- $g
    $coid simulate --pairs 300 --pairs-per-run 25 --seed $seed --gnss-xy $1 --gnss-yaw $2 \
      --out "$out/sim-s$seed-g$1" --no-progress > /dev/null
  done
done
$py scripts/box_cue_tolerances.py "$out/sim-s2-g1.2"
$py scripts/box_cue_tolerances.py "$out/sim-s2-g3" --method coid  # the others read no GNSS
for g in 1.2 3; do
  echo "GNSS sigma $g:"
  $py scripts/box_cue_study.py "$out/sim-s1-g$g" --calibrate "$out/sim-s2-g$g" \
    --method coid --method coid-nognss --method geometric-nognss --method gnss-consensus
done
