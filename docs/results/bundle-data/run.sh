#!/usr/bin/env bash
# Issue 22: does training the bundled model on more scenarios pay on validation? MR-TGN trained
# through tracker-25m-1hz on the default training split plus 40 scenarios of scenarios/large.toml,
# seeds 0-2, 6 epochs, scored on the default validation split on perfect states and through
# another draw of the same tracker (sigma-25m-1s). The baseline (the default training split alone,
# same seeds and epochs) is robustness-levers.toml's mr-tgn.tracker-25m-1hz, scored on the same
# two validation sets; run that study first:
#
#   mrtgn experiment scenarios/experiments/robustness-levers.toml --out out/robustness-levers --workers 2
#   bash docs/results/bundle-data/run.sh out/robustness-levers out/bundle-data
set -euo pipefail
LEVERS=${1:?the robustness-levers study folder}
OUT=${2:?output folder}
MRTGN=${MRTGN:-mrtgn}
PY=${PY:-python}

"$MRTGN" simulate scenarios/large.toml --count 40 --out "$OUT/large-raw" --workers 2
"$PY" docs/results/bundle-data/extend.py "$LEVERS/data/raw" "$LEVERS/data/graphs" "$OUT/large-raw" \
    scenarios/observation/tracker-25m-1hz.toml "$OUT/extended"
run_seed() {
    local seed=$1 run="$OUT/runs/mr-tgn.tracker-25m-1hz.extended/seed-$1"
    if [ ! -f "$run/calibration.json" ]; then  # written last: the run is complete
        "$MRTGN" train "$OUT/extended/graphs" --model mr-tgn --epochs 6 --seed "$seed" --out "$run" \
            $([ -f "$run/run.json" ] && echo --resume)
    fi
    "$MRTGN" evaluate "$run" --data "$LEVERS/data/graphs" --split val --threads 1 --out "$run/eval/val-full"
    "$MRTGN" evaluate "$run" --data "$LEVERS/data/observed/sigma-25m-1s" --split val --threads 1 \
        --out "$run/eval/sigma-25m-1s-val-full"
}
run_seed 0 & run_seed 1; wait
run_seed 2
"$PY" docs/results/bundle-data/collect.py "$LEVERS" "$OUT" > docs/results/bundle-data/val.csv
cat docs/results/bundle-data/val.csv
