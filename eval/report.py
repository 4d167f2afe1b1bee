"""REPORT.md for a study: the paper's result tables, filled with this study's numbers.

Every cell is the mean +- sample standard deviation (``ddof = 1``) over the study's seeds of one
metric from the runs' ``metrics.json`` files, in percent for accuracies; with a single seed the
cell is the bare value (a standard deviation needs two). The paper's own figure follows in
parentheses where the paper reports one (copied from its tables; "Results and Discussion").
Tables: the targets of the evaluation issue, stated plainly with the numbers; the headline scores
per protocol (TA with the same-team pair precision / recall / F1 and the ARI beside it, IP with
mission-only IP and IP without the ambiguous phase-1 SSS / EPS samples beside it); phase-wise TA / IP accuracy under full history and from phase 2; the
same-team pair F1 per phase; the ablation, the K sensitivity, early-prediction counts; then the
figures. The headline, phase and pair-F1 tables end with labelled *reference rows*: label-only
predictors computed on the same split and protocol (no model), "every agent alone" (the TA
floor) and "majority class" (the IP floor, the majority taken from the training split), read
from the ``reference`` entry of the evaluations' metrics.json.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from mrtgn.eval import columns
from mrtgn.eval.columns import phase_column, reference_metrics
from mrtgn.eval.metrics import majority_keys
from mrtgn.eval.paper import (ABLATION_LABELS, MODEL_LABELS, PAPER_ABLATION, PAPER_ECS_AGENTS,  # noqa: F401
                              PAPER_ECS_COUNTS, PAPER_EPOCHS, PAPER_FROM_PHASE_2, PAPER_FULL_HISTORY, PAPER_K,
                              PhasePair)
from mrtgn.eval.resulttable import (ResultRow, ResultTable, Stat, display_name, fmt_count, fmt_paper,  # noqa: F401
                                    fmt_share, fmt_stat, md_table, metric_value, model_label, seed_stat)
from mrtgn.io import atomic_write_text

PHASE_COLUMNS_FULL: tuple[tuple[str, str], ...] = (("1", "Phase 1"), ("2", "Phase 2"), ("3", "Phase 3"),
                                                    ("NM", "NM"), ("overall", "Overall"))
PHASE_COLUMNS_P2: tuple[tuple[str, str], ...] = (("2", "Phase 2"), ("3", "Phase 3"), ("NM", "NM"),
                                                  ("overall", "Overall"))
PROTOCOL_LABELS: dict[str, str] = {"full": "full history", "from-phase-2": "observation from phase 2"}

EARLY_COLUMNS: tuple[str, ...] = ("within_5", "within_10", "within_15", "within_20", "median", "never", "agents")


@dataclass(frozen=True)
class Target:
    """A claim the evaluation issue asks the study to show, checked on the report split."""

    description: str
    check: Callable[["ResultTable"], tuple[bool | None, str]]  # (met, evidence); None = not evaluated

# ----------------------------------------------------------------------------------------------
# tables


SPLIT_ROLE = {"test": "held out; nothing was tuned on it", "val": "validation: where choices are made",
              "train": "training split: in-sample", "all": "every scenario of the folder"}
"""What the scored split is for, as the report's data table says it."""

REFERENCE_ALONE = "*Reference: every agent alone* (TA floor)"


def fmt_value(value: float | None, scale: float = 100.0, digits: int = 1) -> str:
    """One number that does not vary over seeds (a reference row): no ``±``."""
    return "--" if value is None else f"{value * scale:.{digits}f}"


def majority_label(ref: Mapping[str, Any], key: str) -> str:
    """``*Reference: majority class (NM, training split)* (IP floor)`` and the mission one."""
    r = ref.get(key) or {}
    source = r.get("source", "")
    what = "majority class" if key == "majority_class" else "majority mission intent"
    floor = "IP floor" if key == "majority_class" else "mission-only IP floor"
    return f"*Reference: {what} ({r.get('intent') or '--'}, {source})* ({floor})"


def digits(col: columns.Column) -> int:
    """Decimals of a REPORT.md cell: 3 for a fraction (ARI, NMI), 1 otherwise."""
    return 3 if col.kind == "fraction" else 1


def _reference_headline(ref: Mapping[str, Any]) -> list[list[str]]:
    """The headline table's reference rows, cells in :data:`mrtgn.eval.columns.HEADLINE` order
    (``--`` where a reference predictor has no such figure)."""
    cols = [columns.column(c) for c in columns.HEADLINE]
    entries = [(REFERENCE_ALONE, ref.get("every_agent_alone"))]
    entries += [(majority_label(ref, key), ref.get(key)) for key in majority_keys(dict(ref))]
    return [[label] + [fmt_value(columns.value(reference_metrics(entry), c.name), c.scale, digits(c)) for c in cols]
            for label, entry in entries]


def headline_table(table: ResultTable, observe: str, paper: Mapping[str, Mapping[str, PhasePair]]) -> str:
    """Overall scores of every model under one protocol, with the honest companions of TA (same-
    team pair precision / recall / F1, ARI) and of IP (mission-only IP), then the reference rows."""
    cols = [columns.column(c) for c in columns.HEADLINE]
    header = ["Model"] + [c.label for c in cols]
    body = []
    for rep in table.variants("models"):
        rows = table.select(observe=observe, variant=rep.variant)
        ta_ref, ip_ref = (paper.get(rep.model, {}) if rep.variant == rep.model else {}).get("overall", (None, None))
        cells = [model_label(rep)]
        for c in cols:
            cell = fmt_stat(table.stat(rows, c.name, c.scale), digits(c))
            cells.append(cell + fmt_paper({"ta_accuracy": ta_ref, "ip_accuracy": ip_ref}.get(c.name)))
        body.append(cells)
    ref = table.reference(observe)
    if ref is not None:
        body += _reference_headline(ref)
    return md_table(header, body)


def phase_table(table: ResultTable, observe: str, phases: Sequence[tuple[str, str]],
                paper: Mapping[str, Mapping[str, PhasePair]]) -> str:
    header = ["Model"] + [f"{label} {m}" for _, label in phases for m in ("TA", "IP")]
    body = []
    for rep in table.variants("models"):
        rows = table.select(observe=observe, variant=rep.variant)
        ref = paper.get(rep.model, {}) if rep.variant == rep.model else {}
        cells = [model_label(rep)]
        for phase, _ in phases:
            ta_ref, ip_ref = ref.get(phase, (None, None))
            for metric, p in (("ta_accuracy", ta_ref), ("ip_accuracy", ip_ref)):
                cells.append(fmt_stat(table.stat(rows, phase_column(phase, metric), 100.0)) + fmt_paper(p))
        body.append(cells)
    ref = table.reference(observe)
    if ref is not None:
        alone = reference_metrics(ref.get("every_agent_alone"))
        body.append([REFERENCE_ALONE] + [cell for phase, _ in phases for cell in (
            fmt_value(columns.value(alone, phase_column(phase, "ta_accuracy"))), "--")])
        for key in majority_keys(dict(ref)):
            floor = reference_metrics(ref.get(key))
            body.append([majority_label(ref, key)] + [cell for phase, _ in phases for cell in (
                "--", fmt_value(columns.value(floor, phase_column(phase, "ip_accuracy"))))])
    return md_table(header, body)


def pair_f1_table(table: ResultTable, observe: str, phases: Sequence[tuple[str, str]]) -> str:
    """Same-team pair F1 (%) per phase (pairs with both agents in the phase) and overall. NM has
    no same-team pairs, so no column."""
    phases = [(p, label) for p, label in phases if p != "NM"]
    header = ["Model"] + [label for _, label in phases]
    body = []
    for rep in table.variants("models"):
        rows = table.select(observe=observe, variant=rep.variant)
        body.append([model_label(rep)] + [fmt_stat(table.stat(rows, phase_column(p, "ta_pair_f1"), 100.0))
                                          for p, _ in phases])
    ref = table.reference(observe)
    if ref is not None:
        alone = reference_metrics(ref.get("every_agent_alone"))
        body.append([REFERENCE_ALONE] + [fmt_value(columns.value(alone, phase_column(p, "ta_pair_f1")))
                                         for p, _ in phases])
    return md_table(header, body)


def ablation_table(table: ResultTable, observe: str) -> str:
    header = ["Variant", "Intent accuracy (%)", "Paper (%)", "TA accuracy (%)", "Intent macro-F1 (%)",
              "Pair F1 (%)", "Mission-only IP (%)", "IP w/o phase-1 SSS/EPS (%)"]
    body = []
    for rep in table.variants("ablations"):
        rows = table.select(observe=observe, variant=rep.variant)
        key = rep.ablation or rep.variant
        ref = PAPER_ABLATION.get(key)
        body.append([
            ABLATION_LABELS.get(key, rep.variant),
            fmt_stat(table.stat(rows, "ip_accuracy", 100.0), 2),
            "--" if ref is None else f"{ref[0]:.2f} ± {ref[1]:.2f}",
            *(fmt_stat(table.stat(rows, name, 100.0), 2) for name in (
                "ta_accuracy", "ip_macro_f1", "ta_pair_f1", "ip_mission_accuracy", "ip_unambiguous_accuracy")),
        ])
    return md_table(header, body)


def k_table(table: ResultTable, observe: str) -> str:
    header = ["K", "Intent accuracy (%)", "TA accuracy (%)", "ECS median", "TTSS@3 median",
              "ECS within 5", "TTSS@3 within 5", "ECS never", "TTSS@3 never", "agents"]
    body = []
    for rep in sorted(table.variants("k_sweep"), key=lambda r: r.k or 0):
        rows = table.select(observe=observe, variant=rep.variant)
        k = f"{rep.k}" + (" (paper's choice)" if rep.k == PAPER_K else "")
        body.append([
            k,
            fmt_stat(table.stat(rows, "ip_accuracy", 100.0)),
            fmt_stat(table.stat(rows, "ta_accuracy", 100.0)),
            fmt_stat(table.stat(rows, "ecs/median")),
            fmt_stat(table.stat(rows, "ttss@3/median")),
            *(agents_cell(table, rows, name) for name in ("ecs/within_5", "ttss@3/within_5", "ecs/never",
                                                           "ttss@3/never")),
            fmt_count(table.stat(rows, "ecs/agents")),
        ])
    return md_table(header, body)


def agents_cell(table: ResultTable, rows: Sequence[ResultRow], name: str) -> str:
    """An early-prediction count column (``ecs/within_5``): agents, integer, with their
    percentage of the agents scored (:func:`mrtgn.eval.resulttable.fmt_share`)."""
    of = name.split("/")[0] + "/agents"
    return fmt_share(table.stat(rows, name), table.share_stat(rows, name, of))


def early_table(table: ResultTable, observe: str, metric: str) -> str:
    """ECS or TTSS@3 counts of agents per model: ``169 (84.5 %)``, the paper's count after it
    (``; paper 8/13 (61.5 %)``), the median in samples and the agents scored."""
    header = ["Model", "within 5", "within 10", "within 15", "within 20", "median", "never", "agents"]
    body = []
    for rep in table.variants("models"):
        rows = table.select(observe=observe, variant=rep.variant)
        ref = PAPER_ECS_COUNTS.get(rep.model, {}) if metric == "ecs" and rep.variant == rep.model else {}
        cells = [model_label(rep)]
        for col in EARLY_COLUMNS:
            name = f"{metric}/{col}"
            if col == "agents":
                cell = fmt_count(table.stat(rows, name))
            elif col == "median":
                cell = fmt_stat(table.stat(rows, name))
            else:
                cell = agents_cell(table, rows, name)
            if col in ref:
                cell += f"; paper {ref[col]}/{PAPER_ECS_AGENTS} ({100 * ref[col] / PAPER_ECS_AGENTS:.1f} %)"
            cells.append(cell)
        body.append(cells)
    return md_table(header, body)


def roles_table(table: ResultTable, observe: str) -> str:
    """What the latent prototypes learned, for every variant with a role module: how evenly they
    are used (effective number = exp of the usage entropy, K at most) and how well the argmax
    prototype matches the simulator's true roles (purity, NMI)."""
    header = ["Variant", "K", "Effective prototypes", "Purity vs true roles (%)", "NMI vs true roles"]
    body = []
    reps = [r for r in table.rows if r.observe == observe and isinstance(r.metrics.get("roles"), Mapping)]
    seen: list[str] = []
    for r in reps:
        if r.variant in seen:
            continue
        seen.append(r.variant)
        rows = table.select(observe=observe, variant=r.variant)
        body.append([
            model_label(r), "--" if r.k is None else str(r.k),
            fmt_stat(table.stat(rows, "roles/effective_number")),
            fmt_stat(table.stat(rows, "roles/purity", 100.0)),
            fmt_stat(table.stat(rows, "roles/nmi"), 3),
        ])
    return md_table(header, body) if body else ""


# ----------------------------------------------------------------------------------------------
# targets (from the evaluation issue; checked on the held-out split, never tuned on it)


def _mean(table: ResultTable, observe: str, variant: str, metric: str, scale: float = 100.0) -> Stat | None:
    """Seed statistics of column ``metric`` of one variant and protocol."""
    return table.stat(table.select(observe=observe, variant=variant), metric, scale)


def _base_variant(table: ResultTable) -> str | None:
    for r in table.rows:
        if r.model == "mr-tgn" and r.ablation in (None, "full") and r.variant == "mr-tgn":
            return r.variant
    return None


def _seeds(stat: Stat) -> str:
    return f"mean over {stat.n} seed(s)"


def _threshold(metric: str, observe: str,
               at_least_pct: float) -> Callable[[ResultTable], tuple[bool | None, str]]:
    def check(table: ResultTable) -> tuple[bool | None, str]:
        base = _base_variant(table)
        stat = None if base is None else _mean(table, observe, base, metric)
        if stat is None:
            return None, "not evaluated"
        return stat.mean >= at_least_pct, f"{fmt_stat(stat, 2)} % ({_seeds(stat)})"

    return check


def _ta_with_pair_f1(ta_pct: float, f1: float) -> Callable[[ResultTable], tuple[bool | None, str]]:
    """TA alone has a high floor (every agent alone scores ~89 %), so the TA target holds only
    together with the same-team pair F1 (a fraction, as the issue states it)."""

    def check(table: ResultTable) -> tuple[bool | None, str]:
        base = _base_variant(table)
        ta = None if base is None else _mean(table, "full", base, "ta_accuracy")
        pair = None if base is None else _mean(table, "full", base, "ta_pair_f1", scale=1.0)
        if ta is None or pair is None:
            return None, "not evaluated" if ta is None else f"TA {fmt_stat(ta, 2)} %, pair F1 not evaluated"
        ref = table.reference("full")
        floor = metric_value(ref, ("every_agent_alone", "ta_accuracy")) if ref is not None else None
        floor_text = "" if floor is None else f"; every agent alone: TA {100 * floor:.2f} %"
        return (ta.mean >= ta_pct and pair.mean >= f1,
                f"TA {fmt_stat(ta, 2)} %, pair F1 {fmt_stat(pair, 3)} ({_seeds(ta)}){floor_text}")

    return check


def _ahead_of_tgn(table: ResultTable) -> tuple[bool | None, str]:
    """MR-TGN's IP ahead of TGN's in each protocol by more than the seed spread: MR-TGN's mean
    minus its sample standard deviation above TGN's mean plus its standard deviation. With one
    seed there is no spread: behind on the mean is missed, ahead is left open (not evaluated)."""
    base = _base_variant(table)
    parts, verdicts, compared = [], [], 0
    for observe in PROTOCOL_LABELS:
        ours = None if base is None else _mean(table, observe, base, "ip_accuracy")
        tgn = _mean(table, observe, "tgn", "ip_accuracy")
        if ours is None or tgn is None:
            parts.append(f"IP {observe}: not evaluated")
            verdicts.append(None)
            continue
        compared += 1
        text = f"IP {observe}: MR-TGN {fmt_stat(ours, 2)} vs TGN {fmt_stat(tgn, 2)}"
        if ours.std is None or tgn.std is None:  # behind on the mean is behind; ahead needs a spread
            behind = ours.mean <= tgn.mean
            parts.append(text + (" (behind)" if behind else " (one seed: no spread to clear)"))
            verdicts.append(False if behind else None)
            continue
        verdicts.append(ours.mean - ours.std > tgn.mean + tgn.std)
        parts.append(text)
    if not compared:
        return None, "not evaluated (needs mr-tgn and tgn)"
    verdict = False if False in verdicts else (True if all(v is True for v in verdicts) else None)
    return verdict, "; ".join(parts)


def _ablations_below(table: ResultTable) -> tuple[bool | None, str]:
    observe = "full" if any(r.observe == "full" for r in table.rows) else None
    if observe is None:
        return None, "not evaluated (needs the full protocol)"
    full_rows = [r for r in table.variants("ablations") if r.ablation == "full"]
    others = [r for r in table.variants("ablations") if r.ablation not in (None, "full")]
    if not full_rows or not others:
        return None, "not evaluated (needs ablations)"
    full = _mean(table, observe, full_rows[0].variant, "ip_accuracy")
    if full is None:
        return None, "not evaluated"
    parts, verdicts = [], []
    for r in others:
        stat = _mean(table, observe, r.variant, "ip_accuracy")
        if stat is None:
            continue
        verdicts.append(stat.mean < full.mean)
        parts.append(f"{ABLATION_LABELS.get(r.ablation or '', r.variant)} {stat.mean:.2f}")
    return all(verdicts), f"full {full.mean:.2f} vs " + ", ".join(parts)


TARGETS: tuple[Target, ...] = (
    Target("MR-TGN IP >= 93 % (full history)", _threshold("ip_accuracy", "full", 93.0)),
    Target("MR-TGN IP >= 92 % (observed from phase 2)", _threshold("ip_accuracy", "from-phase-2", 92.0)),
    Target("MR-TGN TA >= 97.5 % with same-team pair F1 >= 0.90 (full history)", _ta_with_pair_f1(97.5, 0.90)),
    Target("MR-TGN phase-3 IP >= 96 % (full history)",
           _threshold(phase_column("3", "ip_accuracy"), "full", 96.0)),
    Target("MR-TGN ahead of TGN on IP in both protocols, outside the seed spread "
           "(MR-TGN mean - sd > TGN mean + sd)", _ahead_of_tgn),
    Target("every ablation below the full model (IP, full history)", _ablations_below),
)
"""The targets table of the evaluation issue (test split of the default dataset, mean over the
seeds): IP, from-phase-2 IP, TA with pair F1, phase-3 IP, MR-TGN vs TGN, the ablations."""


def targets_section(table: ResultTable) -> str:
    lines = []
    for target in TARGETS:
        met, evidence = target.check(table)
        verdict = {True: "**met**", False: "**missed**", None: "not evaluated"}[met]
        lines.append(f"- {verdict}: {target.description}: {evidence}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# the document


@dataclass(frozen=True)
class ReportContext:
    """Provenance printed at the top of the report."""

    title: str
    command: str
    code_version: str
    date: str
    device: str
    epochs: Mapping[str, Sequence[int]]  # variant -> epochs actually trained, one per seed
    configured_epochs: int | None
    seeds: Sequence[int]
    data: str
    split: str
    plots: Sequence[tuple[str, str]] = ()  # (caption, path relative to the report)
    notes: Sequence[str] = field(default_factory=tuple)
    pending_jobs: int = 0


def _epochs_line(ctx: ReportContext) -> str:
    used = sorted({e for per_seed in ctx.epochs.values() for e in per_seed})
    if not used:
        return "no finished training run"
    if len(used) == 1:
        text = f"{used[0]} for every run"
    else:
        text = "; ".join(f"{v}: {', '.join(map(str, es))}" for v, es in ctx.epochs.items())
    configured = "" if ctx.configured_epochs is None else f" (configured {ctx.configured_epochs})"
    return f"{text}{configured}; the paper trains {PAPER_EPOCHS}"


def render_report(rows: Sequence[ResultRow], ctx: ReportContext) -> str:
    table = ResultTable(rows, ctx.split)
    observes = {r.observe for r in table.rows}
    out = [f"# {ctx.title}", ""]
    out += [md_table(["", ""], [
        ["Command", f"`{ctx.command}`"],
        ["Code version", f"`{ctx.code_version}`"],
        ["Date (UTC)", ctx.date],
        ["Device", ctx.device],
        ["Epochs actually trained", _epochs_line(ctx)],
        ["Seeds", ", ".join(map(str, ctx.seeds))],
        ["Data", ctx.data],
        ["Split scored", f"`{ctx.split}` ({SPLIT_ROLE.get(ctx.split, 'as the spec names it')})"],
    ]), ""]
    used = sorted({e for per_seed in ctx.epochs.values() for e in per_seed})
    if used and used[-1] < PAPER_EPOCHS:
        out += [f"**Reduced training: at most {used[-1]} epoch(s) per run instead of the paper's {PAPER_EPOCHS}"
                f"{' on CPU' if ctx.device.startswith('CPU') else ''}. The numbers below are what that budget "
                "gives; they are not converged results and are not comparable to the paper's one for one.**", ""]
    if ctx.pending_jobs:
        out += [f"**Incomplete study: {ctx.pending_jobs} job(s) not finished; the tables show the "
                "finished ones only.**", ""]
    for note in ctx.notes:
        out += [note, ""]
    out += ["Cells: mean ± sample standard deviation over seeds (a bare number: one seed; `[n/m seeds]`: "
            "only n of the m seeds had a value, e.g. a median where no agent got there); "
            "accuracies in percent; the paper's figure in parentheses where it reports one; `--`: not "
            "applicable (a model without a team head has no TA) or no value. "
            "NM aircraft are shown on their own and are included in Overall.", ""]
    out += ["## Targets", "", targets_section(table), ""]
    protocols = [(o, cols, paper) for o, cols, paper in (("full", PHASE_COLUMNS_FULL, PAPER_FULL_HISTORY),
                                                         ("from-phase-2", PHASE_COLUMNS_P2, PAPER_FROM_PHASE_2))
                 if o in observes]
    if table.variants("models"):
        out += ["TA is pairwise accuracy over all agent pairs, dominated by cross-team pairs: read it next to "
                "the same-team pair precision / recall / F1 (pairs truly on one team, pooled like TA), the ARI "
                "(mean over samples of the adjusted Rand index of the predicted partition) and the reference "
                "row *every agent alone*. Mission-only IP leaves out the agent-samples whose true intent is NM; "
                "IP w/o phase-1 SSS/EPS leaves out the phase-1 agent-samples whose true intent is SSS or EPS, "
                "which the simulator makes indistinguishable (a coin flip on them moves IP by points between "
                "seeds). "
                "Reference rows are label-only predictors on the same split and protocol (no model, the same "
                "for every seed).", ""]
        for observe, _, paper in protocols:
            out += [f"## Headline scores, {PROTOCOL_LABELS[observe]}", "", headline_table(table, observe, paper), ""]
    for observe, phases, paper in protocols:
        out += [f"## Phase-wise TA and IP accuracy, {PROTOCOL_LABELS[observe]}", "",
                phase_table(table, observe, phases, paper), ""]
    for observe, phases, _ in protocols:
        if any(r.metrics.get("ta") for r in table.select(observe=observe)):
            out += [f"## Same-team pair F1 by phase (%), {PROTOCOL_LABELS[observe]}", "",
                    "Pairs with both agents in the phase; phases 1-3 hold mission aircraft only.", "",
                    pair_f1_table(table, observe, phases), ""]
    primary = "full" if "full" in observes else next(iter(sorted(observes)), "full")
    where = PROTOCOL_LABELS.get(primary, primary)
    if table.variants("ablations"):
        out += [f"## Ablation ({where})", "", ablation_table(table, primary), ""]
    if table.variants("k_sweep"):
        out += [f"## Sensitivity to the number of role prototypes K ({where})", "",
                "The paper shows this as a figure only (no numbers); it selects K = 8. ECS / TTSS@3 in "
                "samples from each agent's first observed sample; medians over agents that get there.",
                "", k_table(table, primary), ""]
    roles = roles_table(table, primary)
    if roles:
        out += [f"## Latent roles ({where})", "",
                "The paper does not score its prototypes against true roles; these numbers say what the "
                "role memory actually learned (agents with a known simulator role only).", "", roles, ""]
    if table.variants("models"):
        out += [f"## Early prediction ({where})", "",
                "Agents whose intent is first correct (ECS) / first stably correct for 3 samples "
                "(TTSS@3) within 5, 10, 15, 20 samples of their first observed sample; `never` agents "
                f"are counted, not dropped. Paper counts are out of its {PAPER_ECS_AGENTS} agents.", "",
                "### ECS", "", early_table(table, primary, "ecs"), "",
                "### TTSS@3", "", early_table(table, primary, "ttss@3"), ""]
    if ctx.plots:
        out += ["## Figures", ""]
        for caption, path in ctx.plots:
            out += [f"### {caption}", "", f"![{caption}]({path})", ""]
    out += ["Every run's numbers: `results.csv` beside this report (one row per run, seed, split and "
            "protocol).", ""]
    return "\n".join(out)


def write_report(path: str | Path, rows: Sequence[ResultRow], ctx: ReportContext) -> Path:
    path = Path(path)
    atomic_write_text(path, render_report(rows, ctx))
    return path
