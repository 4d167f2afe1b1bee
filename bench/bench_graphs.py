"""Graph-building benchmark: directed edges/s of ``build_graphs`` vs a plain numpy computation.

Input: a raw folder (``RAW_DIR``, e.g. the default dataset's simulator output) or, without one,
synthetic tables of the default dataset's size written by :mod:`mrtgn.dataset.synthetic`
(``--scenarios 74`` x ``--samples 500`` x 8..24 agents, about 10 M directed edges).

Measured in the same run, each the best of ``--repeats`` (the machine is shared):

- reference: a plain vectorised numpy computation of the same node and edge features from
  dense arrays already in memory (no validation, no I/O, one core), written independently
  here; its output is checked against the library's;
- features: the library's :func:`mrtgn.dataset.features.scenario_features` on the same arrays;
- build: the whole ``build_graphs`` job (read + validate parquet, features, atomic ``.npz``
  writes, manifest, splits) with ``--workers`` processes;
- for the model stage: ``load_graphs`` of the result and one ``WindowLoader`` epoch over the
  training split (window 20, batch 13): the paper statistics fitted, normalisation and masking
  included.

Figures of merit: features / reference (implementation overhead, 1.0 = none) and the wall time
of the whole build (goal: the default dataset in under 15 s on 2 cores).

    .venv/bin/python -m bench.bench_graphs [RAW_DIR] [--workers 2] [--repeats 2]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from mrtgn.dataset.build import BuildConfig, build_graphs
from mrtgn.dataset.features import scenario_features
from mrtgn.dataset.folder import load_graphs
from mrtgn.dataset.loader import WindowLoader
from mrtgn.dataset.pipeline import fit_pipeline
from mrtgn.dataset.raw import DenseScenario, read_mrtgn_parquet
from mrtgn.dataset.synthetic import INTENT_MOTION, toy_raw_scenario, write_raw_parquet


def synthetic_raw(raw_dir: Path, scenarios: int, samples: int, seed: int = 0) -> None:
    """Toy scenarios with 8..24 agents each (mission teams filled up with NM aircraft)."""
    rng = np.random.default_rng(seed)
    missions = list(INTENT_MOTION)
    for i in range(scenarios):
        n_agents = int(rng.integers(8, 25))
        teams: list[str] = []
        size = 0
        for intent in rng.permutation(missions):
            k = len(INTENT_MOTION[str(intent)].members)
            if size + k <= n_agents - 1:
                teams.append(str(intent))
                size += k
        teams += ["NM"] * (n_agents - size)
        sid = f"bench_{i:03d}"
        df = toy_raw_scenario(sid, int(rng.integers(2**31)), teams=tuple(teams), samples=samples)
        write_raw_parquet(df, raw_dir / f"{sid}.parquet", {"generator": "bench.bench_graphs"})


def reference_features(time_s, pos, vel, active, yaw):
    """Plain numpy: the same 10 node and 11 edge features, written out directly."""
    speed = np.linalg.norm(vel, axis=-1)
    heading = np.arctan2(vel[..., 0], vel[..., 1])
    heading = np.where(np.hypot(vel[..., 0], vel[..., 1]) < 1e-3, yaw, heading)
    prev = np.zeros_like(active)
    prev[1:] = active[:-1]
    dt = np.diff(time_s, prepend=time_s[0] - 1.0)[:, None]
    dh = np.diff(heading, axis=0, prepend=heading[:1])
    dh = np.pi - np.mod(np.pi - dh, 2 * np.pi)
    ds = np.diff(speed, axis=0, prepend=speed[:1])
    has_prev = active & prev
    turn = np.where(has_prev, dh / dt, 0.0)
    acc = np.where(has_prev, ds / dt, 0.0)
    nodes = np.concatenate([pos, vel, speed[..., None], heading[..., None], turn[..., None], acc[..., None]], axis=-1)
    nodes *= active[..., None]
    dp = nodes[:, None, :, 0:3] - nodes[:, :, None, 0:3]
    dv = nodes[:, None, :, 3:6] - nodes[:, :, None, 3:6]
    d = np.linalg.norm(dp, axis=-1)
    vc = np.where(d > 0, -np.einsum("tijk,tijk->tij", dp, dv) / np.maximum(d, 1e-300), 0.0)
    dspeed = nodes[:, None, :, 6] - nodes[:, :, None, 6]
    dhead = nodes[:, None, :, 7] - nodes[:, :, None, 7]
    dhead = np.pi - np.mod(np.pi - dhead, 2 * np.pi)
    edges = np.concatenate([d[..., None], dp, dv, dspeed[..., None], dp[..., 2:3], dhead[..., None], vc[..., None]], axis=-1)
    n = active.shape[1]
    edges *= (active[:, :, None] & active[:, None, :] & ~np.eye(n, dtype=bool))[..., None]
    return nodes.astype(np.float32), edges.astype(np.float32)


def best_of(repeats: int, fn) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("raw_dir", nargs="?", type=Path, help="raw parquet folder (default: synthetic tables)")
    parser.add_argument("--scenarios", type=int, default=74)
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench_graphs_") as tmp:
        raw_dir = args.raw_dir
        if raw_dir is None:
            raw_dir = Path(tmp) / "raw"
            synthetic_raw(raw_dir, args.scenarios, args.samples)
        source = f"{raw_dir}" if args.raw_dir else f"synthetic {args.scenarios} x {args.samples} samples x 8..24 agents"
        dense: list[DenseScenario] = [read_mrtgn_parquet(p) for p in sorted(raw_dir.glob("*.parquet"))
                                      if not p.name.endswith(".events.parquet")]
        edges = sum(int(np.sum(n * (n - 1))) for n in (d.active.sum(axis=1).astype(np.int64) for d in dense))

        for d in dense[:3]:  # same features as the library
            ref_nodes, ref_edges = reference_features(d.time, d.position, d.velocity, d.active, d.yaw)
            lib = scenario_features(d.time, d.position, d.velocity, d.active, d.yaw)
            np.testing.assert_allclose(lib.node_features, ref_nodes, rtol=1e-5, atol=1e-3)
            np.testing.assert_allclose(lib.edge_features, ref_edges, rtol=1e-5, atol=1e-3)

        t_ref = best_of(args.repeats, lambda: [reference_features(d.time, d.position, d.velocity, d.active, d.yaw) for d in dense])
        t_lib = best_of(args.repeats, lambda: [scenario_features(d.time, d.position, d.velocity, d.active, d.yaw) for d in dense])

        out = Path(tmp) / "graphs"

        def build() -> None:
            shutil.rmtree(out, ignore_errors=True)
            build_graphs(raw_dir, out, BuildConfig(workers=args.workers))

        t_build = best_of(args.repeats, build)
        size_gb = sum(p.stat().st_size for p in out.glob("*.npz")) / 1e9

        start = time.perf_counter()
        dataset = load_graphs(out)
        t_load = time.perf_counter() - start
        loader = WindowLoader(dataset.split("train"), fit_pipeline(dataset.split("train")), window=20, batch_size=13)
        n_batches = len(loader)
        t_epoch = best_of(args.repeats, lambda: sum(1 for _ in loader))

    print(f"graphs benchmark: {source}: {len(dense)} scenarios, {edges / 1e6:.2f} M directed edges")
    print(f"  reference numpy features (1 core) {t_ref:7.2f} s  {edges / t_ref / 1e6:7.2f} M edges/s")
    print(f"  library features         (1 core) {t_lib:7.2f} s  {edges / t_lib / 1e6:7.2f} M edges/s"
          f"  ratio library/reference {t_ref / t_lib:.2f}")
    print(f"  build_graphs ({args.workers} workers, end to end) {t_build:7.2f} s  {edges / t_build / 1e6:7.2f} M edges/s"
          f"  ratio build/reference {t_ref / t_build:.2f}  ({size_gb:.2f} GB of .npz)")
    print(f"  load_graphs {t_load:.2f} s (memory-mapped); WindowLoader epoch over the train split "
          f"(window 20, batch 13): {n_batches} batches in {t_epoch:.2f} s")
    print(f"  goal: whole dataset in < 15 s on 2 cores: {'met' if t_build < 15.0 else 'NOT met'}")


if __name__ == "__main__":
    main()
