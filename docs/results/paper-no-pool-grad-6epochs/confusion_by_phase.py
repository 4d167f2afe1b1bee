"""Intent confusion by phase, summed over a variant's seeds, from the study's predictions.

    python confusion_by_phase.py STUDY_RUNS VARIANT [--eval test-full]

Prints one table per phase (rows true intent, columns predicted; observed agent-samples with a
known intent), the evidence for what caps IP: phase 1 holds the SSS/EPS samples that the
simulator makes ambiguous by design.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

INTENTS = ["SSS", "EPS", "ASS", "Recon", "NM"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("variant")
    parser.add_argument("--eval", default="test-full")
    args = parser.parse_args()
    frames = [pd.read_parquet(p) for p in sorted((args.runs / args.variant).glob(f"seed-*/eval/{args.eval}/predictions.parquet"))]
    d = pd.concat(frames)
    d = d[d.observed & d.intent.isin(INTENTS)]
    for phase, name in ((1, "phase 1"), (2, "phase 2"), (3, "phase 3"), (0, "NM (no phase)")):
        part = d[d.phase == phase]
        if part.empty:
            continue
        table = np.zeros((5, 5), dtype=int)
        code = {name: k for k, name in enumerate(INTENTS)}
        np.add.at(table, (part.intent.map(code).to_numpy(), part.intent_pred.map(code).to_numpy()), 1)
        shown = [i for i in range(5) if table[i].sum() or table[:, i].sum()]
        print(f"\n{name}: {len(frames)} seeds, {int(table.sum())} agent-samples, "
              f"IP {100 * np.trace(table) / table.sum():.1f} %\n")
        print("| true \\ predicted | " + " | ".join(INTENTS[j] for j in shown) + " | recall |")
        print("|---" * (len(shown) + 2) + "|")
        for i in shown:
            row = table[i]
            recall = f"{100 * row[i] / row.sum():.1f} %" if row.sum() else "--"
            print(f"| {INTENTS[i]} | " + " | ".join(str(row[j]) for j in shown) + f" | {recall} |")


if __name__ == "__main__":
    main()
