"""Make a second validation set for the lever study: a graph folder that holds the first VAL
validation scenarios (and TRAIN training scenarios, for the majority-class reference) of a
bigger graph folder built from the same distributions, e.g. ``scenarios/large.toml``. The
scenario files are linked, not copied.

    python docs/results/levers/subset.py LARGE_GRAPHS OUT [--val 40] [--train 20] [--test N]

The large recipe draws its scenarios from the default recipe's distributions with another seed,
so none of them is in the default dataset; its test split is not used for any lever. ``--test N``
keeps its first N built test scenarios as well: a second held-out test set for models trained on
the default dataset, scored once (``../../paper-no-pool-grad-6epochs/README.md``).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source")
    parser.add_argument("out")
    parser.add_argument("--val", type=int, default=40)
    parser.add_argument("--train", type=int, default=20)
    parser.add_argument("--test", type=int, default=0,
                        help="also keep the first TEST test scenarios that were built (a second held-out test set)")
    args = parser.parse_args()
    src, out = Path(args.source).resolve(), Path(args.out)
    splits = json.loads((src / "splits.json").read_text())
    manifest = json.loads((src / "manifest.json").read_text())
    built = {e["scenario_id"] for e in manifest["scenarios"]}
    keep = {"train": splits["train"][:args.train], "val": splits["val"][:args.val],
            "test": [i for i in splits["test"] if i in built][:args.test]}
    ids = set(keep["train"] + keep["val"] + keep["test"])
    manifest["scenarios"] = [e for e in manifest["scenarios"] if e["scenario_id"] in ids]
    out.mkdir(parents=True, exist_ok=False)
    for entry in manifest["scenarios"]:
        os.symlink(src / entry["file"], out / entry["file"])
    os.symlink(src / "normalization.json", out / "normalization.json")
    (out / "splits.json").write_text(json.dumps({**splits, **keep}, indent=1))
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    print(f"{out}: {len(keep['val'])} validation, {len(keep['train'])} training and {len(keep['test'])} test "
          f"scenarios of {src}")


if __name__ == "__main__":
    main()
