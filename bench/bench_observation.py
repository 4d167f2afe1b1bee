"""Observation-stage cost: ``build_graphs`` of a raw folder clean vs through observation specs.

For each spec (and the clean build first) the whole ``build_graphs`` job into a fresh folder, in
this process, interleaved over ``--repeats`` rounds (the machine is shared): the best wall time
and the best CPU time (this process's ``time.process_time``) of each, and their ratio to the
clean build's. Issue 23's goal: a ``noise``-level build at most 2x the clean one.

    .venv/bin/python -m bench.bench_observation RAW_DIR SPEC.toml [SPEC.toml ...] [--repeats 2]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from mrtgn.dataset.build import BuildConfig, build_graphs
from mrtgn.dataset.observation import load_named_observation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("raw_dir", type=Path)
    parser.add_argument("specs", type=Path, nargs="+")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    configs = {"clean": BuildConfig(), **{p.stem: BuildConfig(observation=load_named_observation(p))
                                          for p in args.specs}}
    best = {name: (float("inf"), float("inf")) for name in configs}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for name, config in configs.items():
                out = Path(tmp) / name
                shutil.rmtree(out, ignore_errors=True)
                wall, cpu = time.perf_counter(), time.process_time()
                build_graphs(args.raw_dir, out, config)
                wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
                best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
    clean_wall, clean_cpu = best["clean"]
    for name, (wall, cpu) in best.items():
        print(f"{name:24s} wall {wall:6.1f} s (x{wall / clean_wall:.2f})  cpu {cpu:6.1f} s (x{cpu / clean_cpu:.2f})")


if __name__ == "__main__":
    main()
