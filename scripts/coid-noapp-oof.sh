#!/usr/bin/env bash
# Out of fold on CAD's training runs: coid's scorer with appearance (coid.npz's recipe) against
# the geometry-only one (coid-noapp.npz's: --drop-feature s_app --drop-feature hog_cos). Two
# folds of whole runs of 069-083; each fit on one fold, p_min fit there by fit-coid, evaluated on
# the other with that stored p_min. Resumable. Usage: scripts/coid-noapp-oof.sh [OUT] [DATA]
# (about 10 minutes on two cores). Prints each fold's F1 and AUC and their means.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/coid-noapp-oof}"; data="${2:-../shared/data/cad/cad-val.npz}"
coid="${COID:-.venv/bin/coid}"
mkdir -p "$out"
declare -A test=([A]=069,071,073,076,078,080,082 [B]=070,072,075,077,079,081,083)
declare -A train=([A]=${test[B]} [B]=${test[A]})
declare -A drop=([full]="" [noapp]="--drop-feature s_app --drop-feature hog_cos")
for k in A B; do
  for s in full noapp; do
    w="$out/$s-fit-not-$k.npz"
    [ -f "$w.done" ] || { $coid fit-coid "$data" --runs "${train[$k]}" --out "$w" ${drop[$s]} \
                          > "$w.json" && touch "$w.done"; }
    for m in coid coid-nognss coid-nognss-track; do
      e="$out/eval-$k-$m-$s.json"
      [ -s "$e" ] || $coid evaluate "$data" --runs "${test[$k]}" --method $m --checkpoint "$w" \
                       --json > "$e"
    done
  done
done
python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
for m in ("coid", "coid-nognss", "coid-nognss-track"):
    for s in ("full", "noapp"):
        d = [json.load(open(f"{out}/eval-{k}-{m}-{s}.json")) for k in "AB"]
        f1, auc = [x["f1"] for x in d], [x["auc"] for x in d]
        print(f"{m:18} {s:5}  F1 {f1[0]:.3f} / {f1[1]:.3f}, mean {sum(f1) / 2:.3f}  "
              f"AUC {auc[0]:.3f} / {auc[1]:.3f}, mean {sum(auc) / 2:.3f}")
PY
