"""Learning-curve table and plot from the evaluations of runs trained on the subsets.

    python docs/results/learning-curve/plot.py RUNS_DIR OUT_DIR 74 222 740 [--seeds 0 1 2]

Reads RUNS_DIR/n-<N>/seed-<S>/eval/test-full/metrics.json (``mrtgn evaluate RUN --data SUBSET
--split test``: the same 111 test scenarios for every N) and writes OUT_DIR/learning_curve.png
(mean over the seeds, error bars one standard deviation) and OUT_DIR/learning_curve.md (mean ±
std, and each seed's IP).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402


FIGURES = (("IP", "ip_accuracy"), ("mission-only IP", "ip_mission_accuracy"), ("TA", "ta_accuracy"),
           ("same-team pair F1", "ta_pair_f1"), ("phase-3 IP", "phase3_ip"))


def _figures(metrics: dict) -> dict[str, float]:
    from mrtgn.eval import columns

    metrics = columns.upgrade_metrics(metrics)  # any metrics.json version
    return {**{key: columns.value(metrics, key) for _, key in FIGURES[:4]},
            "phase3_ip": columns.value(metrics, "3/ip_accuracy")}


def main() -> None:
    args = sys.argv[1:]
    seeds = [0]
    if "--seeds" in args:
        at = args.index("--seeds")
        seeds, args = [int(s) for s in args[at + 1:]], args[:at]
    runs, out, sizes = Path(args[0]), Path(args[1]), [int(n) for n in args[2:]]
    table: dict[int, list[dict[str, float]]] = {}
    for n in sizes:
        table[n] = [_figures(json.loads((runs / f"n-{n}" / f"seed-{s}" / "eval" / "test-full" / "metrics.json").read_text()))
                    for s in seeds]

    def cell(n: int, key: str) -> str:
        values = np.array([row[key] for row in table[n]])
        scale, unit, digits = (1.0, "", 3) if key == "ta_pair_f1" else (100.0, " %", 1)
        text = f"{scale * values.mean():.{digits}f}"
        if len(values) > 1:
            text += f" ± {scale * values.std(ddof=1):.{digits}f}"
        return text + unit

    lines = ["| first N scenarios (train + val among them) | " + " | ".join(name for name, _ in FIGURES) + " | IP per seed |",
             "|---" * (len(FIGURES) + 2) + "|"]
    lines += [f"| {n} | " + " | ".join(cell(n, key) for _, key in FIGURES) + " | "
              + ", ".join(f"{100 * row['ip_accuracy']:.1f}" for row in table[n]) + " |" for n in sizes]
    (out / "learning_curve.md").write_text("\n".join(lines) + "\n")
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for name, key in FIGURES:
        if key == "ta_pair_f1":
            continue
        values = np.array([[row[key] for row in table[n]] for n in sizes]) * 100.0  # (sizes, seeds)
        ax.errorbar(sizes, values.mean(1), yerr=values.std(1, ddof=1) if len(seeds) > 1 else None,
                    marker="o", capsize=3, label=name)
    ax.set_xscale("log")
    ax.set_xticks(sizes, [str(x) for x in sizes])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("first N scenarios of large.toml (train + val among them; one fixed test set)")
    ax.set_ylabel("test accuracy (%)")
    ax.set_title(f"MR-TGN learning curve, {len(seeds)} seed(s), 4 epochs")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
