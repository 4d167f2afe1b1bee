"""The robustness table and curve of run.sh (the 92-scenario recipe), in the format of
``../results.csv``: one row per model, training observation, test observation and seed, the
default test split, full history, fractions, with the floors of the scored graphs; a
``summary.csv`` of seed means and standard deviations and the figure ``robustness.png``
(``../make_table.py``'s). Writes beside this file.

    python docs/results/robustness/92-scenarios/collect.py out/bundle-data
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from make_table import SCORES, plot, summary  # noqa: E402

EPOCHS_SUFFIX = ".extended"  # run groups: OUT/runs/<model>.<trained_on>.extended/seed-<s>/


def rows(out: Path) -> pd.DataFrame:
    found = []
    for metrics_file in sorted((out / "runs").glob(f"*{EPOCHS_SUFFIX}/seed-*/eval/*test-full/metrics.json")):
        group = metrics_file.parents[3].name.removesuffix(EPOCHS_SUFFIX)
        model, trained_on = group.split(".", 1)
        at = metrics_file.parent.name.removesuffix("-full")
        observation = "perfect" if at == "test" else at.removesuffix("-test")
        m = json.loads(metrics_file.read_text())
        ref = m["reference"]
        found.append({"model": model, "trained_on": trained_on, "observation": observation,
                      "seed": int(metrics_file.parents[2].name.removeprefix("seed-")),
                      "ip_accuracy": m["ip"]["accuracy"], "ta_accuracy": m["ta"]["accuracy"],
                      "ta_pair_f1": m["ta"]["f1"], "floor_ta_alone": ref["every_agent_alone"]["ta_accuracy"],
                      "floor_ip_majority": ref["majority_class"]["ip_accuracy"]})
    table = pd.DataFrame(found)
    return table.sort_values(["model", "trained_on", "observation", "seed"]).reset_index(drop=True)


def main() -> None:
    table = rows(Path(sys.argv[1]))
    table.to_csv(HERE / "results.csv", index=False)
    means = summary(table)
    means.to_csv(HERE / "summary.csv", index=False, float_format="%.4f")
    plot(means, HERE / "robustness.png")
    print(means[["model", "trained_on", "observation", *SCORES, "seeds"]].to_string(
        index=False, float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
