#!/usr/bin/env bash
# Issue 23's targets with the 92-scenario recipe: MR-TGN trained through the observation spec
# scenarios/observation/SPEC.toml on the default training split plus the 40 large.toml scenarios
# of run.sh, seeds 0-2, 6 epochs, scored on the default validation and test splits seen through
# the same spec (the robustness study's target rows) and on perfect states. Run after run.sh:
#
#   bash docs/results/bundle-data/run-sensor.sh tracker-50m-2s out/robustness-levers out/bundle-data
#   bash docs/results/bundle-data/run-sensor.sh radar out/robustness-levers out/bundle-data
set -euo pipefail
SPEC=${1:?an observation spec stem of scenarios/observation/}
LEVERS=${2:?the robustness-levers study folder}
OUT=${3:?output folder}
MRTGN=${MRTGN:-mrtgn}
PY=${PY:-python}
G="$OUT/extended-$SPEC/graphs"
"$PY" docs/results/bundle-data/extend.py "$LEVERS/data/raw" "$LEVERS/data/graphs" "$OUT/large-raw" \
    "scenarios/observation/$SPEC.toml" "$OUT/extended-$SPEC"
run_seed() {
    local seed=$1 run="$OUT/runs/mr-tgn.$SPEC.extended/seed-$1"
    if [ ! -f "$run/calibration.json" ]; then
        "$MRTGN" train "$G" --model mr-tgn --epochs 6 --seed "$seed" --out "$run" $([ -f "$run/run.json" ] && echo --resume)
    fi
    for split in val test; do
        "$MRTGN" evaluate "$run" --data "$LEVERS/data/graphs" --split $split --threads 1 --out "$run/eval/$split-full"
        "$MRTGN" evaluate "$run" --data "$G" --split $split --threads 1 --out "$run/eval/$SPEC-$split-full"
    done
}
run_seed 0 & run_seed 1; wait
run_seed 2
