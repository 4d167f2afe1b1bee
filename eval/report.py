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

import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from mrtgn.eval.metrics import majority_keys
from mrtgn.io import atomic_write_text

# ----------------------------------------------------------------------------------------------
# the paper's figures (facts, in percent; None = not applicable, "--" in the paper)

MODEL_LABELS: dict[str, str] = {
    "gat": "GAT",
    "attn-lstm": "Attention-LSTM",
    "gnn-bilstm": "GNN+LSTM",
    "stgcn": "STGNN",
    "dysat": "DySAT",
    "tgn": "TGN",
    "mr-tgn": "MR-TGN",
}
"""Display names, as the paper's tables spell them."""

PhasePair = tuple[float | None, float | None]  # (TA, IP) in percent

PAPER_FULL_HISTORY: dict[str, dict[str, PhasePair]] = {
    "gat": {"1": (95.0, 70.1), "2": (89.2, 81.5), "3": (82.7, 85.6), "overall": (89.0, 79.1)},
    "attn-lstm": {"1": (None, 69.4), "2": (None, 85.3), "3": (None, 90.8), "overall": (None, 81.8)},
    "gnn-bilstm": {"1": (93.1, 70.8), "2": (90.8, 86.9), "3": (89.5, 91.7), "overall": (91.1, 83.1)},
    "stgcn": {"1": (94.8, 73.6), "2": (92.5, 88.4), "3": (91.8, 94.1), "overall": (93.0, 84.8)},
    "dysat": {"1": (91.7, 74.2), "2": (93.0, 90.6), "3": (93.5, 95.2), "overall": (92.8, 89.3)},
    "tgn": {"1": (95.2, 75.6), "2": (95.1, 92.8), "3": (95.5, 96.2), "overall": (95.3, 91.5)},
    "mr-tgn": {"1": (96.3, 78.9), "2": (96.8, 94.7), "3": (97.1, 97.4), "overall": (96.7, 92.7)},
}
"""Paper, table "Phase-wise TA and IP accuracy ... under the full-history observation setting"."""

PAPER_FROM_PHASE_2: dict[str, dict[str, PhasePair]] = {
    "gat": {"2": (84.1, 76.2), "3": (79.5, 82.8), "overall": (81.8, 79.5)},
    "attn-lstm": {"2": (None, 77.8), "3": (None, 83.9), "overall": (None, 80.8)},
    "gnn-bilstm": {"2": (86.2, 81.3), "3": (86.9, 88.1), "overall": (86.6, 84.7)},
    "stgcn": {"2": (87.4, 82.6), "3": (87.8, 88.9), "overall": (87.6, 85.8)},
    "dysat": {"2": (88.1, 84.4), "3": (90.2, 92.3), "overall": (89.2, 88.4)},
    "tgn": {"2": (90.8, 87.5), "3": (93.1, 94.0), "overall": (92.0, 90.8)},
    "mr-tgn": {"2": (93.5, 90.6), "3": (95.4, 93.1), "overall": (94.5, 91.4)},
}
"""Paper, table "Phase-wise TA and IP accuracy ... when observation begins from Phase 2"."""

PAPER_ABLATION: dict[str, tuple[float, float]] = {
    "full": (92.73, 0.37),
    "no-role-memory": (90.72, 0.51),
    "no-node-memory": (82.36, 0.83),
    "no-attention": (87.91, 0.64),
    "no-team-head": (89.43, 0.56),
}
"""Paper, table "Ablation study results": intent accuracy (%) mean +- std."""

ABLATION_LABELS: dict[str, str] = {
    "full": "MR-TGN (Full)",
    "no-role-memory": "w/o Global Role Memory",
    "no-node-memory": "w/o Node Memory",
    "no-attention": "w/o Attention",
    "no-team-head": "w/o Team Assignment Head",
}

PAPER_ECS_COUNTS: dict[str, dict[str, int]] = {
    "mr-tgn": {"within_5": 8, "within_10": 11, "within_15": 12, "within_20": 13},
    "tgn": {"within_5": 6, "within_10": 9},
    "gat": {"within_5": 0},
}
"""Paper, text on the cumulative-ECS figure: agents (of 13) whose intent is first correct within
5 / 10 / 15 / 20 samples. The paper gives no other counts."""

PAPER_ECS_AGENTS = 13
PAPER_K = 8
"""The paper selects K = 8 from its sensitivity figure (no table of numbers)."""

PAPER_EPOCHS = 100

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
# results


@dataclass(frozen=True)
class ResultRow:
    """One evaluation job's metrics: a variant (model / ablation / K), a seed, split, protocol."""

    variant: str
    model: str
    seed: int
    split: str
    observe: str
    metrics: Mapping[str, Any]
    tables: frozenset[str] = frozenset({"models"})
    ablation: str | None = None
    k: int | None = None


def metric_value(metrics: Mapping[str, Any], path: Sequence[str]) -> float | None:
    """``metrics[path[0]][path[1]]...``; None where a key is absent or the value is null."""
    node: Any = metrics
    for key in path:
        if not isinstance(node, Mapping) or key not in node:
            return None
        node = node[key]
    if node is None or isinstance(node, bool):
        return None
    value = float(node)
    return None if math.isnan(value) else value


def phase_path(phase: str, metric: str) -> tuple[str, ...]:
    """Where a phase-wise metric lives in metrics.json ("overall" = the top-level figure)."""
    return (metric,) if phase == "overall" else ("by_phase", phase, metric)


@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation over seeds (``std`` None with one value); ``n`` seeds
    had a value out of ``of`` (a median is undefined for a seed where no agent gets there)."""

    mean: float
    std: float | None
    n: int
    of: int


def seed_stat(values: Sequence[float | None], of: int | None = None) -> Stat | None:
    present = [v for v in values if v is not None]
    if not present:
        return None
    std = statistics.stdev(present) if len(present) > 1 else None
    return Stat(statistics.fmean(present), std, len(present), len(values) if of is None else of)


class ResultTable:
    """The rows of one split, queried by variant and protocol."""

    def __init__(self, rows: Sequence[ResultRow], split: str):
        self.split = split
        self.rows = [r for r in rows if r.split == split]

    def select(self, *, observe: str, variant: str | None = None) -> list[ResultRow]:
        """The rows of one protocol (and one variant), by seed."""
        out = [r for r in self.rows if r.observe == observe and variant in (None, r.variant)]
        return sorted(out, key=lambda r: r.seed)

    def stat(self, rows: Sequence[ResultRow], path: Sequence[str], scale: float = 1.0) -> Stat | None:
        values = [metric_value(r.metrics, path) for r in rows]
        return seed_stat([None if v is None else v * scale for v in values], of=len(rows))

    def reference(self, observe: str) -> Mapping[str, Any] | None:
        """The label-only reference scores of one protocol (``metrics.json`` ``reference``; the
        same for every run evaluated on this split and protocol): those of the first row."""
        for r in self.select(observe=observe):
            ref = r.metrics.get("reference")
            if isinstance(ref, Mapping):
                return ref
        return None

    def variants(self, table: str) -> list[ResultRow]:
        """One representative row per variant used by ``table``, in first-seen order."""
        seen: dict[str, ResultRow] = {}
        for r in self.rows:
            if table in r.tables and r.variant not in seen:
                seen[r.variant] = r
        return list(seen.values())


# ----------------------------------------------------------------------------------------------
# formatting


def fmt_stat(stat: Stat | None, digits: int = 1) -> str:
    """``mean ± std``; a bare mean for one value; ``[n/of seeds]`` when some seeds had none."""
    if stat is None:
        return "--"
    text = f"{stat.mean:.{digits}f}" if stat.std is None else f"{stat.mean:.{digits}f} ± {stat.std:.{digits}f}"
    if stat.n < stat.of:
        text += f" [{stat.n}/{stat.of} seeds]"
    return text


def fmt_count(stat: Stat | None) -> str:
    """A count that is a property of the data (agents scored): the bare number when every seed
    agrees (the usual case), else mean +- std."""
    if stat is not None and not stat.std:
        return f"{stat.mean:.0f}"
    return fmt_stat(stat)


def fmt_paper(value: float | None) -> str:
    return "" if value is None else f" ({value:.1f})"


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def display_name(model: str, variant: str) -> str:
    """The paper's name for a plain model (``gnn-bilstm`` -> ``GNN+LSTM``); a modified variant
    (ablation, K) keeps its variant name."""
    return MODEL_LABELS.get(model, model) if variant == model else variant


def model_label(row: ResultRow) -> str:
    return display_name(row.model, row.variant)


# ----------------------------------------------------------------------------------------------
# tables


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


HEADLINE_COLUMNS: tuple[tuple[str, tuple[str, ...], float, int], ...] = (
    ("TA (%)", ("ta_accuracy",), 100.0, 1),
    ("Pair precision (%)", ("ta", "precision"), 100.0, 1),
    ("Pair recall (%)", ("ta", "recall"), 100.0, 1),
    ("Pair F1 (%)", ("ta", "f1"), 100.0, 1),
    ("ARI", ("ta", "ari"), 1.0, 3),
    ("IP (%)", ("ip_accuracy",), 100.0, 1),
    ("Mission-only IP (%)", ("ip_mission_accuracy",), 100.0, 1),
    ("IP w/o phase-1 SSS/EPS (%)", ("ip_unambiguous_accuracy",), 100.0, 1),
    ("IP macro-F1 (%)", ("ip_macro_f1",), 100.0, 1),
)
"""(header, path into metrics.json, scale, digits) of the headline table."""


def _reference_headline(ref: Mapping[str, Any]) -> list[list[str]]:
    """The headline table's reference rows, cells in :data:`HEADLINE_COLUMNS` order."""
    alone = ref.get("every_agent_alone") or {}
    ta_cells = {"TA (%)": alone.get("ta_accuracy"), "Pair precision (%)": alone.get("ta_pair_precision"),
                "Pair recall (%)": alone.get("ta_pair_recall"), "Pair F1 (%)": alone.get("ta_pair_f1"),
                "ARI": alone.get("ta_ari")}
    rows = [[REFERENCE_ALONE] + [fmt_value(ta_cells.get(h), scale, d) if h in ta_cells else "--"
                                 for h, _, scale, d in HEADLINE_COLUMNS]]
    for key in majority_keys(dict(ref)):
        r = ref.get(key) or {}
        ip_cells = {"IP (%)": r.get("ip_accuracy"), "Mission-only IP (%)": r.get("ip_mission_accuracy"),
                    "IP w/o phase-1 SSS/EPS (%)": r.get("ip_unambiguous_accuracy")}
        rows.append([majority_label(ref, key)] + [fmt_value(ip_cells.get(h), scale, d) if h in ip_cells else "--"
                                                  for h, _, scale, d in HEADLINE_COLUMNS])
    return rows


def headline_table(table: ResultTable, observe: str, paper: Mapping[str, Mapping[str, PhasePair]]) -> str:
    """Overall scores of every model under one protocol, with the honest companions of TA (same-
    team pair precision / recall / F1, ARI) and of IP (mission-only IP), then the reference rows."""
    header = ["Model"] + [h for h, _, _, _ in HEADLINE_COLUMNS]
    body = []
    for rep in table.variants("models"):
        rows = table.select(observe=observe, variant=rep.variant)
        ta_ref, ip_ref = (paper.get(rep.model, {}) if rep.variant == rep.model else {}).get("overall", (None, None))
        cells = [model_label(rep)]
        for h, path, scale, digits in HEADLINE_COLUMNS:
            cell = fmt_stat(table.stat(rows, path, scale), digits)
            cells.append(cell + fmt_paper({"TA (%)": ta_ref, "IP (%)": ip_ref}.get(h)))
        body.append(cells)
    ref = table.reference(observe)
    if ref is not None:
        body += _reference_headline(ref)
    return md_table(header, body)


def phase_table(table: ResultTable, observe: str, columns: Sequence[tuple[str, str]],
                paper: Mapping[str, Mapping[str, PhasePair]]) -> str:
    header = ["Model"] + [f"{label} {m}" for _, label in columns for m in ("TA", "IP")]
    body = []
    for rep in table.variants("models"):
        rows = table.select(observe=observe, variant=rep.variant)
        ref = paper.get(rep.model, {}) if rep.variant == rep.model else {}
        cells = [model_label(rep)]
        for phase, _ in columns:
            ta_ref, ip_ref = ref.get(phase, (None, None))
            for metric, p in (("ta_accuracy", ta_ref), ("ip_accuracy", ip_ref)):
                cells.append(fmt_stat(table.stat(rows, phase_path(phase, metric), 100.0)) + fmt_paper(p))
        body.append(cells)
    ref = table.reference(observe)
    if ref is not None:
        body.append([REFERENCE_ALONE] + [cell for phase, _ in columns for cell in (
            fmt_value(metric_value(ref, ("every_agent_alone", *phase_path(phase, "ta_accuracy")))), "--")])
        for key in majority_keys(dict(ref)):
            body.append([majority_label(ref, key)] + [cell for phase, _ in columns for cell in (
                "--", fmt_value(metric_value(ref, (key, *phase_path(phase, "ip_accuracy")))))])
    return md_table(header, body)


def pair_f1_table(table: ResultTable, observe: str, columns: Sequence[tuple[str, str]]) -> str:
    """Same-team pair F1 (%) per phase (pairs with both agents in the phase) and overall. NM has
    no same-team pairs, so no column."""
    columns = [(p, label) for p, label in columns if p != "NM"]
    header = ["Model"] + [label for _, label in columns]

    def path(phase: str) -> tuple[str, ...]:
        return ("ta", "f1") if phase == "overall" else ("by_phase", phase, "ta_pair_f1")

    body = []
    for rep in table.variants("models"):
        rows = table.select(observe=observe, variant=rep.variant)
        body.append([model_label(rep)] + [fmt_stat(table.stat(rows, path(p), 100.0)) for p, _ in columns])
    ref = table.reference(observe)
    if ref is not None:
        alone = ref.get("every_agent_alone") or {}
        body.append([REFERENCE_ALONE] + [fmt_value(alone.get("ta_pair_f1") if p == "overall" else
                                                   metric_value(alone, ("by_phase", p, "ta_pair_f1")))
                                         for p, _ in columns])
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
            fmt_stat(table.stat(rows, ("ip_accuracy",), 100.0), 2),
            "--" if ref is None else f"{ref[0]:.2f} ± {ref[1]:.2f}",
            fmt_stat(table.stat(rows, ("ta_accuracy",), 100.0), 2),
            fmt_stat(table.stat(rows, ("ip_macro_f1",), 100.0), 2),
            fmt_stat(table.stat(rows, ("ta", "f1"), 100.0), 2),
            fmt_stat(table.stat(rows, ("ip_mission_accuracy",), 100.0), 2),
            fmt_stat(table.stat(rows, ("ip_unambiguous_accuracy",), 100.0), 2),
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
            fmt_stat(table.stat(rows, ("ip_accuracy",), 100.0)),
            fmt_stat(table.stat(rows, ("ta_accuracy",), 100.0)),
            fmt_stat(table.stat(rows, ("early", "ecs", "median"))),
            fmt_stat(table.stat(rows, ("early", "ttss@3", "median"))),
            fmt_stat(table.stat(rows, ("early", "ecs", "within_5"))),
            fmt_stat(table.stat(rows, ("early", "ttss@3", "within_5"))),
            fmt_stat(table.stat(rows, ("early", "ecs", "never"))),
            fmt_stat(table.stat(rows, ("early", "ttss@3", "never"))),
            fmt_count(table.stat(rows, ("early", "ecs", "agents"))),
        ])
    return md_table(header, body)


def early_table(table: ResultTable, observe: str, metric: str) -> str:
    header = ["Model", "within 5", "within 10", "within 15", "within 20", "median", "never", "agents"]
    body = []
    for rep in table.variants("models"):
        rows = table.select(observe=observe, variant=rep.variant)
        ref = PAPER_ECS_COUNTS.get(rep.model, {}) if metric == "ecs" and rep.variant == rep.model else {}
        cells = [model_label(rep)]
        for col in EARLY_COLUMNS:
            stat = table.stat(rows, ("early", metric, col))
            cell = fmt_count(stat) if col == "agents" else fmt_stat(stat)
            if col in ref:
                cell += f" ({ref[col]}/{PAPER_ECS_AGENTS})"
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
            fmt_stat(table.stat(rows, ("roles", "effective_number"))),
            fmt_stat(table.stat(rows, ("roles", "purity"), 100.0)),
            fmt_stat(table.stat(rows, ("roles", "nmi")), 3),
        ])
    return md_table(header, body) if body else ""


# ----------------------------------------------------------------------------------------------
# targets (from the evaluation issue; checked on the held-out split, never tuned on it)


def _mean(table: ResultTable, observe: str, variant: str, metric: str | Sequence[str],
          scale: float = 100.0) -> Stat | None:
    path = (metric,) if isinstance(metric, str) else tuple(metric)
    return table.stat(table.select(observe=observe, variant=variant), path, scale)


def _base_variant(table: ResultTable) -> str | None:
    for r in table.rows:
        if r.model == "mr-tgn" and r.ablation in (None, "full") and r.variant == "mr-tgn":
            return r.variant
    return None


def _seeds(stat: Stat) -> str:
    return f"mean over {stat.n} seed(s)"


def _threshold(metric: str | Sequence[str], observe: str,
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
        pair = None if base is None else _mean(table, "full", base, ("ta", "f1"), scale=1.0)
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
           _threshold(phase_path("3", "ip_accuracy"), "full", 96.0)),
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
        ["Split scored", f"`{ctx.split}` (held out; nothing was tuned on it)"],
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
    for observe, columns, paper in protocols:
        out += [f"## Phase-wise TA and IP accuracy, {PROTOCOL_LABELS[observe]}", "",
                phase_table(table, observe, columns, paper), ""]
    for observe, columns, _ in protocols:
        if any(r.metrics.get("ta") for r in table.select(observe=observe)):
            out += [f"## Same-team pair F1 by phase (%), {PROTOCOL_LABELS[observe]}", "",
                    "Pairs with both agents in the phase; phases 1-3 hold mission aircraft only.", "",
                    pair_f1_table(table, observe, columns), ""]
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
