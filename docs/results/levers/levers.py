"""Lever study: train MR-TGN (or another model) variants on one graph folder, same seeds and epoch
budget, and compare them on the *validation* split (the test split is never looked at here).

    python docs/results/levers/levers.py SPEC.json --graphs GRAPH_DIR --out OUT_DIR [--workers 2]

SPEC.json: {"epochs": E, "seeds": [...], "variants": [{"name", "model"?, "model_config"?: {...},
"train_config"?: {...}}]} (ModelConfig / TrainConfig fields). Each run goes to
OUT_DIR/<variant>/seed-<s>/ (a normal run folder; a rerun resumes or skips finished runs).
Printed per variant, mean +- std over seeds: validation IP at the best epoch (the checkpoint a
run keeps), the mean of the last two epochs (less dependent on one lucky epoch), validation TA
at 0.5, and, from calibration.json, the TA / same-team pair F1 at the calibrated threshold.
"""

from __future__ import annotations

import argparse
import csv
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np


def _run(job: tuple) -> tuple[str, int, list[dict], dict | None]:
    graphs, out_root, name, model, seed, epochs, model_fields, train_fields = job
    from mrtgn.model.config import ModelConfig
    from mrtgn.model.train import train
    from mrtgn.model.trainconfig import TrainConfig

    out = Path(out_root) / name / f"seed-{seed}"
    metrics = out / "metrics.csv"
    if not metrics.is_file() or len(list(csv.DictReader(metrics.open()))) < epochs or not (out / "calibration.json").is_file():
        train(graphs, out, model_name=model, model_config=ModelConfig(**model_fields),
              train_config=TrainConfig(epochs=epochs, seed=seed, num_threads=1, **train_fields),
              resume=out.exists())
    cal = out / "calibration.json"
    return name, seed, list(csv.DictReader(metrics.open())), json.loads(cal.read_text()) if cal.is_file() else None


def _fmt(values: list[float]) -> str:
    return f"{100 * np.mean(values):5.1f} +- {100 * np.std(values):3.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec")
    parser.add_argument("--graphs", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    spec = json.loads(Path(args.spec).read_text())
    jobs = [(args.graphs, args.out, v["name"], v.get("model", "mr-tgn"), s, spec["epochs"],
             v.get("model_config", {}), v.get("train_config", {}))
            for v in spec["variants"] for s in spec["seeds"]]
    results: dict[str, dict[int, tuple]] = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for name, seed, rows, cal in pool.map(_run, jobs):
            results.setdefault(name, {})[seed] = (rows, cal)
    print(f"| variant | val IP, best epoch | val IP, last 2 epochs | val TA at 0.5, last 2 | "
          f"calibrated: threshold, val TA, pair F1 | per-seed best IP |")
    print("|---|---|---|---|---|---|")
    for v in spec["variants"]:
        runs = results[v["name"]].values()
        best = [max(float(r["val/ip_accuracy"]) for r in rows) for rows, _ in runs]
        last2 = [np.mean([float(r["val/ip_accuracy"]) for r in rows[-2:]]) for rows, _ in runs]
        ta = [np.mean([float(r["val/ta_accuracy"]) for r in rows[-2:]]) for rows, _ in runs]
        cal_cells = "n/a"
        cals = [c for _, c in runs if c and c["thresholds"]]
        if cals:
            picked = [next(r for r in c["sweep"]["components"] if r["threshold"] == c["thresholds"]["components"])
                      for c in cals]
            cal_cells = (f"{np.mean([p['threshold'] for p in picked]):.2f}, {_fmt([p['ta_accuracy'] for p in picked])}, "
                         f"{np.mean([p['pair_f1'] for p in picked]):.3f}")
        print(f"| {v['name']} | {_fmt(best)} | {_fmt(last2)} | {_fmt(ta)} | {cal_cells} | "
              f"{[round(100 * b, 1) for b in best]} |")


if __name__ == "__main__":
    main()
