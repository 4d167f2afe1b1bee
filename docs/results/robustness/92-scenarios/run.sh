#!/usr/bin/env bash
# Issue 23's robustness curve with the 92-scenario recipe (../../bundle-data/): MR-TGN and TGN
# trained on the default training split plus 40 large.toml scenarios, on perfect states and
# through tracker-25m-1hz, seeds 0-2, 6 epochs, scored on the default test split (full history)
# seen through every setting of ../observation/ (the two sweeps) and the shipped tracker-50m-2s
# and radar specs. Run after ../../bundle-data/run.sh and its run-sensor.sh for perfect,
# tracker-50m-2s and radar (which train the MR-TGN runs and build the 92-scenario graphs):
#
#   bash docs/results/robustness/92-scenarios/run.sh out/robustness-levers out/bundle-data
#   python docs/results/robustness/92-scenarios/collect.py out/bundle-data
set -euo pipefail
LEVERS=${1:?the robustness-levers study folder (the default dataset: data/raw, data/graphs)}
OUT=${2:?the bundle-data output folder}
MRTGN=${MRTGN:-mrtgn}
SWEEP=(sigma-0m-1s sigma-10m-1s sigma-25m-1s sigma-50m-1s sigma-100m-1s interval-0.1s-25m interval-2s-25m interval-4s-25m)
for stem in "${SWEEP[@]}"; do  # the default dataset as each setting sees it (its own split: the default's)
    "$MRTGN" build-graphs "$LEVERS/data/raw" --out "$OUT/observed/$stem" --workers 2 \
        --observation "docs/results/robustness/observation/$stem.toml"
done
for stem in tracker-50m-2s radar; do
    "$MRTGN" build-graphs "$LEVERS/data/raw" --out "$OUT/observed/$stem" --workers 2 \
        --observation "scenarios/observation/$stem.toml"
done
train() {  # model, training observation, graph folder
    local seed run
    for seed in 0 1 2; do
        run="$OUT/runs/$1.$2.extended/seed-$seed"
        [ -f "$run/calibration.json" ] || "$MRTGN" train "$3" --model "$1" --epochs 6 --seed "$seed" --out "$run" \
            $([ -f "$run/run.json" ] && echo --resume)
    done
}
train tgn perfect "$OUT/extended-perfect/graphs" & train tgn tracker-25m-1hz "$OUT/extended/graphs"; wait
score() {  # run group, test observation stems...
    local group=$1 seed stem at data; shift
    for seed in 0 1 2; do
        for stem in "$@"; do
            at="$OUT/runs/$group/seed-$seed/eval/$([ "$stem" = perfect ] && echo test-full || echo "$stem-test-full")"
            data=$([ "$stem" = perfect ] && echo "$LEVERS/data/graphs" || echo "$OUT/observed/$stem")
            [ -f "$at/metrics.json" ] || "$MRTGN" evaluate "$OUT/runs/$group/seed-$seed" --data "$data" --split test \
                --threads 1 --out "$at" > /dev/null
        done
    done
}
score mr-tgn.perfect.extended perfect "${SWEEP[@]}" tracker-50m-2s radar &
score tgn.perfect.extended perfect "${SWEEP[@]}"; wait
score mr-tgn.tracker-25m-1hz.extended perfect "${SWEEP[@]}" tracker-50m-2s radar &
score tgn.tracker-25m-1hz.extended perfect "${SWEEP[@]}"; wait
score mr-tgn.tracker-50m-2s.extended perfect tracker-50m-2s & score mr-tgn.radar.extended perfect radar; wait
