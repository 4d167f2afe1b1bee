"""val.csv of the bundle-data measurement (run.sh): one row per training data, seed and
validation set, from the evaluations' metrics.json; a mean row per training data and set.

    python docs/results/bundle-data/collect.py LEVERS_STUDY OUT > docs/results/bundle-data/val.csv
"""

from __future__ import annotations

import csv
import json
import statistics
import sys
from pathlib import Path

RUNS = {"default-52": ("{levers}/runs/mr-tgn.tracker-25m-1hz", 52),
        "default-52+large-40": ("{out}/runs/mr-tgn.tracker-25m-1hz.extended", 92)}
SETS = {"perfect": "val-full", "sigma-25m-1s": "sigma-25m-1s-val-full"}
FIGURES = (("ip_accuracy", ("ip", "accuracy")), ("ta_accuracy", ("ta", "accuracy")), ("ta_pair_f1", ("ta", "f1")))


def main() -> None:
    levers, out = sys.argv[1], sys.argv[2]
    writer = csv.writer(sys.stdout, lineterminator="\n")
    writer.writerow(["trained_on", "train_scenarios", "val_set", "seed", *(name for name, _ in FIGURES)])
    for trained_on, (pattern, count) in RUNS.items():
        for val_set, folder in SETS.items():
            rows = []
            for seed in (0, 1, 2):
                m = json.loads((Path(pattern.format(levers=levers, out=out)) / f"seed-{seed}" / "eval" / folder
                                / "metrics.json").read_text())
                values = [m[a][b] for _, (a, b) in FIGURES]
                rows.append(values)
                writer.writerow([trained_on, count, val_set, seed, *(f"{v:.4f}" for v in values)])
            writer.writerow([trained_on, count, val_set, "mean",
                             *(f"{statistics.mean(col):.4f}" for col in zip(*rows))])


if __name__ == "__main__":
    main()
