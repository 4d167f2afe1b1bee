"""A study's results: one row per finished evaluation (``results.csv``), the figures and the
report (rendered by :mod:`mrtgn.eval.report`), all rebuilt from the finished jobs'
``metrics.json`` files each time, so rows are never duplicated or lost.

``results.csv`` holds the rows of the spec's splits first, then those of the extra evaluation
sets; its ``eval_set`` column names the set (a split's rows: the split's name). A study that
involves an observation spec (or observed graphs) adds ``trained_on`` (what the run trained on)
and ``observation`` (what the scored graphs are observed as) after it, each ``perfect`` or a
spec's file stem. REPORT.md's tables score the default split; a section at its end gives each
extra evaluation set's headline figures per variant and protocol. The confidence intervals of
every evaluation set (the default split and each extra set) go into a section of REPORT.md and
into ``intervals.csv`` (:mod:`mrtgn.eval.interval_report`); a table of what each set holds and a
note on what the default split can resolve open the report.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import platform
from pathlib import Path
from typing import Any, Mapping, Sequence

from mrtgn.dataset.folder import PERFECT
from mrtgn.errors import MrtgnError
from mrtgn.eval import columns, interval_report, plots
from mrtgn.eval.evaluate import validation_curve
from mrtgn.eval.report import (PROTOCOL_LABELS, ReportContext, ResultRow, ResultTable, display_name, fmt_stat,
                               md_table, render_report)
from mrtgn.io import atomic_write_text
from mrtgn.study.journal import Journal, _now
from mrtgn.study.plan import StudyPlan, Variant
from mrtgn.study.spec import BASE_MODEL, train_config_class

_train_config_class = train_config_class


RESULT_COLUMNS: tuple[str, ...] = columns.RESULTS_CSV
"""The metric columns of ``results.csv`` (one row per finished evaluation job): the registry's
(:data:`mrtgn.eval.columns.RESULTS_CSV`)."""


def _finished_rows(plan: StudyPlan, study_dir: Path, journal: Journal, jobs: Sequence[Any]) -> list[tuple[Any, ResultRow]]:
    """(job, row) per *finished* evaluation job of ``jobs``, read from its metrics.json in
    today's layout (:func:`mrtgn.eval.columns.read_metrics`)."""
    by_name = {v.name: v for v in plan.variants}
    rows = []
    for job in jobs:
        if not journal.is_done(job):
            continue
        metrics = columns.read_metrics(study_dir / job.folder / "metrics.json")
        v = by_name[job.variant]
        rows.append((job, ResultRow(variant=v.name, model=v.model, seed=job.params["seed"], split=job.params["split"],
                                    observe=job.params["observe"], metrics=metrics, tables=v.tables,
                                    ablation=v.ablation, k=v.k)))
    return rows


def collect_results(plan: StudyPlan, study_dir: Path, journal: Journal) -> list[ResultRow]:
    """One row per *finished* evaluation job of the spec's splits (so re-running a study never
    duplicates or loses a row: the set of rows is a function of the journal)."""
    return [row for _, row in _finished_rows(plan, study_dir, journal, plan.eval_jobs())]


def results_csv_text(rows: Sequence[ResultRow]) -> str:
    """``results.csv``: the job's columns, then :data:`RESULT_COLUMNS` (``repr`` of each float)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns.results_csv_header())
    for r in rows:
        writer.writerow([r.variant, r.model, r.ablation or "", "" if r.k is None else r.k, r.seed, r.split,
                         r.observe, *columns.results_csv_cells(r.metrics)])
    return buf.getvalue()


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise MrtgnError(f"cannot read JSON ({err.__class__.__name__})", path=path) from None


def _finished_runs(plan: StudyPlan, study_dir: Path, journal: Journal) -> dict[tuple[str, int], Path]:
    """(variant, seed) -> run folder of every finished training job."""
    runs = {}
    for job in plan.train_jobs():
        if journal.is_done(job):
            runs[(job.variant, job.params["seed"])] = study_dir / job.folder
    return runs


def _epochs_trained(runs: Mapping[tuple[str, int], Path]) -> dict[str, list[int]]:
    """Epochs each finished run actually trained (rows of its metrics.csv), by variant."""
    from mrtgn.model.runfolder import read_metrics_csv

    out: dict[str, list[int]] = {}
    for (variant, _seed), run_dir in sorted(runs.items()):
        out.setdefault(variant, []).append(len(read_metrics_csv(run_dir / "metrics.csv")))
    return out


def describe_device(train_config: Any) -> str:
    """Plain words for the device the runs were configured to train on (CPU runs say so)."""
    import torch

    dev = torch.device(train_config.device)
    if dev.type == "cuda":
        name = torch.cuda.get_device_name(dev) if torch.cuda.is_available() else "not visible to this process"
        return f"GPU `{train_config.device}` ({name}; torch {torch.__version__})"
    threads = train_config.num_threads or torch.get_num_threads()
    cpu = platform.processor() or platform.machine()
    return (f"CPU ({cpu}, {os.cpu_count()} core(s), {threads} torch thread(s) per run, torch "
            f"{torch.__version__}); no GPU was used")


def shown_path(path: Path | str) -> str:
    """``path`` as REPORT.md names it: relative to the working folder when inside it (a
    committed report then names the repository's files, not this machine's folders)."""
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return str(path)


def _data_description(plan: StudyPlan, study_dir: Path, split: str) -> str:
    graph_dir = plan.graph_dir if plan.graph_dir.is_absolute() else study_dir / plan.graph_dir
    where = f"graphs `{shown_path(graph_dir)}`"
    if plan.spec.data.recipe is not None:
        where = f"simulated from `{shown_path(plan.spec.data.recipe)}` into `{shown_path(graph_dir)}`"
    observed = next((j.observation for j in plan.eval_jobs()), None)
    if observed is not None and observed != PERFECT:
        where += f", observed through `{observed}`"
    splits_file = graph_dir / "splits.json"
    if splits_file.is_file():
        splits = _read_json(splits_file)
        counts = ", ".join(f"{len(splits.get(name, []))} {name}" for name in ("train", "val", "test"))
        where += f" ({counts} scenarios)"
    return where


def _per_agent(row: ResultRow) -> list[Mapping[str, Any]]:
    early = row.metrics.get("early")
    per = early.get("per_agent") if isinstance(early, Mapping) else None
    return list(per) if isinstance(per, list) else []


def _study_plots(plan: StudyPlan, study_dir: Path, rows: Sequence[ResultRow],
                 runs: Mapping[tuple[str, int], Path], split: str) -> list[tuple[str, str]]:
    """Draw the report's figures into ``DIR/plots``; returns (caption, path relative to DIR).

    Validation curves and per-agent figures use the first seed (one curve / one cell per agent);
    the K-sweep scatter pools every seed's agents. A figure whose inputs are not finished yet is
    left out (the report lists the pending jobs).
    """
    out_dir = study_dir / "plots"
    spec = plan.spec
    seed0 = spec.seeds[0]
    observe = "full" if "full" in spec.protocols else spec.protocols[0]
    figures: list[tuple[str, str]] = []

    def label(v: Variant) -> str:
        return display_name(v.model, v.name)

    models = [v for v in plan.variants if "models" in v.tables]
    curves = {}
    for v in models:
        run_dir = runs.get((v.name, seed0))
        if run_dir is not None:
            curves[label(v)] = validation_curve(run_dir, "val/ip_accuracy")
    if curves:
        plots.plot_validation_curves(curves, out_dir / "validation_accuracy.png")
        figures.append((f"Validation intent accuracy per epoch (seed {seed0})", "plots/validation_accuracy.png"))

    by_variant = {(r.variant, r.seed): r for r in rows if r.split == split and r.observe == observe}
    accuracy_curves = {label(v): by_variant[(v.name, seed0)].metrics["accuracy_by_observed_index"]
                       for v in models if (v.name, seed0) in by_variant
                       and "accuracy_by_observed_index" in by_variant[(v.name, seed0)].metrics}
    if accuracy_curves:
        plots.plot_accuracy_vs_samples(accuracy_curves, out_dir / "accuracy_vs_samples.png")
        figures.append((f"Intent accuracy versus observed samples ({split}, {observe}, seed {seed0})",
                        "plots/accuracy_vs_samples.png"))
    ecs_values, ttss_values = {}, {}
    for v in models:
        row = by_variant.get((v.name, seed0))
        agents = _per_agent(row) if row else []
        if agents:
            ecs_values[label(v)] = [a["ecs"] for a in agents]
            ttss_values[label(v)] = {f"{a['scenario_id']}:{a['agent_id']}": a["ttss@3"] for a in agents}
    if ecs_values:
        plots.plot_cumulative_ecs(ecs_values, out_dir / "cumulative_ecs.png")
        figures.append((f"Cumulative ECS per model ({split}, {observe}, seed {seed0})", "plots/cumulative_ecs.png"))
        plots.plot_ttss_heatmap(ttss_values, out_dir / "ttss3_heatmap.png")
        figures.append((f"TTSS@3 per agent and model ({split}, {observe}, seed {seed0})", "plots/ttss3_heatmap.png"))

    base = by_variant.get((BASE_MODEL, seed0))
    roles = base.metrics.get("roles") if base else None
    if isinstance(roles, Mapping):
        plots.plot_role_usage(roles["contingency"], roles["role_names"], out_dir / "role_usage.png",
                              title=f"MR-TGN role prototypes (K = {base.k})")
        figures.append((f"MR-TGN argmax prototype x true role ({split}, {observe}, seed {seed0})",
                        "plots/role_usage.png"))

    points = {}
    for v in sorted((v for v in plan.variants if "k_sweep" in v.tables), key=lambda v: v.k or 0):
        pts = [(a["ecs"], a["ttss@3"]) for seed in spec.seeds
               for a in (_per_agent(by_variant[(v.name, seed)]) if (v.name, seed) in by_variant else [])]
        if pts:
            points[f"K={v.k}"] = pts
    if points:
        plots.plot_ecs_vs_ttss(points, out_dir / "k_sweep_ecs_ttss.png")
        figures.append((f"ECS vs TTSS@3 per agent for each K ({split}, {observe}, all seeds)",
                        "plots/k_sweep_ecs_ttss.png"))
    return figures


def collect_eval_set_results(plan: StudyPlan, study_dir: Path, journal: Journal) -> list[tuple[str, ResultRow]]:
    """(eval set name, row) per *finished* evaluation on an extra evaluation set (split ``all``)."""
    return [(job.eval_set, row) for job, row in _finished_rows(plan, study_dir, journal, plan.eval_set_jobs())]


OBSERVATION_COLUMNS: tuple[str, ...] = ("trained_on", "observation")
"""The columns an observed study adds after ``eval_set``."""


def study_csv_text(rows: Sequence[ResultRow], eval_sets: Sequence[str | None],
                   observations: Sequence[tuple[str, str]] | None = None) -> str:
    """:func:`results_csv_text` with an ``eval_set`` column after ``split``: ``eval_sets[i]``
    names row ``i``'s extra evaluation set (None: a row of the spec's splits, named by its split).
    ``observations[i]``: row ``i``'s :data:`OBSERVATION_COLUMNS` values (None: no such columns)."""
    table = list(csv.reader(io.StringIO(results_csv_text(rows))))
    at = table[0].index("split") + 1
    table[0].insert(at, "eval_set")
    for line, row, name in zip(table[1:], rows, eval_sets, strict=True):
        line.insert(at, name or row.split)
    if observations is not None:
        table[0][at + 1:at + 1] = list(OBSERVATION_COLUMNS)
        for line, cells in zip(table[1:], observations, strict=True):
            line[at + 1:at + 1] = list(cells)
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(table)
    return buf.getvalue()


EVAL_SET_COLUMNS: tuple[str, ...] = ("ta_accuracy", "ta_pair_f1", "ip_accuracy", "ip_mission_accuracy",
                                     "ip_macro_f1")
"""The figures the report gives per extra evaluation set (mean ± std over seeds)."""


def eval_sets_section(plan: StudyPlan, tagged: Sequence[tuple[str, ResultRow]]) -> str:
    """REPORT.md's section on the extra evaluation sets: one table per set, a row per variant
    and protocol; empty when the spec has none."""
    if not plan.spec.eval_sets:
        return ""
    out = ["## Extra evaluation sets", "",
           "Every run scored on every scenario (split `all`) of each extra evaluation set of the spec "
           "(an observation of the study's own data: on its split); cells as above.", ""]
    split = "test" if "test" in plan.spec.splits else plan.spec.splits[0]
    for es in plan.spec.eval_sets:
        rows = [r for name, r in tagged if name == es.name]
        if es.of_study_data:
            source = f"the study's data observed through `{shown_path(es.observation)}`, split `{split}`"
        elif es.recipe is not None:
            source = f"simulated from `{shown_path(es.recipe)}`" + (
                "" if es.observation is None else f", observed through `{shown_path(es.observation)}`")
        else:
            source = f"graphs `{shown_path(es.graphs)}`"
        out += [f"### {es.name} ({source})", ""]
        if not rows:
            out += ["No finished evaluation yet.", ""]
            continue
        table = ResultTable(rows, split if es.of_study_data else "all")
        body = []
        for v in plan.variants:
            for observe in plan.spec.protocols:
                selected = table.select(observe=observe, variant=v.name)
                if selected:
                    body.append([display_name(v.model, v.name), observe]
                                + [fmt_stat(table.stat(selected, name, columns.column(name).scale))
                                   for name in EVAL_SET_COLUMNS])
        out += [md_table(["Model", "Protocol"] + [columns.column(n).label for n in EVAL_SET_COLUMNS], body), ""]
    return "\n".join(out)


def write_study_report(plan: StudyPlan, study_dir: str | Path, *, command: str = "") -> tuple[Path, Path]:
    """Rebuild ``results.csv``, the figures and the report from the study's finished jobs."""
    from mrtgn.model.runfolder import code_version

    study_dir = Path(study_dir)
    journal = Journal(study_dir)
    on_splits = _finished_rows(plan, study_dir, journal, plan.eval_jobs())
    on_sets = _finished_rows(plan, study_dir, journal, plan.eval_set_jobs())
    rows = [row for _, row in on_splits]
    tagged = [(job.eval_set, row) for job, row in on_sets]
    observations = ([(plan.trained_on[job.variant], job.observation) for job, _ in [*on_splits, *on_sets]]
                    if plan.observed else None)
    results_csv = study_dir / "results.csv"
    atomic_write_text(results_csv, study_csv_text([*rows, *(r for _, r in tagged)],
                                                  [None] * len(rows) + [name for name, _ in tagged], observations))
    spec = plan.spec
    split = "test" if "test" in spec.splits else spec.splits[0]
    runs = _finished_runs(plan, study_dir, journal)
    figures = _study_plots(plan, study_dir, rows, runs, split) if spec.output.plots else []
    train_config = _train_config_class()(**spec.train)
    ctx = ReportContext(
        title=f"{spec.name}: results",
        command=command or f"mrtgn experiment {spec.path} --out {study_dir}",
        code_version=code_version(),
        date=_now(),
        device=describe_device(train_config),
        epochs=_epochs_trained(runs),
        configured_epochs=train_config.epochs,
        seeds=spec.seeds,
        data=_data_description(plan, study_dir, split),
        split=split,
        plots=figures,
        pending_jobs=sum(not journal.is_done(j) for j in plan.jobs),
    )
    sets = [interval_report.EvalSetRows(split, [r for r in rows if r.split == split])]
    sets += [interval_report.EvalSetRows(es.name, [r for name, r in tagged if name == es.name]) for es in spec.eval_sets]
    found = interval_report.compute(sets, spec.protocols)
    atomic_write_text(study_dir / INTERVALS_CSV, interval_report.intervals_csv_text(found))
    notes = [composition_table(plan, study_dir, split), interval_report.resolution_note(found, split)]
    ctx = dataclasses.replace(ctx, notes=tuple(n for n in notes if n))
    report = study_dir / spec.output.report
    extra = "\n".join(part for part in (interval_report.intervals_section(sets, spec.protocols, found, PROTOCOL_LABELS),
                                          eval_sets_section(plan, tagged)) if part)
    atomic_write_text(report, render_report(rows, ctx) + (extra + "\n" if extra else ""))
    return report, results_csv


INTERVALS_CSV = "intervals.csv"
"""The study's intervals beside results.csv (:func:`mrtgn.eval.interval_report.intervals_csv_text`)."""


def composition_table(plan: StudyPlan, study_dir: Path, split: str) -> str:
    """What each evaluation set holds (the report's split of the study's graphs, then every
    extra set): scenarios, teams of each mission, aircraft and agent-samples (full history),
    counted from the graph files; a set not built yet says so."""
    from mrtgn.dataset.composition import composition
    from mrtgn.dataset.splits import read_splits
    from mrtgn.labels import MISSION_INTENTS

    def folder(path: Path) -> Path:
        return path if path.is_absolute() else study_dir / path

    body = []
    entries = [(f"`{split}` split", folder(plan.graph_dir), split)]
    entries += [(f"`{name}` (all)", folder(path), None) for name, path in plan.eval_graph_dirs.items()]
    for name, graph_dir, which in entries:
        if not (graph_dir / "splits.json").is_file():
            body.append([name, "not built yet"] + [""] * (len(MISSION_INTENTS) + 2))
            continue
        ids = None if which is None or which == "all" else read_splits(graph_dir / "splits.json")[which]
        c = composition(graph_dir, ids)
        body.append([name, str(c.scenarios), *map(str, c.mission_teams), str(c.agents), str(c.agent_samples)])
    header = ["Evaluation set", "Scenarios", *(f"{m} teams" for m in MISSION_INTENTS), "Aircraft", "Agent-samples"]
    return "What each evaluation set holds (from its graph files; agent-samples under full history):\n\n" + md_table(header, body)
