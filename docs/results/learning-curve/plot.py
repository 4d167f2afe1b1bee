"""Learning-curve table and plot from the evaluations of runs trained on the subsets.

    python docs/results/learning-curve/plot.py RUNS_DIR OUT_DIR 74 222 740

Reads RUNS_DIR/n-<N>/eval/test-full/metrics.json (``mrtgn evaluate RUN --data SUBSET --split
test``: the same 111 test scenarios for every N) and writes OUT_DIR/learning_curve.png and
OUT_DIR/learning_curve.md.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402


def main() -> None:
    runs, out, sizes = Path(sys.argv[1]), Path(sys.argv[2]), [int(n) for n in sys.argv[3:]]
    rows = []
    for n in sizes:
        m = json.loads((runs / f"n-{n}" / "eval" / "test-full" / "metrics.json").read_text())
        splits = json.loads((runs / f"n-{n}" / "run.json").read_text()).get("dataset", {})
        rows.append((n, m["ip_accuracy"], m.get("ip_mission_accuracy"), m["ta_accuracy"], m.get("ta_pair_f1"),
                     m["by_phase"]["3"]["ip_accuracy"]))
    lines = ["| first N scenarios (train + val among them) | IP | mission-only IP | TA | same-team pair F1 | phase-3 IP |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {n} | {100 * ip:.1f} % | {100 * mip:.1f} % | {100 * ta:.1f} % | {f1:.3f} | {100 * p3:.1f} % |"
              for n, ip, mip, ta, f1, p3 in rows]
    (out / "learning_curve.md").write_text("\n".join(lines) + "\n")
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    xs = [r[0] for r in rows]
    for k, label in ((1, "IP"), (2, "mission-only IP"), (3, "TA"), (5, "phase-3 IP")):
        ax.plot(xs, [100 * r[k] for r in rows], marker="o", label=label)
    ax.set_xscale("log")
    ax.set_xticks(xs, [str(x) for x in xs])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("first N scenarios of large.toml (train + val among them; one fixed test set)")
    ax.set_ylabel("test accuracy (%)")
    ax.set_title("MR-TGN learning curve, seed 0, 4 epochs")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
