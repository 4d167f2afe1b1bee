"""One MR-TGN training epoch of this checkout against another git revision, in the same run.

Each round trains MR-TGN (``ModelConfig()``, ``TrainConfig(epochs=E)`` without calibration, 1
thread) once per version, each in a child process, in alternating order (the pattern and
helpers of :mod:`bench.bench_predictor_ab`); the verdict is the median over rounds of the
per-round ratio base/new of the CPU time (``time.process_time``, robust to a shared machine) of
an epoch (training pass + validation; the training pass alone), of the whole ``train()`` call
(loading, fitting the statistics and computing the inputs included), and of the epoch's wall
time (``time/epoch_s``). Every child also reports a hash of the weights it ended with (both checkpoints'
averaged and raw weights) and of metrics.csv without its time column: the two versions must
agree bit for bit.

The graph folder is a subset of ``--graphs`` (its first ``--train`` training and ``--val``
validation scenarios, linked), or, without it, ``--count`` scenarios of scenarios/default.toml
simulated and built by this checkout. The subset gets a ``normalization.json`` (the paper
statistics of its training split) for revisions whose graph folders carried one.

    .venv/bin/python -m bench.bench_epoch_ab [--base a855baa] [--graphs GRAPH_DIR] [--train 8]
        [--val 3] [--count 12] [--epochs 1] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def measure(graphs: str, epochs: int) -> dict:
    """Train once in this process (the child); times, and hashes of what it wrote."""
    import csv
    import hashlib

    import mrtgn.model.train as training
    from mrtgn.model.checkpoint import load_checkpoint
    from mrtgn.model.trainconfig import TrainConfig

    cpu = {"train_pass": 0.0, "validate": 0.0}

    def timed(fn, key):
        def wrapper(*args, **kwargs):
            c0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                cpu[key] += time.process_time() - c0
        return wrapper

    training._train_epoch = timed(training._train_epoch, "train_pass")  # both versions call these by name
    training.validate = timed(training.validate, "validate")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        c0 = time.process_time()
        result = training.train(graphs, out, model_name="mr-tgn",
                                train_config=TrainConfig(epochs=epochs, calibrate_team_decoder=False, num_threads=1))
        train_cpu = time.process_time() - c0
        weights = hashlib.sha256()
        for name in ("best.pt", "last.pt"):
            ckpt = load_checkpoint(out / "checkpoints" / name)
            for state in (ckpt.model_state, ckpt.raw_model_state or {}):
                for key in sorted(state):
                    weights.update(key.encode())
                    weights.update(state[key].detach().contiguous().numpy().tobytes())
        with open(out / "metrics.csv", newline="") as f:
            rows = [{k: v for k, v in row.items() if not k.startswith("time/")} for row in csv.DictReader(f)]
        metrics = hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()
    return {"epoch_cpu": (cpu["train_pass"] + cpu["validate"]) / epochs, "train_pass_cpu": cpu["train_pass"] / epochs,
            "train_cpu": train_cpu, "epoch_wall": statistics.median(row["time/epoch_s"] for row in result.metrics),
            "weights": weights.hexdigest()[:16], "metrics": metrics[:16]}


def subset(source: Path, out: Path, n_train: int, n_val: int) -> None:
    """``out``: the first ``n_train`` / ``n_val`` scenarios of ``source``'s splits, linked, with the
    paper statistics of that training split as ``normalization.json``."""
    from mrtgn.dataset.folder import load_graphs
    from mrtgn.dataset.pipeline import fit_pipeline, write_pipeline

    splits = json.loads((source / "splits.json").read_text())
    manifest = json.loads((source / "manifest.json").read_text())
    keep = {"train": splits["train"][:n_train], "val": splits["val"][:n_val], "test": []}
    ids = set(keep["train"] + keep["val"])
    manifest["scenarios"] = [e for e in manifest["scenarios"] if e["scenario_id"] in ids]
    out.mkdir(parents=True)
    for entry in manifest["scenarios"]:
        os.symlink(source.resolve() / entry["file"], out / entry["file"])
    (out / "splits.json").write_text(json.dumps({**splits, **keep}, indent=1))
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    write_pipeline(out / "normalization.json", fit_pipeline(load_graphs(out).split("train"), "paper"))


def simulated(tmp: Path, count: int) -> Path:
    """``count`` scenarios of the default recipe, simulated and built by this checkout."""
    mrtgn = [sys.executable, "-m", "mrtgn.cli"]
    subprocess.run(mrtgn + ["simulate", str(REPO / "scenarios" / "default.toml"), "--count", str(count),
                            "--out", str(tmp / "raw")], check=True, capture_output=True)
    subprocess.run(mrtgn + ["build-graphs", str(tmp / "raw"), "--out", str(tmp / "built")], check=True,
                   capture_output=True)
    return tmp / "built"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", default="a855baa", help="git revision to compare against")
    parser.add_argument("--graphs", default=None, help="a built graph folder to take the subset from")
    parser.add_argument("--train", type=int, default=8)
    parser.add_argument("--val", type=int, default=3)
    parser.add_argument("--count", type=int, default=12, help="scenarios to simulate without --graphs")
    parser.add_argument("--epochs", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.child, args.epochs)))
        return
    from bench.bench_predictor_ab import alternate, base_checkout, run_child  # the parent runs in the repo

    with tempfile.TemporaryDirectory() as tmp:
        source = Path(args.graphs) if args.graphs else simulated(Path(tmp), args.count)
        graphs = Path(tmp) / "graphs"
        subset(source, graphs, args.train, args.val)
        argv = [str(Path(__file__).resolve()), "--child", str(graphs), "--epochs", str(args.epochs)]
        with base_checkout(args.base) as base_path:
            versions = {"base": base_path, "new": None}
            rows = alternate(args.rounds, lambda name: run_child(argv, versions[name]))
    print(f"MR-TGN training, {args.epochs} epoch(s), {args.train} train / {args.val} val scenarios, 1 thread; "
          f"base {args.base} against this checkout, {args.rounds} rounds in alternating order")
    for key in ("epoch_cpu", "train_pass_cpu", "train_cpu", "epoch_wall"):
        ratios = [b[key] / n[key] for b, n in zip(rows["base"], rows["new"])]
        print(f"{key:>14}: base {statistics.median(r[key] for r in rows['base']):7.2f} s, new "
              f"{statistics.median(r[key] for r in rows['new']):7.2f} s; base/new per round "
              f"{' '.join(f'{r:.2f}' for r in ratios)}, median {statistics.median(ratios):.2f}")
    same = {key: {r[key] for r in rows["base"] + rows["new"]} for key in ("weights", "metrics")}
    for key, values in same.items():
        print(f"{key:>14}: {'equal in every child' if len(values) == 1 else 'DIFFER: ' + ' '.join(sorted(values))}")
    if any(len(values) > 1 for values in same.values()):
        sys.exit(1)


if __name__ == "__main__":
    main()
