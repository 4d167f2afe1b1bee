"""Team-decoder benchmark: the batched torch average linkage against scipy's, per sample, and
against connected components, in the same run.

Two shapes of work, each on block-structured same-team probabilities (teams of 1-4 agents,
P ~ 0.75 inside, ~0.25 across, noise), one torch thread:

- **evaluation**: one window of a batch, (B, L, N) = (8, 20, 24), every agent observed; the
  reference is the loop this decoder replaced (scipy ``linkage(..., "average")`` +
  ``fcluster`` per sample, written here again), whose labels are checked against the library's;
- **streaming**: one sample of n agents (the Predictor's dense decode), n = 17, 30, 100, 200,
  average linkage against components.

Figures of merit: scipy / torch on the evaluation batch (> 1 = the torch one is faster), and the
per-sample streaming times beside the Predictor's goals (1 ms at 30 agents, 20 ms at 200, for
the whole step).

    .venv/bin/python -m bench.bench_decode [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from mrtgn.model.decode import (DENSE_PARTITIONERS, _relabel_by_representative, partition_average_linkage,
                                partition_components)

THRESHOLD = 0.5


def block_probabilities(shape: tuple[int, ...], n: int, seed: int) -> torch.Tensor:
    """(*shape, n, n) symmetric probabilities of random teams of 1-4 agents."""
    rng = np.random.default_rng(seed)
    samples = int(np.prod(shape)) if shape else 1
    out = np.empty((samples, n, n))
    for s in range(samples):
        team = np.repeat(np.arange(n), rng.integers(1, 5, n))[:n]
        same = team[:, None] == team[None, :]
        noise = rng.normal(0.0, 0.1, (n, n))
        out[s] = np.clip(np.where(same, 0.75, 0.25) + 0.5 * (noise + noise.T), 0.0, 1.0)
    return torch.from_numpy(out.reshape(*shape, n, n)).to(torch.float32)


def scipy_average_linkage(prob: torch.Tensor, observed: torch.Tensor, threshold: float) -> torch.Tensor:
    """The per-sample scipy loop (the reference)."""
    shape = observed.shape
    p = (0.5 * (prob + prob.transpose(-1, -2))).numpy().reshape(-1, shape[-1], shape[-1])
    obs = observed.numpy().reshape(-1, shape[-1])
    rep = np.zeros(obs.shape, dtype=np.int64)
    for row in range(obs.shape[0]):
        idx = np.flatnonzero(obs[row])
        if idx.size < 2:
            rep[row, idx] = idx
            continue
        dist = 1.0 - p[row][np.ix_(idx, idx)].astype(np.float64)
        np.fill_diagonal(dist, 0.0)
        cluster = fcluster(linkage(squareform(np.clip(dist, 0.0, None), checks=False), method="average"),
                           t=1.0 - threshold, criterion="distance")
        for c in np.unique(cluster):
            members = idx[cluster == c]
            rep[row, members] = members.min()
    return _relabel_by_representative(torch.from_numpy(rep).view(shape), observed)


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)

    b, l, n = 8, 20, 24
    prob = block_probabilities((b, l), n, seed=0)
    observed = torch.ones(b, l, n, dtype=torch.bool)
    ours = partition_average_linkage(prob, observed, THRESHOLD)
    reference = scipy_average_linkage(prob, observed, THRESHOLD)
    assert torch.equal(ours, reference), "torch and scipy average linkage disagree"
    t_ref = best_of(lambda: scipy_average_linkage(prob, observed, THRESHOLD), args.repeats)
    t_ours = best_of(lambda: partition_average_linkage(prob, observed, THRESHOLD), args.repeats)
    t_cc = best_of(lambda: partition_components(prob, observed, THRESHOLD), args.repeats)
    print(f"evaluation window (B, L, N) = ({b}, {l}, {n}), {b * l} samples, 1 thread, best of {args.repeats}")
    print(f"{'decoder':>28} {'ms/window':>10} {'us/sample':>10}")
    for name, t in (("average linkage, scipy loop", t_ref), ("average linkage, torch", t_ours),
                    ("components, torch", t_cc)):
        print(f"{name:>28} {1e3 * t:>10.2f} {1e6 * t / (b * l):>10.1f}")
    print(f"scipy / torch average linkage: {t_ref / t_ours:.2f}x")

    print(f"\nstreaming decode of one sample (the Predictor's), median of {20 * args.repeats} samples")
    print(f"{'agents':>6} {'components_ms':>14} {'average_linkage_ms':>19} {'ratio':>6}")
    for agents in (17, 30, 100, 200):
        samples = block_probabilities((20,), agents, seed=agents).numpy()  # the Predictor decodes numpy
        rows = {}
        for decoder in ("components", "average-linkage"):
            partition = DENSE_PARTITIONERS[decoder]
            times = []
            for _ in range(args.repeats):
                for s in range(samples.shape[0]):
                    t0 = time.perf_counter()
                    partition(samples[s], THRESHOLD)
                    times.append(time.perf_counter() - t0)
            rows[decoder] = statistics.median(times)
        print(f"{agents:>6} {1e3 * rows['components']:>14.3f} {1e3 * rows['average-linkage']:>19.3f} "
              f"{rows['average-linkage'] / rows['components']:>6.1f}")


if __name__ == "__main__":
    main()
