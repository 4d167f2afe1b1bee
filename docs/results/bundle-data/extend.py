"""A graph folder whose training split is the default dataset's plus extra scenarios, with the
default validation and test splits unchanged (issue 22: does training the bundled model on more
scenarios pay on validation?).

    python docs/results/bundle-data/extend.py DEFAULT_RAW DEFAULT_GRAPHS EXTRA_RAW OBSERVATION OUT

Writes OUT/raw/ (symbolic links to the default and the extra raw files: nothing is copied),
builds OUT/graphs/ from it under the observation spec (``build-graphs --observation``; OBSERVATION
``perfect`` builds the truth; each
default scenario gets the same draw as in any other build of the same raw file, since the draw's
seed is the file's content hash), then rewrites OUT/graphs/splits.json: train = DEFAULT_GRAPHS'
train split + every extra scenario, val / test = DEFAULT_GRAPHS' own.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mrtgn.dataset.build import BuildConfig, build_graphs
from mrtgn.dataset.folder import SPLITS
from mrtgn.dataset.observation import load_named_observation
from mrtgn.dataset.splits import Splits, read_splits, write_splits


def link_all(src: Path, dst: Path) -> list[str]:
    """Link every parquet file of ``src`` into ``dst``; returns the scenario ids linked."""
    ids = []
    for f in sorted(src.glob("*.parquet")):
        link = dst / f.name
        if not link.exists():
            link.symlink_to(f.resolve())
        if not f.name.endswith(".events.parquet"):
            ids.append(f.stem)
    return ids


def main() -> None:
    default_raw, default_graphs, extra_raw, observation, out = map(Path, sys.argv[1:6])
    raw = out / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    link_all(default_raw, raw)
    extra = link_all(extra_raw, raw)
    base = read_splits(default_graphs / SPLITS)
    clash = set(extra) & set(base.train + base.val + base.test)
    if clash:
        raise SystemExit(f"extra scenario ids also in {default_graphs}: {sorted(clash)[:3]}")
    spec = None if str(observation) == "perfect" else load_named_observation(observation)
    build_graphs(raw, out / "graphs", BuildConfig(workers=2, observation=spec))
    splits = Splits(base.seed, tuple(sorted(base.train + tuple(extra))), base.val, base.test, base.by)
    write_splits(out / "graphs" / SPLITS, splits)
    print(f"{len(splits.train)} train ({len(base.train)} default + {len(extra)} extra) / {len(splits.val)} val / "
          f"{len(splits.test)} test -> {out / 'graphs'}")


if __name__ == "__main__":
    main()
