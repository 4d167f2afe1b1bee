"""One CSV of run-sensor.sh measurements (or benchmark.sh's): a row per run group, split (or
set), observation and seed, from the evaluations' metrics.json, with the floors of the same graphs.

    python docs/results/bundle-data/sensor_csv.py OUT SPEC[:EPOCHS[:TAG]]... [--split val,test] > FILE.csv

A group is OUT/runs/mr-tgn.SPEC.extended[.EPOCHSepochs][.TAG]/ (EPOCHS default 6; TAG: a
lever's runs, run-sensor.sh's TAG, in the ``lever`` column); each of its
seed-*/eval/<set>-full/metrics.json is a row, where <set> is
``val`` / ``test`` (perfect states), ``<stem>-val`` / ``<stem>-test`` (through the spec
``<stem>``) or ``benchmark-<stem>`` (the benchmark set, split ``all``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

TRAIN_SCENARIOS = 92  # the default training split + 40 of large.toml (extend.py)
COLUMNS = ("model", "trained_on", "train_scenarios", "epochs", "lever", "split", "observation", "seed", "ip_accuracy",
           "ta_accuracy", "ta_pair_f1", "floor_ta_alone", "floor_ip_majority")


def where(folder: str) -> tuple[str, str]:
    """(split, observation) of an evaluation folder name without its ``-full``: ``val`` /
    ``test`` (perfect states), ``<stem>-val`` / ``<stem>-test`` (through spec ``<stem>``) or
    ``benchmark-<stem>`` (the benchmark set, ``<stem>`` or ``perfect``)."""
    if folder.startswith("benchmark-"):
        return "benchmark", folder.removeprefix("benchmark-")
    for split in ("val", "test"):
        if folder.endswith(f"-{split}"):
            return split, folder.removesuffix(f"-{split}")
    return folder, "perfect"


def group_rows(out: Path, spec: str, epochs: int, tag: str = "") -> list[list]:
    name = f"mr-tgn.{spec}.extended" + ("" if epochs == 6 else f".{epochs}epochs") + (f".{tag}" if tag else "")
    rows = []
    for metrics_file in sorted((out / "runs" / name).glob("seed-*/eval/*-full/metrics.json")):
        seed = int(metrics_file.parents[2].name.removeprefix("seed-"))
        split, observation = where(metrics_file.parent.name.removesuffix("-full"))
        m = json.loads(metrics_file.read_text())
        ref = m["reference"]
        rows.append(["mr-tgn", spec, TRAIN_SCENARIOS, epochs, tag or "none", split, observation, seed, m["ip"]["accuracy"],
                     m["ta"]["accuracy"], m["ta"]["f1"], ref["every_agent_alone"]["ta_accuracy"],
                     ref["majority_class"]["ip_accuracy"]])
    order = {"val": 0, "test": 1, "benchmark": 2}
    return sorted(rows, key=lambda r: (order.get(r[5], 3), r[6] != "perfect", r[6], r[7]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("groups", nargs="+", help="SPEC or SPEC:EPOCHS")
    parser.add_argument("--split", help="only these splits, comma-separated (val, test, benchmark)")
    args = parser.parse_args()
    keep = None if args.split is None else set(args.split.split(","))
    writer = csv.writer(sys.stdout, lineterminator="\n")
    writer.writerow(COLUMNS)
    for group in args.groups:
        spec, epochs, tag = (group.split(":") + ["", ""])[:3]
        writer.writerows(r for r in group_rows(args.out, spec, int(epochs or 6), tag) if keep is None or r[5] in keep)


if __name__ == "__main__":
    main()
