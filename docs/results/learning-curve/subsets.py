"""Learning-curve graph folders: the first N scenarios of a built recipe for training and
validation, and the *whole* recipe's test split for every N (one test set, the same protocol).

    python docs/results/learning-curve/subsets.py FULL_GRAPH_DIR OUT_DIR 74 222 740

For each N writes OUT_DIR/n-<N>/: symbolic links to the .npz files, ``manifest.json`` (those
scenarios), ``splits.json`` (train / val = the full folder's train / val scenarios among the first N
ids in sorted order; test = the full folder's test split) and the full folder's
``normalization.json`` (only used by the ``paper`` feature set; the default ``invariant`` set fits
its own on the subset's training split). Nothing is copied or rebuilt.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main() -> None:
    full, out, sizes = Path(sys.argv[1]), Path(sys.argv[2]), [int(n) for n in sys.argv[3:]]
    manifest = json.loads((full / "manifest.json").read_text())
    splits = json.loads((full / "splits.json").read_text())
    ok = sorted((e for e in manifest["scenarios"] if e["status"] == "ok"), key=lambda e: e["scenario_id"])
    test = set(splits["test"])
    for n in sizes:
        first = {e["scenario_id"] for e in ok[:n]}
        keep = first | test
        folder = out / f"n-{n}"
        folder.mkdir(parents=True, exist_ok=True)
        for e in ok:
            link = folder / e["file"]
            if e["scenario_id"] in keep and not link.exists():
                link.symlink_to((full / e["file"]).resolve())
        sub = {"seed": splits["seed"],
               "train": sorted(set(splits["train"]) & first), "val": sorted(set(splits["val"]) & first),
               "test": sorted(test)}
        (folder / "splits.json").write_text(json.dumps(sub, indent=1))
        (folder / "manifest.json").write_text(json.dumps(
            {**manifest, "scenarios": [e for e in ok if e["scenario_id"] in keep]}, indent=1))
        (folder / "normalization.json").write_text((full / "normalization.json").read_text())
        print(f"n-{n}: {len(sub['train'])} train / {len(sub['val'])} val / {len(sub['test'])} test -> {folder}")


if __name__ == "__main__":
    main()
