"""A study's evaluation rows (:class:`ResultRow`), queried by variant and protocol
(:class:`ResultTable`), with the seed statistics and cell formats of REPORT.md."""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from mrtgn.eval import columns
from mrtgn.eval.paper import MODEL_LABELS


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


metric_value = columns.value_at
"""``metrics[path[0]][path[1]]...`` as a float; None where absent or null (see
:func:`mrtgn.eval.columns.value_at`)."""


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

    def stat(self, rows: Sequence[ResultRow], name: str, scale: float = 1.0) -> Stat | None:
        """Seed statistics of column ``name`` (:mod:`mrtgn.eval.columns`) over ``rows``, x ``scale``."""
        values = [columns.value(r.metrics, name) for r in rows]
        return seed_stat([None if v is None else v * scale for v in values], of=len(rows))

    def share_stat(self, rows: Sequence[ResultRow], name: str, of_name: str) -> Stat | None:
        """Seed statistics of column ``name`` as a percentage of column ``of_name`` (e.g. agents
        reaching ECS within 5 samples, of the agents scored), per seed first."""
        values = []
        for r in rows:
            v, total = columns.value(r.metrics, name), columns.value(r.metrics, of_name)
            values.append(None if v is None or not total else 100.0 * v / total)
        return seed_stat(values, of=len(rows))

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
    """A count (of agents): an integer when there is one seed or every seed agrees, else
    mean +- std; ``[n/of seeds]`` when some seeds had none."""
    if stat is not None and not stat.std and float(stat.mean).is_integer():
        return f"{stat.mean:.0f}" + (f" [{stat.n}/{stat.of} seeds]" if stat.n < stat.of else "")
    return fmt_stat(stat)


def fmt_share(count: Stat | None, share: Stat | None) -> str:
    """A count of agents with its percentage of the agents scored: ``169 (84.5 %)``, over seeds
    ``9.5 ± 2.1 (73.1 ± 16.3 %)``."""
    text = fmt_count(count)
    if count is None or share is None:
        return text
    if not share.std:  # every seed agrees: a bare percentage, like the count
        share = Stat(share.mean, None, share.n, share.of)
    return f"{text} ({fmt_stat(share)} %)"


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
