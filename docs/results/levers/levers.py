"""A record, not a live tool: how levers rounds 1-26 were run, against the code of those rounds
(README.md here, "How rounds run now"); new rounds run through ``mrtgn experiment`` with a study
spec (``splits = ["val"]``, ``[[variants]]``, ``[[eval_sets]]``).

Lever study: train MR-TGN (or another model) variants on one graph folder, same seeds and epoch
budget, and compare them on the *validation* split (the test split is never looked at here).

    python docs/results/levers/levers.py SPEC.json --graphs GRAPH_DIR --out OUT_DIR [--workers 2]

SPEC.json: {"epochs": E, "seeds": [...], "variants": [{"name", "model"?, "model_config"?: {...},
"train_config"?: {...}}]} (ModelConfig / TrainConfig fields). Each run goes to
OUT_DIR/<variant>/seed-<s>/ (a normal run folder; a rerun resumes or skips finished runs).
Printed per variant, mean +- std over seeds: validation IP at the best epoch (the checkpoint a
run keeps), the mean of the last two epochs (less dependent on one lucky epoch), validation TA
at 0.5, and, from calibration.json, the TA / same-team pair F1 at the calibrated threshold.

``--second-val FOLDER``: also score each run's kept checkpoint on the validation split of another
graph folder from the same distributions (``subset.py`` makes one from ``scenarios/large.toml``:
40 validation scenarios, 16 SSS and 18 EPS teams, against the default split's 3 and 8), and print
IP, mission IP, SSS / EPS recall, phase-2 / phase-3 IP and pair F1 there; ``--team-decoder D``
decodes the teams there with decoder D at its calibrated threshold instead of the run's own. The default validation
split is too small to rank levers on SSS against EPS (README, "A second validation set").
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
    parser.add_argument("--second-val", help="another graph folder whose validation split scores every run too")
    parser.add_argument("--team-decoder", default=None,
                        help="decode the second-val teams with this decoder (its calibrated threshold) instead of the run's")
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
    if args.second_val:
        jobs = [(str(Path(args.out) / v["name"] / f"seed-{s}"), args.second_val, args.team_decoder)
                for v in spec["variants"] for s in spec["seeds"]]
        with ProcessPoolExecutor(args.workers) as pool:
            scores = dict(zip(jobs, pool.map(_second_val, jobs)))
        decoder = f", teams by {args.team_decoder}" if args.team_decoder else ""
        print(f"\nSecond validation set {args.second_val} (kept checkpoint{decoder}, mean +- std over seeds):\n")
        print("| variant | IP | mission IP | SSS recall | EPS recall | phase-2 IP | phase-3 IP | pair F1 | IP per seed |")
        print("|---|---|---|---|---|---|---|---|---|")
        for v in spec["variants"]:
            rows = [scores[(str(Path(args.out) / v["name"] / f"seed-{s}"), args.second_val, args.team_decoder)]
                    for s in spec["seeds"]]
            cells = " | ".join(_fmt([r[k] for r in rows]) for k in ("ip", "ip_mission", "sss", "eps", "ph2", "ph3"))
            print(f"| {v['name']} | {cells} | {np.mean([r['f1'] for r in rows]):.3f} | "
                  f"{[round(100 * r['ip'], 1) for r in rows]} |")


def _second_val(job: tuple[str, str, str | None]) -> dict[str, float]:
    """The kept checkpoint of one run scored on another folder's validation split (cached in
    RUN/eval/second-val/, or RUN/eval/second-val-DECODER/ with another team decoder)."""
    from mrtgn.eval.evaluate import evaluate_run
    from mrtgn.model.device import torch_threads

    run, graphs, decoder = job
    out = Path(run) / "eval" / ("second-val" if decoder is None else f"second-val-{decoder}")
    metrics_path = out / "metrics.json"
    if metrics_path.is_file() and json.loads(metrics_path.read_text())["data"]["dir"] == str(Path(graphs)):
        m = json.loads(metrics_path.read_text())
    else:
        with torch_threads(1):
            m = evaluate_run(run, graphs, split="val", out_dir=out, team_decoder=decoder)
    from mrtgn.eval import columns

    m = columns.upgrade_metrics(m)  # any metrics.json version in today's layout
    labels, confusion = m["ip"]["confusion_labels"], np.asarray(m["ip"]["confusion"], dtype=float)
    recall = {name: confusion[i, i] / max(confusion[i].sum(), 1.0) for i, name in enumerate(labels)}
    return {"ip": m["ip"]["accuracy"], "ip_mission": m["ip_mission"]["accuracy"], "sss": recall["SSS"],
            "eps": recall["EPS"], "ph2": m["by_phase"]["2"]["ip_accuracy"], "ph3": m["by_phase"]["3"]["ip_accuracy"],
            "f1": columns.value(m, "ta_pair_f1")}


if __name__ == "__main__":
    main()
