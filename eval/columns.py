"""The results schema: the layout of ``metrics.json`` and the one registry of its columns.

``metrics.json`` holds each figure once, nested by concern (version 5)::

    {"metrics_version": 5,
     "ta": {"accuracy", "precision", "recall", "f1", "ari", "exact_match", "pairs", "samples", ...} | null,
     "ip": {"accuracy", "macro_f1", "f1": {intent: F1}, "scored", "confusion", "confusion_labels"},
     "ip_mission": {...}, "ip_unambiguous": {...},
     "by_phase": {"1": {"ta_accuracy", "ip_accuracy", "ta_pair_f1", ...}, ...},
     "early": {"ecs": {"within_5", ..., "agents"}, "ttss@3": {...}, ...},
     "per_scenario": [{"scenario_id", "ip_correct", "ip_total", "ta_correct", "ta_total",
                       "pair_tp", "pair_fp", "pair_fn",
                       "by_phase": {"1": {"ip_correct", "ip_total"}, ...}}, ...],
     "reference", "roles", "counts", "accuracy_by_observed_index", run / data provenance}

A :class:`Column` names one figure (the ``results.csv`` header, e.g. ``ta_pair_f1`` or
``1/ip_accuracy``), says where it lives in ``metrics.json``, how it is formatted and how a table
labels it. Evaluate's comparison table (:data:`COMPARISON`), REPORT.md (:data:`HEADLINE` and the
report's tables) and a study's ``results.csv`` (:data:`RESULTS_CSV`) all read through it.
Versions <= 3 stored the headline scores twice (``ta_pair_f1`` beside ``ta.f1``):
:func:`upgrade_metrics` reads them into this layout.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from mrtgn.errors import MrtgnError

METRICS_VERSION = 5
"""Bumped when metrics.json gains or changes scores or layout (2: same-team pair precision /
recall / F1, ARI, mission-only IP and the reference rows; 3: unambiguous IP; 4: each figure once,
nested by concern, plus ``per_scenario`` counts; 5: the phase-wise IP counts in ``per_scenario``,
for the phase IP intervals of :mod:`mrtgn.eval.intervals`); a study re-runs its evaluations (never its
trainings) when it changes, so every REPORT.md row has the new scores."""

KINDS = ("percent", "fraction", "count", "number")
"""percent: a fraction in [0, 1] shown x 100; fraction: shown as is (ARI, NMI); count: an integer
(agents); number: any other value (a median in samples, an effective number)."""

PHASES = ("1", "2", "3", "NM")
EARLY = ("ecs", "ttss@3")
EARLY_FIELDS = ("within_5", "within_10", "within_15", "within_20", "median", "never", "agents")


@dataclass(frozen=True)
class Column:
    """One figure: ``name`` (results.csv header and metric name), ``path`` into metrics.json,
    ``kind`` (:data:`KINDS`), ``label`` (REPORT.md header) and ``short`` (compact table header)."""

    name: str
    path: tuple[str, ...]
    kind: str
    label: str
    short: str

    @property
    def scale(self) -> float:
        """100 for a percentage, else 1."""
        return 100.0 if self.kind == "percent" else 1.0


def _phase_columns() -> list[Column]:
    out = []
    for p in PHASES:
        for metric, what in (("ta_accuracy", "TA"), ("ip_accuracy", "IP"), ("ta_pair_f1", "pair F1")):
            label = f"Phase {p} {what} (%)" if p != "NM" else f"NM {what} (%)"
            out.append(Column(f"{p}/{metric}", ("by_phase", p, metric), "percent", label, f"{what} p{p}"))
    return out


def _early_columns() -> list[Column]:
    out = []
    for e in EARLY:
        upper = e.upper()
        for c in EARLY_FIELDS:
            kind = "number" if c == "median" else "count"
            short = {"median": f"{upper} median", "never": f"{upper} never", "agents": "agents"}.get(
                c, f"{upper}<{c.removeprefix('within_')}")
            label = {"median": f"{upper} median", "never": f"{upper} never", "agents": "agents"}.get(
                c, f"{upper} within {c.removeprefix('within_')}")
            out.append(Column(f"{e}/{c}", ("early", e, c), kind, label, short))
    return out


_COLUMNS: tuple[Column, ...] = (
    Column("ta_accuracy", ("ta", "accuracy"), "percent", "TA (%)", "TA"),
    Column("ip_accuracy", ("ip", "accuracy"), "percent", "IP (%)", "IP"),
    Column("ip_macro_f1", ("ip", "macro_f1"), "percent", "IP macro-F1 (%)", "IP F1"),
    Column("ta_pair_precision", ("ta", "precision"), "percent", "Pair precision (%)", "pair precision"),
    Column("ta_pair_recall", ("ta", "recall"), "percent", "Pair recall (%)", "pair recall"),
    Column("ta_pair_f1", ("ta", "f1"), "percent", "Pair F1 (%)", "pair F1"),
    Column("ta_ari", ("ta", "ari"), "fraction", "ARI", "ARI"),
    Column("ip_mission_accuracy", ("ip_mission", "accuracy"), "percent", "Mission-only IP (%)", "IP mission"),
    Column("ip_unambiguous_accuracy", ("ip_unambiguous", "accuracy"), "percent", "IP w/o phase-1 SSS/EPS (%)",
           "IP unamb."),
    *_phase_columns(),
    *_early_columns(),
    Column("ip_mission_macro_f1", ("ip_mission", "macro_f1"), "percent", "Mission-only IP macro-F1 (%)",
           "IP mission F1"),
    Column("ta_exact_match", ("ta", "exact_match"), "percent", "Exact partition match (%)", "exact match"),
    Column("roles/effective_number", ("roles", "effective_number"), "number", "Effective prototypes", "eff. K"),
    Column("roles/purity", ("roles", "purity"), "percent", "Purity vs true roles (%)", "purity"),
    Column("roles/nmi", ("roles", "nmi"), "fraction", "NMI vs true roles", "NMI"),
)

COLUMNS: dict[str, Column] = {c.name: c for c in _COLUMNS}
"""Every registered column by name."""

ALIASES: dict[str, str] = {}
"""Old results.csv header -> today's column name, for every renamed column (none so far: every
results.csv header of metrics versions <= 3 is still a column name)."""

RESULTS_CSV: tuple[str, ...] = (
    "ta_accuracy", "ip_accuracy", "ip_macro_f1", "ta_pair_precision", "ta_pair_recall", "ta_pair_f1", "ta_ari",
    "ip_mission_accuracy", "ip_unambiguous_accuracy",
    *(f"{p}/{m}" for p in PHASES for m in ("ta_accuracy", "ip_accuracy", "ta_pair_f1")),
    *(f"{e}/{c}" for e in EARLY for c in EARLY_FIELDS),
)
"""The metric columns of a study's ``results.csv``, in order (after the job's own columns)."""

RESULTS_CSV_KEYS: tuple[str, ...] = ("variant", "model", "ablation", "k", "seed", "split", "observe")
"""The columns of ``results.csv`` that say which evaluation a row is (before the metrics)."""

COMPARISON: tuple[str, ...] = (
    "ta_accuracy", "ip_accuracy", "ip_macro_f1", "ip_mission_accuracy", "ip_unambiguous_accuracy", "ta_pair_f1",
    "ta_ari", *(f"{p}/ta_accuracy" for p in ("1", "2", "3")), *(f"{p}/ip_accuracy" for p in PHASES),
    *(f"ecs/within_{t}" for t in (5, 10, 15, 20)), "ecs/never",
    *(f"ttss@3/within_{t}" for t in (5, 10, 20)), "ttss@3/never", "ecs/agents",
)
"""The columns of ``mrtgn evaluate``'s comparison table (headers: each column's ``short``)."""

HEADLINE: tuple[str, ...] = (
    "ta_accuracy", "ta_pair_precision", "ta_pair_recall", "ta_pair_f1", "ta_ari", "ip_accuracy",
    "ip_mission_accuracy", "ip_unambiguous_accuracy", "ip_macro_f1",
)
"""The columns of REPORT.md's headline table (headers: each column's ``label``)."""


def current_name(name: str) -> str:
    """Today's column name for a results.csv header, old or new (a renamed column through
    :data:`ALIASES`); a header that is no column is an error naming it."""
    name = ALIASES.get(name, name)
    if name not in COLUMNS:
        raise MrtgnError(f"unknown results column {name!r}", field=name)
    return name


def column(name: str) -> Column:
    """The column of ``name`` (today's name or an alias)."""
    return COLUMNS[current_name(name)]


def lookup(metrics: Mapping[str, Any] | None, name: str) -> Any:
    """The raw value of column ``name`` in a metrics.json dict; None where a key is absent or null."""
    node: Any = metrics
    for key in column(name).path:
        if not isinstance(node, Mapping) or node.get(key) is None:
            return None
        node = node[key]
    return node


def value_at(metrics: Mapping[str, Any] | None, path: Sequence[str]) -> float | None:
    """``metrics[path[0]][path[1]]...`` as a float; None where a key is absent, the value null,
    a bool or NaN."""
    node: Any = metrics
    for key in path:
        if not isinstance(node, Mapping) or key not in node:
            return None
        node = node[key]
    if node is None or isinstance(node, bool):
        return None
    out = float(node)
    return None if math.isnan(out) else out


def value(metrics: Mapping[str, Any] | None, name: str) -> float | None:
    """Column ``name`` of a metrics.json dict as a float (see :func:`value_at`)."""
    return value_at(metrics, column(name).path)


def phase_column(phase: str, metric: str) -> str:
    """The column of a phase-wise metric (``ta_accuracy``, ``ip_accuracy``, ``ta_pair_f1``):
    ``<phase>/<metric>``, or the overall figure for ``overall``."""
    return metric if phase == "overall" else f"{phase}/{metric}"


# --- results.csv ---------------------------------------------------------------------------------


def results_csv_header() -> list[str]:
    return [*RESULTS_CSV_KEYS, *RESULTS_CSV]


def results_csv_cells(metrics: Mapping[str, Any]) -> list[str]:
    """The metric cells of one results.csv row: ``repr`` of the float, empty where no value."""
    return ["" if v is None else repr(v) for v in (value(metrics, name) for name in RESULTS_CSV)]


# --- the old layout ------------------------------------------------------------------------------


FLAT_TO_NESTED: dict[str, tuple[str, str]] = {
    "ta_accuracy": ("ta", "accuracy"),
    "ta_pair_precision": ("ta", "precision"),
    "ta_pair_recall": ("ta", "recall"),
    "ta_pair_f1": ("ta", "f1"),
    "ta_ari": ("ta", "ari"),
    "ta_exact_match": ("ta", "exact_match"),
    "ip_accuracy": ("ip", "accuracy"),
    "ip_macro_f1": ("ip", "macro_f1"),
    "confusion": ("ip", "confusion"),
    "confusion_labels": ("ip", "confusion_labels"),
    "ip_mission_accuracy": ("ip_mission", "accuracy"),
    "ip_mission_macro_f1": ("ip_mission", "macro_f1"),
    "ip_unambiguous_accuracy": ("ip_unambiguous", "accuracy"),
}
"""The flat keys of metrics.json versions <= 3 (and of the flat ``reference`` entries) and where
each figure lives now."""


def nest_flat(flat: Mapping[str, Any]) -> dict:
    """A dict with flat keys (:data:`FLAT_TO_NESTED`) in the nested layout; a nested figure that
    is already there wins over its flat copy, other keys are kept as they are. A concern whose
    every flat figure is null (e.g. TA without a team head) is null."""
    out: dict = {k: v for k, v in flat.items() if k not in FLAT_TO_NESTED}
    groups: dict[str, dict] = {}
    for key, (group, sub) in FLAT_TO_NESTED.items():
        if key in flat:
            groups.setdefault(group, {})[sub] = flat[key]
    for group, figures in groups.items():
        have = out.get(group)
        if isinstance(have, Mapping):
            out[group] = {**figures, **have}
        elif group not in out and any(v is not None for v in figures.values()):
            out[group] = figures
        elif group not in out:
            out[group] = None
    return out


def upgrade_metrics(m: Mapping[str, Any]) -> dict:
    """A metrics.json dict of any version in the version-4 layout (a copy; the figures are the
    stored ones, none recomputed). Versions <= 3 (or none stored) held the headline scores both
    flat and nested and the confusion matrix at the top: each now lives once, under its concern,
    and ``counts`` drops its copies of ``ta.samples`` / ``ta.pairs``. ``upgraded_from`` records
    the stored version."""
    version = m.get("metrics_version")
    if isinstance(version, int) and version >= 4:
        return dict(m)
    out = nest_flat(m)
    if isinstance(out.get("counts"), Mapping):
        out["counts"] = {k: v for k, v in out["counts"].items() if k not in ("eligible_samples", "pairs")}
    out["metrics_version"] = METRICS_VERSION
    out["upgraded_from"] = version
    return out


def read_metrics(path: str | Path) -> dict:
    """A metrics.json file in today's layout (:func:`upgrade_metrics`)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise MrtgnError(f"not a readable metrics.json ({err.__class__.__name__})", path=path) from None
    if not isinstance(data, dict):
        raise MrtgnError("not a metrics.json: expected a JSON object", path=path)
    return upgrade_metrics(data)


def reference_metrics(entry: Mapping[str, Any] | None) -> dict:
    """One ``reference`` predictor of metrics.json (flat keys such as ``ta_accuracy``) shaped
    like a metrics.json, so that the registry's columns read it."""
    return nest_flat(entry or {})
