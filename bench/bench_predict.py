"""``mrtgn predict`` on a 500-sample, 20-aircraft recording: CPU seconds on top of start-up.

A CSV of positions only (no velocities: predict derives them from the track), written once; then
alternately, ``--repeats`` times each, in this process on one thread:

- the reference: the run's streaming ``Predictor.step`` fed the same resampled states sample by
  sample (the model's own work, what predict cannot avoid);
- ``mrtgn.eval.predict.predict`` end to end (read, resample, input-profile check, load the run,
  predict, stable team labels, parquet + summary + predict.json), without ``--acmi`` / ``--plot``.

Start-up (imports, the first ``load_run``) is timed apart and not counted; each side's best CPU
time (``time.process_time``) is kept. Target: predict <= 2 s of CPU.

    .venv/bin/python -m bench.bench_predict [--run RUN_DIR] [--samples 500] [--aircraft 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def recording(path: Path, samples: int, aircraft: int, seed: int = 0) -> Path:
    """Teams of five flying at 150-250 m/s with gentle turns, 10 Hz, positions only."""
    import numpy as np
    import pandas as pd

    rng = np.random.default_rng(seed)
    dt = 0.1
    rows = []
    for a in range(aircraft):
        team = a // 5
        rng_team = np.random.default_rng(seed * 100 + team)
        start = rng_team.uniform(-20e3, 20e3, 2) + rng.uniform(-500, 500, 2)
        heading0, speed = rng_team.uniform(-np.pi, np.pi), rng_team.uniform(150, 250)
        turn = rng_team.uniform(-0.03, 0.03)
        alt = rng_team.uniform(3000, 6000) + rng.uniform(-100, 100)
        heading = heading0 + turn * dt * np.arange(samples)
        x = start[0] + np.cumsum(speed * np.sin(heading) * dt)
        y = start[1] + np.cumsum(speed * np.cos(heading) * dt)
        for k in range(samples):
            rows.append((round(k * dt, 1), a, x[k], y[k], alt))
    pd.DataFrame(rows, columns=["time", "id", "x", "y", "z"]).sort_values(["time", "id"]).to_csv(path, index=False)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=None, help="run folder (default: the bundled model)")
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--aircraft", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    t0 = time.process_time()
    import numpy as np
    import torch

    from mrtgn.eval import predict as pr
    from mrtgn.model import default_run, load_run

    torch.set_num_threads(1)
    run_dir = args.run or default_run()
    run = load_run(run_dir)
    startup = time.process_time() - t0

    with tempfile.TemporaryDirectory() as tmp:
        src = recording(Path(tmp) / "bench.csv", args.samples, args.aircraft)
        res = pr.resample(pr.read_tracks(src), 0.1)
        states = np.concatenate([res.position, res.velocity, res.yaw[..., None]], axis=-1)
        best = {"reference": float("inf"), "predict": float("inf")}
        for r in range(args.repeats):
            t = time.process_time()
            predictor = run.predictor()
            for k in range(res.time.size):
                cols = np.flatnonzero(res.active[k])
                predictor.step(float(res.time[k]), res.agent_ids[cols], states[k, cols])
            best["reference"] = min(best["reference"], time.process_time() - t)
            t = time.process_time()
            pr.predict([src], Path(tmp) / f"out{r}", run_dir=run_dir)
            best["predict"] = min(best["predict"], time.process_time() - t)
    print(f"recording: {args.samples} samples x {args.aircraft} aircraft (CSV, positions only); run {run_dir}")
    print(f"start-up (imports + load_run), not counted: {startup:.2f} s CPU")
    print("| measure | CPU s (best of {}) | ratio vs reference |".format(args.repeats))
    print("|---|---|---|")
    print(f"| reference: Predictor.step over the resampled samples | {best['reference']:.2f} | 1.00 |")
    print(f"| mrtgn predict end to end (library call) | {best['predict']:.2f} | "
          f"{best['predict'] / best['reference']:.2f} |")
    print(f"target <= 2 s: {'met' if best['predict'] <= 2.0 else 'missed'}")


if __name__ == "__main__":
    main()
