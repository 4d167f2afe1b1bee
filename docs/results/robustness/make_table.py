"""Issue 23's robustness table and curve from a finished `robustness` study folder.

Reads the study's ``results.csv`` (columns ``variant, model, seed, split, eval_set, observe,
trained_on, observation`` and the scores) and, for the floors, each evaluation's
``metrics.json`` (``reference``: every agent alone for TA, the majority class for IP). Writes,
beside this file:

- ``results.csv``: one row per model, training observation, test observation and seed, the
  default test split, full history (``model, trained_on, observation, seed, ip_accuracy,
  ta_accuracy, ta_pair_f1`` and the floors ``floor_ta_alone, floor_ip_majority``), fractions;
- ``summary.csv``: the same, averaged over seeds (mean and std);
- ``robustness.png``: IP and pair F1 against position sigma (1 s updates) and against the
  update interval (25 m), one line per model and training observation.

    python docs/results/robustness/make_table.py out/robustness
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

HERE = Path(__file__).resolve().parent
SCORES = ("ip_accuracy", "ta_accuracy", "ta_pair_f1")
FLOORS = ("floor_ta_alone", "floor_ip_majority")
SIGMA_SWEEP = re.compile(r"^sigma-(?P<value>[0-9.]+)m-1s$")
INTERVAL_SWEEP = re.compile(r"^interval-(?P<value>[0-9.]+)s-25m$")


def _eval_folder(study: Path, row: pd.Series) -> Path:
    name = f"{row.split}-{row.observe}" if row.eval_set == row.split else f"{row.eval_set}-{row.split}-{row.observe}"
    return study / "runs" / row.variant / f"seed-{row.seed}" / "eval" / name


def _floors(metrics_file: Path) -> dict[str, float]:
    ref = json.loads(metrics_file.read_text())["reference"]
    return {"floor_ta_alone": ref["every_agent_alone"]["ta_accuracy"],
            "floor_ip_majority": ref["majority_class"]["ip_accuracy"]}


def robustness_rows(study: Path) -> pd.DataFrame:
    res = pd.read_csv(study / "results.csv")
    res = res[(res["split"] == "test") & (res["observe"] == "full")].copy()
    floors = pd.DataFrame([_floors(_eval_folder(study, r) / "metrics.json") for r in res.itertuples()],
                          index=res.index)
    out = pd.concat([res[["model", "trained_on", "observation", "seed", *SCORES]], floors], axis=1)
    return out.sort_values(["model", "trained_on", "observation", "seed"]).reset_index(drop=True)


def summary(rows: pd.DataFrame) -> pd.DataFrame:
    grouped = rows.groupby(["model", "trained_on", "observation"])
    table = grouped[[*SCORES, *FLOORS]].mean()
    for score in SCORES:
        table[f"{score}_std"] = grouped[score].std(ddof=1)
    table["seeds"] = grouped.size()
    return table.reset_index()


def _sweep(table: pd.DataFrame, pattern: re.Pattern, shared: dict[str, float]) -> pd.DataFrame:
    """The rows of one sweep with their x value; ``shared``: settings of the other sweep that
    are also a point of this one (the 25 m, 1 s setting is both sweeps' point)."""
    values = table["observation"].str.extract(pattern)["value"].astype(float)
    values = values.fillna(table["observation"].map(shared))
    return table[values.notna()].assign(x=values[values.notna()]).sort_values("x")


def plot(table: pd.DataFrame, path: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharey="row")
    sweeps = ((SIGMA_SWEEP, {}, "position sigma (m), 1 s updates"),
              (INTERVAL_SWEEP, {"sigma-25m-1s": 1.0}, "update interval (s), 25 m sigma"))
    for col, (pattern, shared, xlabel) in enumerate(sweeps):
        sweep = _sweep(table, pattern, shared)
        for (model, trained_on), line in sweep.groupby(["model", "trained_on"]):
            for row_i, score in enumerate(("ip_accuracy", "ta_pair_f1")):
                ax = axes[row_i, col]
                ax.errorbar(line["x"], 100 * line[score], yerr=100 * line[f"{score}_std"], marker="o",
                            capsize=3, label=f"{model}, trained on {trained_on}")
        floor = sweep.groupby("x")["floor_ip_majority"].mean()
        axes[0, col].plot(floor.index, 100 * floor.values, "k:", label="majority class (IP floor)")
        axes[1, col].set_xlabel(xlabel)
    axes[0, 0].set_ylabel("test IP (%)")
    axes[1, 0].set_ylabel("test same-team pair F1 (%)")
    axes[0, 1].legend(fontsize=7, loc="lower left")
    fig.suptitle("Robustness to the observation (default test split, 3 seeds, mean ± std)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", type=Path)
    args = parser.parse_args()
    rows = robustness_rows(args.study)
    rows.to_csv(HERE / "results.csv", index=False)
    table = summary(rows)
    table.to_csv(HERE / "summary.csv", index=False, float_format="%.4f")
    plot(table, HERE / "robustness.png")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
