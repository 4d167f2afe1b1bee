#!/usr/bin/env bash
# Issue 23's targets with the 92-scenario recipe: MR-TGN trained through the observation spec
# scenarios/observation/SPEC.toml (SPEC perfect: on the truth) on the default training split plus
# the 40 large.toml scenarios of run.sh, seeds 0-2, EPOCHS epochs (default 6), scored on the
# default validation and test splits (SPLITS, default "val test") seen through the same spec (the
# robustness study's target rows) and on perfect states. Run after run.sh:
#
#   bash docs/results/bundle-data/run-sensor.sh tracker-50m-2s out/robustness-levers out/bundle-data
#   bash docs/results/bundle-data/run-sensor.sh radar out/robustness-levers out/bundle-data
#   bash docs/results/bundle-data/run-sensor.sh perfect out/robustness-levers out/bundle-data
#   EPOCHS=12 SPLITS=val bash docs/results/bundle-data/run-sensor.sh radar out/robustness-levers out/bundle-data
#
# CONFIG=FILE.toml TAG=NAME: train with that --config ([model] / [train] overrides), the runs
# named mr-tgn.SPEC.extended[.EPOCHSepochs].NAME (a lever measured against the plain runs).
# SPEC_FILE=FILE.toml: a spec outside scenarios/observation/ (its stem is SPEC).
set -euo pipefail
SPEC=${1:?an observation spec stem of scenarios/observation/, or perfect}
LEVERS=${2:?the robustness-levers study folder}
OUT=${3:?output folder}
EPOCHS=${EPOCHS:-6}
SPLITS=${SPLITS:-val test}
MRTGN=${MRTGN:-mrtgn}
PY=${PY:-python}
DEST="$OUT/extended-$SPEC"
if [ "$SPEC" = tracker-25m-1hz ]; then DEST="$OUT/extended"; fi  # run.sh's folder for the bundle's spec
G="$DEST/graphs"
NAME="mr-tgn.$SPEC.extended$([ "$EPOCHS" = 6 ] || echo ".${EPOCHS}epochs")${TAG:+.$TAG}"
SPEC_FILE=${SPEC_FILE:-$([ "$SPEC" = perfect ] && echo perfect || echo "scenarios/observation/$SPEC.toml")}
"$PY" docs/results/bundle-data/extend.py "$LEVERS/data/raw" "$LEVERS/data/graphs" \
    "$OUT/large-raw" "$SPEC_FILE" "$DEST"
run_seed() {
    local seed=$1 run="$OUT/runs/$NAME/seed-$1"
    if [ ! -f "$run/calibration.json" ]; then  # written last: the run is complete
        "$MRTGN" train "$G" --model mr-tgn --epochs "$EPOCHS" --seed "$seed" --out "$run" \
            ${CONFIG:+--config "$CONFIG"} $([ -f "$run/run.json" ] && echo --resume)
    fi
    for split in $SPLITS; do
        "$MRTGN" evaluate "$run" --data "$LEVERS/data/graphs" --split $split --threads 1 --out "$run/eval/$split-full"
        [ "$SPEC" = perfect ] || "$MRTGN" evaluate "$run" --data "$G" --split $split --threads 1 --out "$run/eval/$SPEC-$split-full"
    done
}
run_seed 0 & run_seed 1; wait
run_seed 2
