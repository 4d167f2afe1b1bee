"""``mrtgn evaluate`` of several runs: one comparison table (``comparison.md`` /
``comparison.json``, columns from :mod:`mrtgn.eval.columns`) plus the per-model plots side by
side; and the command's entry point :func:`evaluate_runs` (one run or several)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from mrtgn.errors import MrtgnError
from mrtgn.eval import columns, metrics, plots
from mrtgn.eval.evaluate import (EARLY_K, EvalTarget, _frac, _num, _pct, _ttss_by_agent, default_out_dir,
                                 evaluate_run)
from mrtgn.io import atomic_write_json, atomic_write_text
from mrtgn.model.device import torch_threads
from mrtgn.progress import NullProgress, Progress


def run_labels(run_dirs: Sequence[Path]) -> list[str]:
    """Short unique labels: the folder name, or parent/name where names repeat."""
    names = [p.name for p in run_dirs]
    return [f"{p.parent.name}/{p.name}" if names.count(p.name) > 1 else p.name for p in run_dirs]


def comparison_rows(results: dict[str, dict]) -> list[dict[str, Any]]:
    """The comparison table's rows (``comparison.json``): the run, then each column's raw value
    under its short header."""
    return [{"run": name, **{columns.column(c).short: columns.lookup(m, c) for c in columns.COMPARISON}}
            for name, m in results.items()]


def reference_rows(ref: dict | None) -> dict[str, dict]:
    """The label-only reference predictors of a metrics.json ``reference`` entry, each shaped
    like a metrics.json (:func:`mrtgn.eval.columns.reference_metrics`), labelled for a results
    table."""
    if not ref:
        return {}
    out = {"every agent alone (reference, TA floor)": columns.reference_metrics(ref["every_agent_alone"])}
    what_of = {"majority_class": "majority class", "majority_mission_class": "majority mission intent"}
    for key in metrics.majority_keys(ref):
        r, what = ref[key], what_of[key]
        out[f"{what} {r['intent'] or '--'} (reference, IP floor)"] = columns.reference_metrics(r)
    return out


FORMATS = {"percent": _pct, "count": _num, "number": _num, "fraction": _frac}
"""How the comparison table shows each column kind (:data:`mrtgn.eval.columns.KINDS`)."""


def comparison_markdown(results: dict[str, dict], references: bool = True) -> str:
    """One markdown table, one row per run, columns :data:`mrtgn.eval.columns.COMPARISON`;
    accuracies in percent, counts as numbers. With ``references`` the label-only reference rows
    of the first run's evaluation follow (the same split and protocol for every run)."""
    cols = [columns.column(c) for c in columns.COMPARISON]
    head = ["run", *(c.short for c in cols)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    rows = dict(results)
    if references and results:
        rows.update(reference_rows(next(iter(results.values())).get("reference")))
    for name, m in rows.items():
        cells = [FORMATS[c.kind](columns.lookup(m, c.name)) for c in cols]
        lines.append("| " + " | ".join([name, *cells]) + " |")
    return "\n".join(lines) + "\n"


def compare_runs(
    run_dirs: Sequence[str | Path],
    graph_dir: str | Path,
    split: str = "test",
    observe: str = "full",
    out_dir: str | Path | None = None,
    progress: Progress = NullProgress(),
    team_decoder: str | None = None,
    device: str = "cpu",
) -> dict:
    """Evaluate several runs (each as :func:`evaluate_run`) and compare them.

    With ``out_dir`` each run's results go to ``out_dir/<label>/`` and the comparison to
    ``out_dir``; without it each run keeps its default folder and the comparison goes to
    ``<common parent of the runs>/comparison/<split>-<observe>/``. Writes ``comparison.md``,
    ``comparison.json`` (rows of the table plus each run's metrics.json path) and the plots
    ``ecs_cumulative.png``, ``ttss_heatmap.png``, ``accuracy_vs_samples.png`` with one
    series per run. Returns ``{"table": markdown, "rows": [...], "runs": {label: metrics},
    "out_dir": comparison folder, "run_out_dirs": {label: folder}}``.
    """
    target = EvalTarget(split=split, observe=observe, team_decoder=team_decoder)
    dirs = [Path(p) for p in run_dirs]
    if not dirs:
        raise MrtgnError("no run folders given", field="RUN_DIR")
    labels = run_labels(dirs)
    if out_dir is not None:
        cmp_dir = Path(out_dir)
        run_out = {lab: cmp_dir / lab.replace("/", "_") for lab in labels}
    else:
        common = _common_parts([d.resolve() for d in dirs])
        if len(common) <= 1:  # only the filesystem root in common: no sensible default
            raise MrtgnError("the run folders share no parent folder: pass --out for the comparison", field="out")
        cmp_dir = Path(*common) / "comparison" / target.name
        run_out = {lab: default_out_dir(d, target) for lab, d in zip(labels, dirs)}
    for d in dirs:  # fail before any work on a bad folder
        if not (d / "checkpoints" / "best.pt").is_file():
            raise MrtgnError("no checkpoint (checkpoints/best.pt missing): train the run first", path=d,
                             field="checkpoints/best.pt")
    results = {}
    for lab, d in zip(labels, dirs):
        results[lab] = evaluate_run(d, graph_dir, split=split, observe=observe, out_dir=run_out[lab], progress=progress,
                                    team_decoder=team_decoder, device=device)
    table = comparison_markdown(results)
    rows = comparison_rows(results)
    k = EARLY_K
    plots.plot_cumulative_ecs({lab: [a["ecs"] for a in m["early"]["per_agent"]] for lab, m in results.items()},
                              cmp_dir / "ecs_cumulative.png")
    plots.plot_ttss_heatmap({lab: _ttss_by_agent(m["early"]["per_agent"], k) for lab, m in results.items()},
                            cmp_dir / "ttss_heatmap.png", k=k)
    plots.plot_accuracy_vs_samples({lab: m["accuracy_by_observed_index"] for lab, m in results.items()},
                                   cmp_dir / "accuracy_vs_samples.png")
    decoder = "" if target.team_decoder is None else f", team decoder `{target.team_decoder}`"
    header = f"# Comparison: split `{target.split}`, observation `{target.observe}`{decoder}\n\n"
    atomic_write_text(cmp_dir / "comparison.md", header + table)
    atomic_write_json(cmp_dir / "comparison.json", {
        "split": target.split, "observe": target.observe, "team_decoder": target.team_decoder, "rows": rows,
        "reference": next(iter(results.values())).get("reference"),
        "metrics": {lab: str(run_out[lab] / "metrics.json") for lab in labels},
    })
    return {"table": table, "rows": rows, "runs": results, "out_dir": str(cmp_dir),
            "run_out_dirs": {lab: str(run_out[lab]) for lab in labels}}


def _common_parts(paths: Sequence[Path]) -> tuple[str, ...]:
    """Path parts of the deepest folder containing every path's parent."""
    common: list[str] = []
    for items in zip(*(p.parent.parts for p in paths)):
        if len(set(items)) != 1:
            break
        common.append(items[0])
    return tuple(common)


@dataclass(frozen=True)
class EvaluateResult:
    """What ``mrtgn evaluate`` prints: a table and where everything was written."""

    table: str
    out_dirs: tuple[str, ...]
    comparison_dir: str | None


def headline_markdown(label: str, m: dict) -> str:
    """The comparison table with one row (what a single-run evaluate prints)."""
    return comparison_markdown({label: m})


def evaluate_runs(
    run_dirs: Sequence[str | Path],
    graph_dir: str | Path,
    split: str = "test",
    observe: str = "full",
    out_dir: str | Path | None = None,
    progress: Progress = NullProgress(),
    team_decoder: str | None = None,
    device: str = "cpu",
    threads: int = 0,
) -> EvaluateResult:
    """``mrtgn evaluate``: one run -> :func:`evaluate_run` into ``out_dir`` (or its default
    folder); several -> :func:`compare_runs`. Returns the table to print and the folders.

    ``threads``: torch intra-op threads while predicting (0 keeps torch's default, one per core).
    Several evaluations side by side on few cores need 1 each: at the default they oversubscribe
    the cores and each runs many times slower."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise MrtgnError(f"must be an integer >= 0, got {threads!r}", field="threads")
    dirs = [Path(p) for p in run_dirs]
    with torch_threads(threads):
        if len(dirs) == 1:
            target = EvalTarget(split=split, observe=observe, team_decoder=team_decoder)
            out = Path(out_dir) if out_dir is not None else default_out_dir(dirs[0], target)
            m = evaluate_run(dirs[0], graph_dir, split=split, observe=observe, out_dir=out, progress=progress,
                             team_decoder=team_decoder, device=device)
            return EvaluateResult(headline_markdown(dirs[0].name, m), (str(out),), None)
        res = compare_runs(dirs, graph_dir, split=split, observe=observe, out_dir=out_dir, progress=progress,
                           team_decoder=team_decoder, device=device)
    return EvaluateResult(res["table"], tuple(res["run_out_dirs"].values()), res["out_dir"])
