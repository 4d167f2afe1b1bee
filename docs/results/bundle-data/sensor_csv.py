"""One CSV of a run-sensor.sh measurement (or benchmark.sh's): a row per split (or set),
observation and seed, from the evaluations' metrics.json, with the floors of the same graphs.

    python docs/results/bundle-data/sensor_csv.py OUT SPEC [EPOCHS] > docs/results/bundle-data/SPEC.csv

OUT/runs/mr-tgn.SPEC.extended[.EPOCHSepochs]/seed-*/eval/<set>-full/metrics.json, where <set> is
``val`` / ``test`` (perfect states), ``SPEC-val`` / ``SPEC-test`` (through SPEC) or
``benchmark-<observation>`` (the benchmark set, split ``all``).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

TRAIN_SCENARIOS = 92  # the default training split + 40 of large.toml (extend.py)
COLUMNS = ("model", "trained_on", "train_scenarios", "epochs", "split", "observation", "seed", "ip_accuracy",
           "ta_accuracy", "ta_pair_f1", "floor_ta_alone", "floor_ip_majority")


def where(folder: str, spec: str) -> tuple[str, str]:
    """(split, observation) of an evaluation folder name without its ``-full``."""
    if folder.startswith("benchmark-"):
        return "benchmark", folder.removeprefix("benchmark-")
    if folder.startswith(f"{spec}-"):
        return folder.removeprefix(f"{spec}-"), spec
    return folder, "perfect"


def main() -> None:
    out, spec = Path(sys.argv[1]), sys.argv[2]
    epochs = int(sys.argv[3]) if len(sys.argv) > 3 else 6
    name = f"mr-tgn.{spec}.extended" + ("" if epochs == 6 else f".{epochs}epochs")
    rows = []
    for metrics_file in sorted((out / "runs" / name).glob("seed-*/eval/*-full/metrics.json")):
        seed = int(metrics_file.parents[2].name.removeprefix("seed-"))
        split, observation = where(metrics_file.parent.name.removesuffix("-full"), spec)
        m = json.loads(metrics_file.read_text())
        ref = m["reference"]
        rows.append(["mr-tgn", spec, TRAIN_SCENARIOS, epochs, split, observation, seed, m["ip"]["accuracy"],
                     m["ta"]["accuracy"], m["ta"]["f1"], ref["every_agent_alone"]["ta_accuracy"],
                     ref["majority_class"]["ip_accuracy"]])
    order = {"val": 0, "test": 1, "benchmark": 2}
    rows.sort(key=lambda r: (order.get(r[4], 3), r[5] != "perfect", r[5], r[6]))
    writer = csv.writer(sys.stdout, lineterminator="\n")
    writer.writerow(COLUMNS)
    writer.writerows(rows)


if __name__ == "__main__":
    main()
