"""Predictor latency of this checkout against another git revision, in the same run.

The two code versions cannot share a process (both are the package ``mrtgn``), so each round
runs one child process per version, in alternating order (base then this checkout, then the
reverse: on the shared VMs a fixed order biased the second process by ~20 %), and the verdict is
the median over rounds of the per-round ratio. The base revision is checked out into a
temporary git worktree (removed at the end) and imported through ``PYTHONPATH``.

Each child times ``Predictor.step`` (dense engine, 1 thread) on :func:`random_flight` flights:
a trained run (``--run``, its normalisation and calibrated threshold, with average linkage and
components) and ``ModelConfig()`` random weights (threshold 0.5, both decoders).

    .venv/bin/python -m bench.bench_predictor_ab --base 3189303 --run RUN_DIR [--agents 30]
        [--rounds 10] [--samples 200]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterator

REPO = Path(__file__).resolve().parents[1]


def measure(run_dir: str | None, n: int, samples: int) -> dict[str, float]:
    """Median ms per step of each configuration, in this process (the child)."""
    import numpy as np
    import torch

    try:  # the input pipeline (feature set + statistics) since issue 21, Normalization before
        from mrtgn.dataset.pipeline import InputPipeline as Normalization
    except ImportError:
        from mrtgn.dataset.normalization import Normalization
    from mrtgn.model import ModelConfig, build_model, load_run
    from mrtgn.model.predictor import Predictor

    torch.set_num_threads(1)
    states = random_flight(n, samples + 10, seed=n)
    ids = np.arange(n)

    def median_ms(model, norm) -> float:
        predictor, times = Predictor(model, norm, engine="dense"), []
        for t in range(samples + 10):
            t0 = time.perf_counter()
            predictor.step(0.1 * t, ids, states[t])
            if t >= 10:
                times.append(time.perf_counter() - t0)
        return 1e3 * statistics.median(times)

    out = {}
    if run_dir is not None:
        run = load_run(run_dir)
        model, base = run.model.eval(), run.model.config
        for decoder in ("average-linkage", "components"):
            model.config = base.replace(team_decoder=decoder)
            out[f"trained/{decoder}"] = median_ms(model, run.normalization)
    for decoder in ("average-linkage", "components"):
        torch.manual_seed(0)
        model = build_model("mr-tgn", ModelConfig(team_decoder=decoder)).eval()
        out[f"random/{decoder}"] = median_ms(model, Normalization.identity(clip=10.0, features=model.config.input_features))
    return out


def random_flight(n: int, samples: int, seed: int):
    """(samples, n, 7) plausible states: 150-250 m/s, gentle random turns, 10 Hz (every Predictor
    bench flies these). Defined here, numpy only, so that a child process needs nothing from the
    revision under test but the package API."""
    import numpy as np

    rng = np.random.default_rng(seed)
    heading = rng.uniform(-np.pi, np.pi, n)
    speed = rng.uniform(150, 250, n)
    pos = np.column_stack([rng.uniform(-2e4, 2e4, (n, 2)), rng.uniform(1e3, 8e3, n)])
    out = np.zeros((samples, n, 7))
    for t in range(samples):
        heading = heading + rng.normal(0, 0.01, n)
        vel = np.column_stack([speed * np.sin(heading), speed * np.cos(heading), rng.normal(0, 1, n)])
        pos = pos + 0.1 * vel
        out[t] = np.column_stack([pos, vel, heading])
    return out


def child(python_path: str | None, args: argparse.Namespace) -> dict[str, float]:
    cmd = [str(Path(__file__).resolve()), "--child", "--agents", str(args.agents),
           "--samples", str(args.samples)] + (["--run", args.run] if args.run else [])
    return run_child(cmd, python_path)


def run_child(argv: list[str], python_path: str | None) -> dict:
    """``python ARGV`` in a neutral folder, importing ``mrtgn`` from ``python_path`` (None: this
    checkout); returns the JSON object on its last stdout line."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if python_path is not None:
        env["PYTHONPATH"] = python_path
    done = subprocess.run([sys.executable, *argv], cwd=tempfile.gettempdir(), env=env, capture_output=True,
                          text=True)
    if done.returncode != 0:
        raise RuntimeError(f"child {argv} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


@contextlib.contextmanager
def base_checkout(base: str) -> Iterator[str]:
    """A ``PYTHONPATH`` folder whose ``mrtgn`` is git revision ``base`` (a temporary worktree,
    removed on exit)."""
    with tempfile.TemporaryDirectory() as tmp:
        tree, path = Path(tmp) / "tree", Path(tmp) / "path"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "-f", "--detach", str(tree), base],
                       check=True, capture_output=True)
        try:
            path.mkdir()
            (path / "mrtgn").symlink_to(tree)
            yield str(path)
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=False,
                           capture_output=True)


def alternate(rounds: int, measure_version: Callable[[str], dict]) -> dict[str, list[dict]]:
    """``measure_version("base")`` and ``("new")`` once per round, base first in even rounds."""
    rows: dict[str, list[dict]] = {"base": [], "new": []}
    for r in range(rounds):
        for name in (("base", "new") if r % 2 == 0 else ("new", "base")):
            rows[name].append(measure_version(name))
        print(f"round {r + 1}/{rounds} done", file=sys.stderr, flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", help="git revision to compare against")
    parser.add_argument("--run", default=None, help="a trained run folder (else random weights only)")
    parser.add_argument("--agents", type=int, default=30)
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.run, args.agents, args.samples)))
        return
    if args.base is None:
        parser.error("--base is required")
    with base_checkout(args.base) as base_path:
        versions = {"base": base_path, "new": None}
        rows = alternate(args.rounds, lambda name: child(versions[name], args))
    print(f"Predictor.step, dense engine, 1 thread, {args.agents} agents, {args.samples} samples after 10 "
          f"warm-up; base {args.base} against this checkout, {args.rounds} rounds in alternating order")
    print(f"{'configuration':>26} {'base_ms':>8} {'new_ms':>8} {'new/base':>9}")
    for key in rows["base"][0]:
        base = [x[key] for x in rows["base"]]
        new = [x[key] for x in rows["new"]]
        ratio = statistics.median(b2 / b1 for b1, b2 in zip(base, new))
        print(f"{key:>26} {statistics.median(base):>8.3f} {statistics.median(new):>8.3f} {ratio:>9.2f}")


if __name__ == "__main__":
    main()
