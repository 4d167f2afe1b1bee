"""Turn a trained run folder and its evaluations into the bundled model folder, with its card.

::

    .venv/bin/python -m mrtgn.models.build_bundle RUN_DIR --val VAL_EVAL_DIR --test TEST_EVAL_DIR \\
        [--eval NAME=EVAL_DIR ...] --card-intro INTRO.md [--graphs GRAPH_DIR] [--out models/mr-tgn-default]

The bundle holds what ``load_run`` and ``mrtgn predict`` need, nothing more: ``config.toml``,
``run.json``, ``normalization.json``, ``calibration.json`` (where the run has one),
``checkpoints/best.pt`` (copied byte for byte: the calibration names its hash),
``input_profile.json`` (the run's, or computed from the training split of ``--graphs`` / the
run's recorded graph folder for a run trained before runs stored one), the evaluations'
``metrics.json`` as ``eval/val/metrics.json``, ``eval/test/metrics.json`` and
``eval/<NAME>/metrics.json`` for each ``--eval`` (e.g. the splits seen through an observation
spec), and
``MODEL_CARD.md``: ``--card-intro`` (the data, recipe, count, seed and the exact commands, as the
maintainer writes them), then the code version, the figures table (:func:`figures_table`, from
the stored metrics, so the card cannot drift from them) and the intended use and known limits.
The output folder is replaced whole; the run folder is only read.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

from mrtgn.errors import MrtgnError

BUNDLE = Path(__file__).resolve().parent / "mr-tgn-default"
CARD = "MODEL_CARD.md"
RUN_FILES = ("config.toml", "run.json", "normalization.json", "calibration.json", "checkpoints/best.pt")
REQUIRED = ("config.toml", "run.json", "normalization.json", "checkpoints/best.pt")
SPLITS = ("val", "test")

LIMITS = """## Intended use

Team assignment and collective intent (SSS, EPS, ASS, Recon, NM) of aircraft tracks that look like
the training data: fixed-wing aircraft in phased air-combat missions, at the simulator's 10 Hz, in
the project's frame (`mrtgn predict` reads mrtgn parquet, Tacview ACMI, CSV tracks and the
published CSVs and resamples them). A research baseline, not an operational tool.

## Known limits

- Trained on simulated missions only: real recordings differ in manoeuvres, sensors and tactics.
- Inputs outside the training range of speed, altitude, turn rate, nearest-neighbour distance,
  agent count or sample interval (`input_profile.json`) get a warning: predictions there are
  unreliable (the published dataset's near-static samples are such an input).
- Early in a mission SSS and EPS look alike by design; intents firm up as the phases unfold.
- Tracks are interpolated to 10 Hz; sparse or jumpy tracks give noisy velocities and turn rates.
"""


def _pct(value) -> str:
    return "--" if value is None else f"{100 * float(value):.1f} %"


def evaluations(bundle: str | Path) -> list[str]:
    """The bundle's evaluation names: ``val``, ``test``, then the extra ones by name."""
    names = [p.name for p in (Path(bundle) / "eval").iterdir() if (p / "metrics.json").is_file()]
    return sorted(names, key=lambda name: (SPLITS.index(name) if name in SPLITS else len(SPLITS), name))


def figures_table(bundle: str | Path) -> str:
    """The card's figures: per evaluation, TA and IP next to their label-only floors (every agent
    alone; the training split's majority class), from ``eval/<name>/metrics.json``."""
    bundle = Path(bundle)
    lines = ["| evaluation | split | scenarios | agent-samples | TA accuracy | TA floor (every agent alone) | "
             "IP accuracy | IP floor (majority class) | IP macro-F1 | IP mission | IP mission floor |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in evaluations(bundle):
        m = json.loads((bundle / "eval" / name / "metrics.json").read_text(encoding="utf-8"))
        ref = m["reference"]
        ta = m["ta"] or {}
        lines.append(
            f"| {name} | {m['split']} | {m['counts']['scenarios']} | {m['counts']['agent_samples']} | {_pct(ta.get('accuracy'))} "
            f"| {_pct(ref['every_agent_alone']['ta_accuracy'])} | {_pct(m['ip']['accuracy'])} "
            f"| {_pct(ref['majority_class']['ip_accuracy'])} ({ref['majority_class']['intent']}) "
            f"| {_pct(m['ip']['macro_f1'])} | {_pct(m['ip_mission']['accuracy'])} "
            f"| {_pct(ref['majority_mission_class']['ip_mission_accuracy'])} |")
    return "\n".join(lines) + "\n"


def card_text(bundle: Path, intro: str) -> str:
    info = json.loads((bundle / "run.json").read_text(encoding="utf-8"))
    test = json.loads((bundle / "eval" / "test" / "metrics.json").read_text(encoding="utf-8"))
    return "\n".join([
        intro.rstrip() + "\n",
        "## Code version",
        "",
        f"Trained with mrtgn `{info.get('code_version', '?')}` (torch {info.get('torch_version', '?')}), "
        f"model `{info['model']}`, seed {info['seed']}; evaluated with `{test.get('evaluated_with', '?')}`, "
        f"team decoder `{test.get('team_decoder', '?')}`.",
        "",
        "## Figures",
        "",
        "Validation and test splits of the training data (`mrtgn evaluate`, protocol "
        f"`{test.get('observe', 'full')}`), as they are and as the observation specs named in the "
        "evaluation column see them, next to their label-only floors. Rendered from "
        "`eval/<evaluation>/metrics.json` by `mrtgn.models.build_bundle.figures_table`.",
        "",
        figures_table(bundle),
        LIMITS,
    ])


def build_bundle(run_dir: str | Path, val: str | Path, test: str | Path, intro: str,
                 out: str | Path = BUNDLE, graphs: str | Path | None = None,
                 extra: dict[str, Path] | None = None) -> Path:
    """Write the bundle of ``run_dir`` (see the module docstring) into ``out``; returns it."""
    from mrtgn.dataset.profile import PROFILE_FILE, profile_graphs, write_profile

    run_dir, out = Path(run_dir), Path(out)
    for name in REQUIRED:
        if not (run_dir / name).is_file():
            raise MrtgnError("missing from the run folder", path=run_dir / name)
    evals = {"val": Path(val), "test": Path(test), **{k: Path(v) for k, v in (extra or {}).items()}}
    for split, folder in evals.items():
        if not (folder / "metrics.json").is_file():
            raise MrtgnError(f"no metrics.json: not an evaluation folder of `mrtgn evaluate` ({split})", path=folder)
        m = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        if split in SPLITS and m.get("split") != split:
            raise MrtgnError(f"evaluation of split {m.get('split')!r}, expected {split!r}", path=folder / "metrics.json",
                             field="split")
    tmp = Path(tempfile.mkdtemp(prefix=".bundle-", dir=out.parent if out.parent.exists() else None))
    try:
        for name in RUN_FILES:
            if (run_dir / name).is_file():
                (tmp / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(run_dir / name, tmp / name)
        if (run_dir / PROFILE_FILE).is_file():
            shutil.copy2(run_dir / PROFILE_FILE, tmp / PROFILE_FILE)
        else:
            from mrtgn.dataset.folder import load_graphs
            from mrtgn.model.runfolder import RunPaths, read_run_json, recorded_graph_dir

            paths = RunPaths(run_dir)
            folder = Path(graphs) if graphs is not None else recorded_graph_dir(paths, read_run_json(paths))
            write_profile(tmp / PROFILE_FILE, profile_graphs(load_graphs(folder).split("train")))
        for split, folder in evals.items():
            (tmp / "eval" / split).mkdir(parents=True)
            shutil.copy2(folder / "metrics.json", tmp / "eval" / split / "metrics.json")
        (tmp / CARD).write_text(card_text(tmp, intro), encoding="utf-8")
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--val", type=Path, required=True, help="evaluation folder of the val split")
    parser.add_argument("--test", type=Path, required=True, help="evaluation folder of the test split")
    parser.add_argument("--eval", action="append", default=[], metavar="NAME=DIR",
                        help="a further evaluation folder, shown as row NAME (repeatable)")
    parser.add_argument("--card-intro", type=Path, required=True, help="markdown: data, recipe, count, seed, commands")
    parser.add_argument("--graphs", type=Path, default=None, help="graph folder for the input profile (default: the run's)")
    parser.add_argument("--out", type=Path, default=BUNDLE)
    args = parser.parse_args(argv)
    try:
        extra = {}
        for item in args.eval:
            name, sep, folder = item.partition("=")
            if not sep or not name:
                raise MrtgnError(f"expected NAME=DIR, got {item!r}", field="--eval")
            extra[name] = Path(folder)
        out = build_bundle(args.run_dir, args.val, args.test, args.card_intro.read_text(encoding="utf-8"), args.out,
                           args.graphs, extra)
    except MrtgnError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"{out}: {size / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
