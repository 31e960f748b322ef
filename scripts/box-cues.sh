#!/usr/bin/env bash
# The box cues' value on simulated pairs (the model card's section "Box cues"). Simulated sets of
# 300 pairs in 12 runs, seed 1 (reported) and seed 2 (development: the tolerances' out-of-fold
# choice and every threshold's fit): at GNSS sigma 1.2 m, 0.2 deg and 3 m, 3 deg with the
# default box noise (5 deg yaw, 0.1 size), and at 1.2 m, 0.2 deg with twice that noise
# ("noisy"). Resumable (coid simulate resumes). Usage: scripts/box-cues.sh [OUT] (about 45
# minutes on two shared cores). Prints the tolerance tables and the with/without tables.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/box-cues}"
coid="${COID:-.venv/bin/coid}"; py="${PYTHON:-.venv/bin/python}"
sim() { $coid simulate --pairs 300 --pairs-per-run 25 --no-progress "$@" > /dev/null; }
for seed in 1 2; do
  sim --seed $seed --gnss-xy 1.2 --gnss-yaw 0.2 --out "$out/sim-s$seed-g1.2"
  sim --seed $seed --gnss-xy 3 --gnss-yaw 3 --out "$out/sim-s$seed-g3"
  sim --seed $seed --box-yaw-noise 10 --box-size-noise 0.2 --out "$out/sim-s$seed-noisy"
done
for set in g1.2 noisy; do
  echo "development set $set:"
  $py scripts/box_cue_tolerances.py "$out/sim-s2-$set" --yaw 30,45,60 --size 0.5,1.0,1.5
done
for set in g1.2 g3 noisy; do
  echo "reported set $set:"
  $py scripts/box_cue_study.py "$out/sim-s1-$set" --calibrate "$out/sim-s2-$set" \
    --method coid --method coid-nognss --method geometric-nognss --method gnss-consensus
done
