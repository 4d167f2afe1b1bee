#!/usr/bin/env bash
# Issue 23: the 92-scenario models of run-sensor.sh scored on the 200-scenario benchmark set
# (scenarios/benchmark.toml, never trained or tuned on), on perfect states and as the shipped
# trackers see it: each observed model through its own spec, the perfect-state model on perfect
# states and through both; with RADAR=1 also the 12-epoch radar model (run-sensor.sh radar,
# EPOCHS=12) through radar.toml (a Stone Soup build of the 200 scenarios: minutes). Split `all`,
# full history; one row per model, set and seed in benchmark.csv:
#   python docs/results/bundle-data/sensor_csv.py OUT perfect tracker-25m-1hz tracker-50m-2s radar:12 \
#       --split benchmark > docs/results/bundle-data/benchmark.csv BENCH_RAW: the set's raw trajectories (the paper-claims study's
# OUT/eval-sets/benchmark/raw, or `mrtgn simulate scenarios/benchmark.toml --out BENCH_RAW`).
#
#   bash docs/results/bundle-data/benchmark.sh out/paper-claims/eval-sets/benchmark/raw out/bundle-data
set -euo pipefail
BENCH_RAW=${1:?the benchmark set raw folder}
OUT=${2:?the run-sensor.sh output folder}
MRTGN=${MRTGN:-mrtgn}
"$MRTGN" build-graphs "$BENCH_RAW" --out "$OUT/benchmark/perfect" --workers 2
SPECS="tracker-25m-1hz tracker-50m-2s$([ "${RADAR:-0}" = 1 ] && echo ' radar')"
for spec in $SPECS; do
    "$MRTGN" build-graphs "$BENCH_RAW" --out "$OUT/benchmark/$spec" --workers 2 \
        --observation "scenarios/observation/$spec.toml"
done
score() {  # run name, observation seen through; every seed
    local name=$1 seen=$2 seed
    for seed in 0 1 2; do
        local run="$OUT/runs/$name/seed-$seed" at="$OUT/runs/$name/seed-$seed/eval/benchmark-$seen-full"
        [ -f "$at/metrics.json" ] || "$MRTGN" evaluate "$run" --data "$OUT/benchmark/$seen" --split all \
            --threads 1 --out "$at"
    done
}
score mr-tgn.tracker-25m-1hz.extended tracker-25m-1hz & score mr-tgn.tracker-50m-2s.extended tracker-50m-2s; wait
score mr-tgn.perfect.extended perfect & score mr-tgn.perfect.extended tracker-25m-1hz; wait
score mr-tgn.perfect.extended tracker-50m-2s
if [ "${RADAR:-0}" = 1 ]; then score mr-tgn.radar.extended.12epochs radar; fi
