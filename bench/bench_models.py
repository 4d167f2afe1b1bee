"""Training cost of every registered model on a real graph folder, as a ratio to TGN.

Times ``--windows`` - 1 consecutive training windows (forward + loss + backward + Adam, state carried
detached, as in ``mrtgn.model.train``) of the first ``--batch-size`` training scenarios, for each
model in the registry, on one thread, and prints ms per window, the epoch time extrapolated to
the training split's windows, and the ratio to TGN measured in the same run.

    .venv/bin/python -m bench.bench_models GRAPH_DIR [--batch-size 8] [--windows 5]
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from mrtgn.dataset import load_graphs
from mrtgn.dataset.loader import WindowLoader
from mrtgn.model.config import ModelConfig
from mrtgn.model.registry import MODELS, build_model

CONFIG = ModelConfig(input_features="paper")
"""The graph folder's stored features and normalisation feed the models directly (the models'
relative cost; the invariant feature set changes only the input width)."""


def time_model(name: str, windows: list, batch_size: int) -> float:
    """Seconds per training window of model ``name``."""
    torch.manual_seed(0)
    model = build_model(name, CONFIG)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    state = model.initial_state(batch_size, windows[0].node_features.shape[2], "cpu")
    start = 0.0
    for i, window in enumerate(windows):
        if i == 1:  # the first window is a warm-up (allocator, lazy init), not timed
            start = time.perf_counter()
        out, state = model(window, state)
        loss, _ = model.loss(out, window)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        state = state.detach()
    return (time.perf_counter() - start) / (len(windows) - 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("graph_dir")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--windows", type=int, default=6, help="first one is an untimed warm-up")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_graphs(args.graph_dir)
    train = data.split("train")
    loader = WindowLoader(train[: args.batch_size], data.pipeline, window=CONFIG.window,
                          batch_size=args.batch_size, shuffle=False, seed=0)
    windows = [w for _, w in zip(range(args.windows), loader)]
    samples = max(len(sc.time) for sc in train)
    epoch_windows = math.ceil(len(train) / args.batch_size) * math.ceil(samples / CONFIG.window)
    seconds = {name: time_model(name, windows, args.batch_size) for name in MODELS}
    print(f"{len(train)} training scenarios, batch {args.batch_size}: {epoch_windows} windows per epoch")
    print(f"{'model':12s} {'ms/window':>10s} {'epoch s':>8s} {'vs tgn':>7s}")
    for name, s in seconds.items():
        print(f"{name:12s} {s * 1e3:10.1f} {s * epoch_windows:8.1f} {s / seconds['tgn']:7.2f}")


if __name__ == "__main__":
    main()
