"""GPU check (a prepared script for a machine with a CUDA GPU and a CUDA build of torch):
one MR-TGN training epoch on the default dataset on the GPU against the CPU in the same run,
and the streaming Predictor's latency at 30 and 200 agents on both.

1. Data: ``--graphs DIR`` (a built default dataset), else ``scenarios/default.toml`` simulated and
   built into ``--work`` with every core (the per-scenario cost on this machine is printed too).
2. Training: ``mrtgn.model.train.train`` of ``mr-tgn`` (default ModelConfig and TrainConfig:
   batch 8, window 20) for ``--epochs`` epoch(s) on ``cpu`` with each of ``--threads`` and on
   ``cuda``; the epoch time is metrics.csv's ``time/epoch_s`` (training pass + validation), the
   validation accuracies show the runs agree (GPU floats differ from the CPU's in the last bits).
3. Predictor: ``Predictor.step`` per sample (features + one model step + decode), median and
   p90 over ``--samples`` samples after 10 warm-up: the dense engine on 1 CPU thread (it runs in
   numpy on the CPU whatever the model's device) against the window engine on the GPU.

It prints a markdown table for ``bench/README.md`` naming the card. Mixed precision is not
measured (mrtgn has no AMP option; see docs/scale-out.md).

    python -m bench.gpu_check [--graphs DIR] [--work /tmp/gpu-check] [--epochs 1] [--threads 1,16]
        [--samples 300]      # --gpu cpu: a dry run of the script on a machine without a GPU

Needs ``torch.cuda.is_available()``; the CPU wheel this project pins for its own machines has no
CUDA, so install the CUDA build of the same torch version on the GPU machine first.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

from bench.bench_train import predictor_latencies
from mrtgn.dataset.build import BuildConfig, build_graphs
from mrtgn.dataset.pipeline import InputPipeline
from mrtgn.executor import ExecutorConfig
from mrtgn.model.config import ModelConfig
from mrtgn.model.registry import build_model
from mrtgn.model.runfolder import read_metrics_csv
from mrtgn.model.train import TrainConfig, train
from mrtgn.sim.batch import simulate

REPO = Path(__file__).resolve().parents[1]


def default_graphs(work: Path) -> Path:
    cores = os.cpu_count() or 1
    t0 = time.perf_counter()
    summary = simulate(REPO / "scenarios" / "default.toml", work / "raw", executor=ExecutorConfig("local", workers=cores))
    sim_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = build_graphs(work / "raw", work / "graphs", executor=ExecutorConfig("local", workers=cores))
    print(f"data: {summary.total} default scenarios simulated in {sim_s:.1f} s on {cores} processes "
          f"({sim_s * cores / max(summary.ran, 1):.2f} core-s per scenario flown), graphs built in "
          f"{time.perf_counter() - t0:.1f} s ({report.edges / 1e6:.1f} M edges)")
    return work / "graphs"


def epoch(graphs: Path, out: Path, device: str, threads: int, epochs: int) -> dict[str, float]:
    import shutil

    shutil.rmtree(out, ignore_errors=True)
    config = TrainConfig(epochs=epochs, device=device, num_threads=threads)
    t0 = time.perf_counter()
    train(graphs, out, model_name="mr-tgn", train_config=config)
    wall = time.perf_counter() - t0
    rows = read_metrics_csv(out / "metrics.csv")
    return {"epoch_s": statistics.median(r["time/epoch_s"] for r in rows), "wall_s": wall,
            "val_ip": rows[-1]["val/ip_accuracy"], "val_ta": rows[-1]["val/ta_accuracy"]}


def latency(device: str, n: int, samples: int) -> tuple[float, float]:
    torch.manual_seed(0)
    model = build_model("mr-tgn", ModelConfig()).to(device).eval()
    # the window engine: the dense engine runs in numpy on the CPU whatever the model's device
    engine = "dense" if device == "cpu" else "window"
    times = predictor_latencies(model, InputPipeline.identity(clip=10.0), n, samples, engine)
    return 1e3 * statistics.median(times), 1e3 * times[int(0.9 * len(times))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graphs", type=Path, default=None)
    parser.add_argument("--work", type=Path, default=Path("/tmp/gpu-check"))
    parser.add_argument("--epochs", type=int, default=1)
    parser.add_argument("--threads", default=f"1,{os.cpu_count() or 1}")
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--gpu", default="cuda", help="the device under test (cpu: a dry run of this script)")
    args = parser.parse_args()
    if args.gpu.startswith("cuda") and not torch.cuda.is_available():
        print(f"no CUDA GPU visible to torch {torch.__version__} (CUDA build: {torch.version.cuda}); "
              "install the CUDA build of torch on a GPU machine", file=sys.stderr)
        return 2
    card = torch.cuda.get_device_name(0) if args.gpu.startswith("cuda") else f"dry run on {args.gpu}"
    cpu = platform.processor() or platform.machine()
    print(f"machine: {card}, {os.cpu_count()} CPU core(s) ({cpu}), torch {torch.__version__} "
          f"(CUDA {torch.version.cuda})")
    graphs = args.graphs or default_graphs(args.work)

    rows = []
    for threads in sorted({int(t) for t in args.threads.split(",")}):
        torch.set_num_threads(threads)
        r = epoch(graphs, args.work / f"run-cpu-{threads}", "cpu", threads, args.epochs)
        rows.append((f"CPU, {threads} thread(s)", r))
        print(f"cpu {threads:>2} thread(s): epoch {r['epoch_s']:.1f} s  val ip {r['val_ip']:.4f}  ta {r['val_ta']:.4f}",
              flush=True)
    torch.set_num_threads(1)
    r = epoch(graphs, args.work / "run-gpu", args.gpu, 1, args.epochs)
    rows.append((f"GPU ({card})", r))
    print(f"{args.gpu}: epoch {r['epoch_s']:.1f} s  val ip {r['val_ip']:.4f}  ta {r['val_ta']:.4f}", flush=True)

    lat = {(dev, n): latency(dev, n, args.samples) for dev in ("cpu", args.gpu) for n in (30, 200)}
    cpu_best = min(r["epoch_s"] for name, r in rows if name.startswith("CPU"))
    print("\n| run | MR-TGN epoch (train + validation) | vs best CPU | val IP | val TA |")
    print("|---|---|---|---|---|")
    for name, r in rows:
        print(f"| {name} | {r['epoch_s']:.1f} s | {r['epoch_s'] / cpu_best:.2f} | {r['val_ip']:.4f} | {r['val_ta']:.4f} |")
    print("\n| Predictor | 30 agents median / p90 | 200 agents median / p90 |")
    print("|---|---|---|")
    for dev, label in (("cpu", "dense engine, CPU, 1 thread"), (args.gpu, f"window engine, GPU ({card})")):
        print(f"| {label} | {lat[(dev, 30)][0]:.2f} / {lat[(dev, 30)][1]:.2f} ms | "
              f"{lat[(dev, 200)][0]:.2f} / {lat[(dev, 200)][1]:.2f} ms |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
