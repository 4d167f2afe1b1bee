"""Training throughput and streaming-Predictor latency (model stage).

Training: one epoch over a synthetic stand-in of the default training split (52 scenarios x
20 agents x 500 samples, random tensors of the WindowBatch shapes), batched ``--batch-size``
scenarios per group, windows of 20 samples with carried detached state, forward + loss +
backward + gradient clipping + Adam step: exactly the work of ``mrtgn.model.train``'s inner
loop, without the loader. MR-TGN and TGN alternate (best of ``--repeats``), so background load
hits both alike; the headline figures are the epoch time and the MR-TGN / TGN ratio.

Predictor: ``Predictor.step`` latency per sample for 17, 30, 100 and 200 agents on one CPU
thread (features + normalisation + one model step + decode) with the dense engine (the default
for MR-TGN), against the window engine in the same run, and the features' share.

    .venv/bin/python -m bench.bench_train [--batch-size 8] [--threads 1] [--repeats 2]
        [--groups G] [--profile]

Goals (issue 4): an epoch <= 6 s on 2 CPU cores; MR-TGN / TGN <= 1.15; Predictor <= 1 ms per
sample for 30 agents and <= 20 ms for 200.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time

import numpy as np
import torch

from bench.bench_predictor_ab import random_flight
from mrtgn.dataset.features import OnlineFeatures
from mrtgn.dataset.pipeline import InputPipeline
from mrtgn.model.config import ModelConfig
from mrtgn.model.predictor import Predictor
from mrtgn.model.registry import build_model
from mrtgn.model.synthetic import synthetic_scenarios
from mrtgn.model.windows import carried_windows

SCENARIOS, AGENTS, SAMPLES = 52, 20, 500
EPOCH_GOAL_S, RATIO_GOAL = 6.0, 1.15
LATENCY_GOALS_MS = {30: 1.0, 200: 20.0}


def group_windows(batch_size: int, window: int, samples: int, seed: int):
    """The windows of one group: the same random tensors for every window (speed only), reset
    on the first."""
    first = synthetic_scenarios(batch_size, AGENTS, window, seed=seed)
    carried = dataclasses.replace(first, reset=torch.zeros_like(first.reset))
    return [first] + [carried] * (math.ceil(samples / window) - 1)


def epoch_seconds(name: str, batch_size: int, groups: int | None, seed: int = 0) -> tuple[float, int]:
    """Wall seconds of one (possibly partial, extrapolated) training epoch and its step count."""
    torch.manual_seed(seed)
    config = ModelConfig(input_features="paper")  # the synthetic windows have the paper's widths
    model = build_model(name, config).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    sizes = [min(batch_size, SCENARIOS - i) for i in range(0, SCENARIOS, batch_size)]
    timed = sizes if groups is None else sizes[:groups]
    steps, elapsed = 0, 0.0
    for g, size in enumerate(timed):
        windows = group_windows(size, config.window, SAMPLES, seed=g)
        t0 = time.perf_counter()
        for batch, out in carried_windows(model, windows):
            loss, _ = model.loss(out, batch)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            optimizer.step()
            steps += 1
        elapsed += time.perf_counter() - t0
    total_steps = sum(math.ceil(SAMPLES / config.window) for _ in sizes)
    scale = sum(sizes) / sum(timed)  # extrapolate a partial epoch by scenarios
    return elapsed * scale, total_steps


def bench_training(batch_size: int, threads: list[int], repeats: int, groups: int | None) -> None:
    print(f"training epoch: {SCENARIOS} scenarios x {AGENTS} agents x {SAMPLES} samples, batch {batch_size}, "
          f"window 20" + ("" if groups is None else f" (first {groups} group(s) timed, extrapolated)"))
    print(f"{'threads':>7} {'model':>7} {'steps':>6} {'epoch_s':>8} {'samples/s':>10} {'vs goal':>8}")
    for n in threads:
        torch.set_num_threads(n)
        best = {"tgn": math.inf, "mr-tgn": math.inf}
        steps = 0
        for _ in range(repeats):
            for name in ("tgn", "mr-tgn"):
                seconds, steps = epoch_seconds(name, batch_size, groups)
                best[name] = min(best[name], seconds)
        for name, seconds in best.items():
            print(f"{n:>7} {name:>7} {steps:>6} {seconds:>8.2f} {SCENARIOS * SAMPLES / seconds:>10.0f} "
                  f"{seconds / EPOCH_GOAL_S:>7.2f}x")
        print(f"{n:>7} ratio mr-tgn / tgn = {best['mr-tgn'] / best['tgn']:.3f} (goal <= {RATIO_GOAL})")


def predictor_latencies(model, norm, n: int, samples: int, engine: str) -> list[float]:
    """Seconds per ``Predictor.step`` for n agents, after 10 warm-up samples."""
    states = random_flight(n, samples + 10, seed=n)
    ids = np.arange(n)
    predictor = Predictor(model, norm, engine=engine)
    times = []
    for t in range(samples + 10):
        t0 = time.perf_counter()
        predictor.step(0.1 * t, ids, states[t])
        if t >= 10:
            times.append(time.perf_counter() - t0)
    return sorted(times)


def bench_predictor(agent_counts: list[int], samples: int) -> None:
    """The dense engine (the default for MR-TGN) against the window engine (padded one-sample
    windows through ``forward``, the reference) in the same run, and the features' share: the
    default ``invariant`` feature set with each team decoder (``average-linkage``, the default,
    beside ``components``, the one it replaced), and the paper's features with the default
    decoder (the invariant set costs its feature transform every sample). The decoders run at
    the default threshold 0.5; a calibrated threshold changes which pairs chain, so the
    average-linkage figure depends a little on the weights (random here)."""
    torch.set_num_threads(1)
    print(f"Predictor latency per sample, mr-tgn, 1 thread, {samples} samples after 10 warm-up")
    print(f"{'features':>9} {'decoder':>15} {'agents':>6} {'median_ms':>10} {'p90_ms':>7} {'features_ms':>12} "
          f"{'window_engine_ms':>17} {'dense/window':>13} {'goal_ms':>8}")
    variants = (("invariant", "average-linkage"), ("invariant", "components"), ("paper", "average-linkage"))
    for n in agent_counts:
        for features, decoder in variants:
            torch.manual_seed(0)
            model = build_model("mr-tgn", ModelConfig(input_features=features, team_decoder=decoder)).eval()
            norm = InputPipeline.identity(clip=10.0, features=features)
            times = predictor_latencies(model, norm, n, samples, "dense")
            reference = predictor_latencies(model, norm, n, samples, "window")
            states = random_flight(n, samples + 10, seed=n)
            ids = np.arange(n)
            online = OnlineFeatures()
            f_times = []
            for t in range(samples + 10):
                t0 = time.perf_counter()
                nodes, edges, _ = online.update(0.1 * t, ids, states[t])
                norm.apply(nodes, edges)
                if t >= 10:
                    f_times.append(time.perf_counter() - t0)
            goal = LATENCY_GOALS_MS.get(n)
            median, ref = statistics.median(times), statistics.median(reference)
            print(f"{features:>9} {decoder:>15} {n:>6} {1e3 * median:>10.3f} {1e3 * times[int(0.9 * len(times))]:>7.3f} "
                  f"{1e3 * statistics.median(f_times):>12.3f} {1e3 * ref:>17.3f} {median / ref:>13.2f} "
                  f"{'' if goal is None else f'{goal:.0f}':>8}")


def bench_trained_predictor(run_dir: str, agent_counts: list[int], samples: int) -> None:
    """``bench_predictor`` on a trained run instead of random weights: the run's normalisation
    and its calibrated team threshold, with its own decoder and with the other one at the same
    threshold, dense engine against the window engine. The flights are the same random ones, so
    how often average linkage meets a non-clique component depends on the weights, which is
    what this measures."""
    from mrtgn.model import load_run

    torch.set_num_threads(1)
    run = load_run(run_dir)
    model, base = run.model.eval(), run.model.config
    print(f"Predictor latency per sample, trained run {run_dir} ({run.model_name}, features "
          f"{base.input_features}, threshold {base.team_threshold:g}), 1 thread, {samples} samples after 10 warm-up")
    print(f"{'decoder':>15} {'agents':>6} {'median_ms':>10} {'p90_ms':>7} {'window_engine_ms':>17} "
          f"{'dense/window':>13} {'goal_ms':>8}")
    decoders = (base.team_decoder,) + tuple(d for d in ("average-linkage", "components") if d != base.team_decoder)
    try:
        for n in agent_counts:
            for decoder in decoders:
                model.config = base.replace(team_decoder=decoder)
                times = predictor_latencies(model, run.normalization, n, samples, "dense")
                reference = predictor_latencies(model, run.normalization, n, samples, "window")
                goal = LATENCY_GOALS_MS.get(n)
                median, ref = statistics.median(times), statistics.median(reference)
                print(f"{decoder:>15} {n:>6} {1e3 * median:>10.3f} {1e3 * times[int(0.9 * len(times))]:>7.3f} "
                      f"{1e3 * ref:>17.3f} {median / ref:>13.2f} {'' if goal is None else f'{goal:.0f}':>8}")
    finally:
        model.config = base


def bench_pair_hidden(agent_counts: list[int]) -> None:
    """The streaming plans' (n, n, 32) hidden layer (``hostops.pair_hidden``, the message
    function's shape) in numpy against torch on zero-copy views, in the same run: where the
    crossover ``PAIR_TORCH_MIN_ELEMENTS`` comes from."""
    import timeit

    from mrtgn.model import hostops

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    weight = rng.normal(size=(11, 32)).astype(np.float32)
    default = hostops.PAIR_TORCH_MIN_ELEMENTS
    print(f"pair_hidden (n, n, 32) + sum over senders, 1 thread (torch from {default} elements)")
    print(f"{'agents':>6} {'elements':>9} {'numpy_us':>9} {'torch_us':>9} {'torch/numpy':>12}")
    try:
        for n in agent_counts:
            e = rng.normal(size=(n, n, 11)).astype(np.float32)
            rows = rng.normal(size=(n, 32)).astype(np.float32)
            number = max(5, 100_000 // (n * n))
            times = []
            for threshold in (np.iinfo(np.int64).max, 0):  # numpy, then torch
                hostops.PAIR_TORCH_MIN_ELEMENTS = threshold
                times.append(min(timeit.repeat(lambda: hostops.pair_hidden(e, weight, None, rows, rows).sum(0),
                                               number=number, repeat=5)) / number)
            print(f"{n:>6} {n * n * 32:>9} {1e6 * times[0]:>9.1f} {1e6 * times[1]:>9.1f} {times[1] / times[0]:>12.2f}")
    finally:
        hostops.PAIR_TORCH_MIN_ELEMENTS = default


def profile_step(batch_size: int) -> None:
    """Top operators of one MR-TGN training step (forward + backward + Adam)."""
    from torch.profiler import ProfilerActivity, profile

    torch.set_num_threads(1)
    model = build_model("mr-tgn", ModelConfig(input_features="paper")).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    window = synthetic_scenarios(batch_size, AGENTS, 20, seed=0)

    def step():
        out, _ = model(window, model.initial_state(batch_size, AGENTS))
        loss, _ = model.loss(out, window)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    for _ in range(2):
        step()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(3):
            step()
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15))
    events = prof.key_averages()
    calls = sum(e.count for e in events if e.key.startswith("aten::")) / 3
    print(f"aten operator calls per training step: {calls:.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch-size", type=int, default=8, help="scenarios per batch (TrainConfig default 8)")
    parser.add_argument("--threads", default="1", help="comma-separated torch thread counts to try, e.g. 1,2")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--groups", type=int, default=None, help="time only the first G groups, extrapolate")
    parser.add_argument("--latency-samples", type=int, default=100)
    parser.add_argument("--profile", action="store_true", help="print the top operators of one training step")
    parser.add_argument("--run", default=None, help="also time the Predictor of this trained run folder")
    args = parser.parse_args()
    bench_training(args.batch_size, [int(x) for x in args.threads.split(",")], args.repeats, args.groups)
    bench_pair_hidden([20, 30, 40, 64, 100, 200])
    bench_predictor([17, 30, 100, 200], args.latency_samples)
    if args.run is not None:
        bench_trained_predictor(args.run, [17, 30, 100, 200], args.latency_samples)
    if args.profile:
        profile_step(args.batch_size)


if __name__ == "__main__":
    main()
