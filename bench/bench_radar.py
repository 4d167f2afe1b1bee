"""Cost of the ``radar`` observation level: observe every raw table of a folder (e.g. the
default dataset's ``data/raw``) under a radar spec, one process, and print wall and CPU seconds
per scenario and in total, with what the tracker made of each scenario (slots, track starts,
share of rows labelled as false tracks).

    .venv/bin/python -m bench.bench_radar RAW_DIR [SPEC.toml] [--revisit-s S] [--limit N]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mrtgn.dataset.observation import load_observation, observe

DEFAULT_SPEC = Path(__file__).resolve().parent.parent / "scenarios" / "observation" / "radar.toml"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("raw_dir", type=Path)
    parser.add_argument("spec", type=Path, nargs="?", default=DEFAULT_SPEC)
    parser.add_argument("--revisit-s", type=float, default=None, help="override revisit_interval_s")
    parser.add_argument("--limit", type=int, default=None)
    args = parser.parse_args()
    spec = load_observation(args.spec)
    if args.revisit_s is not None:
        spec = dataclasses.replace(spec, revisit_interval_s=args.revisit_s)
    files = sorted(p for p in args.raw_dir.glob("*.parquet") if not p.name.endswith(".events.parquet"))
    files = files[: args.limit] if args.limit else files
    observe(pd.read_parquet(files[0]).iloc[:50], spec, 0)  # imports outside the timing
    walls, cpus = [], []
    for i, path in enumerate(files):
        df = pd.read_parquet(path)
        w0, c0 = time.perf_counter(), time.process_time()
        out = observe(df, spec, i)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        false_rows = float((out["team_id"] > df["team_id"].max()).mean())
        print(f"{path.stem}: aircraft {df['agent_id'].nunique()} slots {out['agent_id'].nunique()} "
              f"track starts {int(out['track_start'].sum())} false-track rows {false_rows:.3f} "
              f"wall {walls[-1]:.2f} s cpu {cpus[-1]:.2f} s", flush=True)
    print(f"{len(files)} scenarios, revisit {spec.revisit_interval_s} s, {len(spec.radar_positions_m)} radar(s): "
          f"wall {sum(walls):.1f} s total ({np.mean(walls):.2f} s/scenario), "
          f"cpu {sum(cpus):.1f} s total ({np.mean(cpus):.2f} s/scenario)")


if __name__ == "__main__":
    main()
