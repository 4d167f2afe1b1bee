"""summary.csv of the robustness-levers study: per variant and validation set (``perfect`` = the
split as simulated, else the observation it was seen through), the seed mean and sample
standard deviation of IP, TA and pair F1, the IP by phase and each seed's IP.

    python docs/results/robustness-levers/summarize.py out/robustness-levers > docs/results/robustness-levers/summary.csv
"""

from __future__ import annotations

import csv
import statistics
import sys
from collections import defaultdict
from pathlib import Path

FIGURES = ("ip_accuracy", "ta_accuracy", "ta_pair_f1", "1/ip_accuracy", "2/ip_accuracy", "3/ip_accuracy",
           "NM/ip_accuracy")


def main() -> None:
    with open(Path(sys.argv[1]) / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["variant"], r["observation"])].append(r)
    writer = csv.writer(sys.stdout, lineterminator="\n")
    writer.writerow(["variant", "val_observation", "seeds", *(f"{f}_mean" for f in FIGURES), "ip_accuracy_sd",
                     "ip_per_seed"])
    for (variant, observation), group in groups.items():
        group.sort(key=lambda r: int(r["seed"]))
        means = [statistics.mean(float(r[f]) for r in group) for f in FIGURES]
        ips = [float(r["ip_accuracy"]) for r in group]
        sd = statistics.stdev(ips) if len(ips) > 1 else 0.0
        writer.writerow([variant, observation, len(group), *(f"{m:.4f}" for m in means), f"{sd:.4f}",
                         " ".join(f"{v:.4f}" for v in ips)])


if __name__ == "__main__":
    main()
