"""A study's confidence intervals: every variant's headline figures and the paired model
comparisons on each evaluation set, for REPORT.md and ``intervals.csv``.

The intervals themselves are :mod:`mrtgn.eval.intervals`'s (scenario bootstrap, every seed kept
in each draw, and the t-interval over seeds), computed from the ``per_scenario`` counts of each
evaluation's metrics.json. Comparisons: every model of the model tables against MR-TGN and every
ablation against the full model, written "MR-TGN − TGN" (the full model minus the other, so a
positive difference is the paper's claim), per protocol and evaluation set, on the seeds both
variants have. A difference is *decided* when its bootstrap interval excludes 0.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from mrtgn.eval import columns
from mrtgn.eval.intervals import (FIGURES, N_RESAMPLES, Interval, counts_array, difference_interval,
                                  figure_interval)
from mrtgn.eval.paper import ABLATION_LABELS, MODEL_LABELS
from mrtgn.eval.resulttable import ResultRow, display_name, md_table

BASE = "mr-tgn"
"""The variant every comparison is against (the full MR-TGN)."""

REPORT_FIGURES: tuple[str, ...] = ("ip_accuracy", "ta_accuracy", "ta_pair_f1", "1/ip_accuracy", "2/ip_accuracy",
                                   "3/ip_accuracy")
"""The figures with intervals, in table order (keys of :data:`mrtgn.eval.intervals.FIGURES`)."""

CSV_HEADER: tuple[str, ...] = ("eval_set", "observe", "kind", "variant", "minus", "figure", "estimate", "low",
                               "high", "seeds_low", "seeds_high", "decided", "scenarios", "seeds")


@dataclass(frozen=True)
class EvalSetRows:
    """The finished evaluations of one evaluation set: the report's split (``name`` = the split)
    or an extra evaluation set."""

    name: str
    rows: Sequence[ResultRow]


@dataclass(frozen=True)
class IntervalRow:
    """One interval: of ``variant``'s figure (``minus`` None) or of ``variant`` − ``minus``."""

    eval_set: str
    observe: str
    variant: str
    minus: str | None
    figure: str
    interval: Interval


def _per_seed(rows: Sequence[ResultRow], variant: str, observe: str) -> dict[int, list]:
    return {r.seed: r.metrics["per_scenario"] for r in rows
            if r.variant == variant and r.observe == observe and isinstance(r.metrics.get("per_scenario"), list)}


def variant_interval(rows: Sequence[ResultRow], variant: str, observe: str, figure: str) -> Interval | None:
    """The intervals of one variant's figure over its seeds; None without per-scenario counts."""
    per = _per_seed(rows, variant, observe)
    got = counts_array([per[s] for s in sorted(per)], FIGURES[figure])
    if got is None:
        return None
    out = figure_interval(got[1], FIGURES[figure])
    return out if out.low is not None else None


def paired_interval(rows: Sequence[ResultRow], variant: str, minus: str, observe: str, figure: str) -> Interval | None:
    """``variant`` − ``minus`` on the seeds both have, paired by seed and scenario; None without
    common seeds, per-scenario counts or the same scenarios."""
    a, b = _per_seed(rows, variant, observe), _per_seed(rows, minus, observe)
    seeds = sorted(set(a) & set(b))
    ca = counts_array([a[s] for s in seeds], FIGURES[figure])
    cb = counts_array([b[s] for s in seeds], FIGURES[figure])
    if ca is None or cb is None or ca[0] != cb[0]:
        return None
    out = difference_interval(ca[1], cb[1], FIGURES[figure])
    return out if out.low is not None else None


def _variants(rows: Sequence[ResultRow]) -> list[ResultRow]:
    seen: dict[str, ResultRow] = {}
    for r in rows:
        seen.setdefault(r.variant, r)
    return list(seen.values())


def comparisons(rows: Sequence[ResultRow]) -> list[tuple[str, str]]:
    """(MR-TGN, other) for every other variant of the model tables and every ablation, in
    first-seen order; none without MR-TGN."""
    reps = _variants(rows)
    if not any(r.variant == BASE for r in reps):
        return []
    return [(BASE, r.variant) for r in reps if r.variant != BASE
            and ("models" in r.tables or ("ablations" in r.tables and r.ablation not in (None, "full")))]


def label(rows: Sequence[ResultRow], variant: str) -> str:
    """A variant's name in the tables: the paper's model or ablation name, else the variant's."""
    rep = next(r for r in rows if r.variant == variant)
    if rep.ablation not in (None, "full") and "ablations" in rep.tables:
        return ABLATION_LABELS.get(rep.ablation or "", variant)
    return display_name(rep.model, rep.variant)


def compute(sets: Sequence[EvalSetRows], protocols: Sequence[str]) -> list[IntervalRow]:
    """Every variant's figure intervals and every comparison's, per set and protocol."""
    out = []
    for s in sets:
        for observe in protocols:
            for rep in _variants(s.rows):
                for figure in REPORT_FIGURES:
                    iv = variant_interval(s.rows, rep.variant, observe, figure)
                    if iv is not None:
                        out.append(IntervalRow(s.name, observe, rep.variant, None, figure, iv))
            for a, b in comparisons(s.rows):
                for figure in REPORT_FIGURES:
                    iv = paired_interval(s.rows, a, b, observe, figure)
                    if iv is not None:
                        out.append(IntervalRow(s.name, observe, a, b, figure, iv))
    return out


def _opt(v: float | None) -> str:
    return "" if v is None else repr(v)


def intervals_csv_text(found: Sequence[IntervalRow]) -> str:
    """``intervals.csv``: one row per interval, fractions (``repr``); ``kind`` figure or
    difference (``variant`` − ``minus``)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_HEADER)
    for r in found:
        iv = r.interval
        writer.writerow([r.eval_set, r.observe, "figure" if r.minus is None else "difference", r.variant,
                         r.minus or "", r.figure, repr(iv.estimate), _opt(iv.low), _opt(iv.high), _opt(iv.seeds_low),
                         _opt(iv.seeds_high), "" if r.minus is None else str(iv.decided).lower(), iv.scenarios,
                         iv.seeds])
    return buf.getvalue()


def _pp(v: float | None, sign: bool = False) -> str:
    return "--" if v is None else (f"{100 * v:+.1f}" if sign else f"{100 * v:.1f}")


def fmt_figure(iv: Interval | None) -> str:
    """``92.7 [90.1, 95.0]; seeds [91.2, 94.1]`` in percent (the seed interval only with two
    seeds or more)."""
    if iv is None:
        return "--"
    text = f"{_pp(iv.estimate)} [{_pp(iv.low)}, {_pp(iv.high)}]"
    return text if iv.seeds_low is None else text + f"; seeds [{_pp(iv.seeds_low)}, {_pp(iv.seeds_high)}]"


def fmt_difference(iv: Interval | None) -> str:
    """``+1.9 [-0.4, 4.1]`` in percentage points; bold and ``decided`` when the interval
    excludes 0."""
    if iv is None:
        return "--"
    text = f"{_pp(iv.estimate, sign=True)} [{_pp(iv.low)}, {_pp(iv.high)}]"
    return f"**{text}** decided" if iv.decided else text


def fmt_seed_difference(iv: Interval | None) -> str:
    if iv is None or iv.seeds_low is None:
        return "--"
    return f"[{_pp(iv.seeds_low)}, {_pp(iv.seeds_high)}]"


def _lookup(found: Sequence[IntervalRow]) -> Mapping[tuple[Any, ...], Interval]:
    return {(r.eval_set, r.observe, r.variant, r.minus, r.figure): r.interval for r in found}


def intervals_section(sets: Sequence[EvalSetRows], protocols: Sequence[str], found: Sequence[IntervalRow],
                      protocol_labels: Mapping[str, str]) -> str:
    """REPORT.md's interval section: per evaluation set and protocol, a table of each variant's
    figures and one of the comparisons; empty when nothing has per-scenario counts."""
    if not found:
        return ""
    at = _lookup(found)
    heads = [columns.column(f).label for f in REPORT_FIGURES]
    out = ["## Confidence intervals (95 %)", "",
           "Each figure: its mean over seeds, the 95 % scenario-bootstrap interval in brackets (the set's "
           f"scenarios resampled {N_RESAMPLES} times with every seed kept in each draw, each seed's figure pooled from "
           "the drawn scenarios' counts, then averaged over the seeds: how far the figure moves on other "
           "scenarios from the same distribution), then the t-interval over the seeds. Comparisons are "
           "paired: the two variants' runs of the same seeds on the same scenarios, one draw of scenarios for "
           "both; the difference of the seed-averaged figures in percentage points with its bootstrap "
           "interval, and beside it the t-interval over the seeds' differences. A difference is **decided** "
           "only when its bootstrap interval excludes 0. Every interval is in `intervals.csv`.", ""]
    claims = claims_section(sets, protocols, found, protocol_labels)
    if claims:
        out += [claims, ""]
    for s in sets:
        names = [r.variant for r in _variants(s.rows)]
        pairs = comparisons(s.rows)
        for observe in protocols:
            body = [[label(s.rows, v)] + [fmt_figure(at.get((s.name, observe, v, None, f))) for f in REPORT_FIGURES]
                    for v in names if any((s.name, observe, v, None, f) in at for f in REPORT_FIGURES)]
            if not body:
                continue
            n = next(iv.scenarios for (es, o, *_), iv in at.items() if es == s.name and o == observe)
            out += [f"### {s.name} ({n} scenarios), {protocol_labels.get(observe, observe)}", "",
                    md_table(["Model"] + heads, body), ""]
            diff = []
            for a, b in pairs:
                cells = [fmt_difference(at.get((s.name, observe, a, b, f))) for f in REPORT_FIGURES]
                if all(c == "--" for c in cells):
                    continue
                ip = at.get((s.name, observe, a, b, "ip_accuracy"))
                diff.append([f"{label(s.rows, a)} − {label(s.rows, b)}", cells[0], fmt_seed_difference(ip), *cells[1:]])
            if diff:
                short = [f"{columns.column(f).short} (pp)" for f in REPORT_FIGURES]
                out += [md_table(["Comparison", short[0], f"{short[0]}: t over seeds", *short[1:]], diff), ""]
    return "\n".join(out)


def verdict(iv: Interval) -> str:
    """A comparison's answer to the paper's claim (MR-TGN above the other): ``holds`` or
    ``reversed`` when the paired interval excludes 0, else ``not decided``."""
    if not iv.decided:
        return "not decided"
    return "holds" if iv.estimate > 0 else "reversed"


def claims_section(sets: Sequence[EvalSetRows], protocols: Sequence[str], found: Sequence[IntervalRow],
                   protocol_labels: Mapping[str, str]) -> str:
    """The paper's claims answered: one row per comparison (MR-TGN above each other model and
    each ablation), evaluation set and protocol, with the IP difference, its paired interval and
    :func:`verdict`; empty without a comparison."""
    at = _lookup(found)
    body = []
    for s in sets:
        for a, b in comparisons(s.rows):
            for observe in protocols:
                iv = at.get((s.name, observe, a, b, "ip_accuracy"))
                if iv is not None:
                    body.append([f"{label(s.rows, a)} > {label(s.rows, b)}", f"{s.name} ({iv.scenarios})",
                                 protocol_labels.get(observe, observe), str(iv.seeds),
                                 f"{_pp(iv.estimate, sign=True)} [{_pp(iv.low)}, {_pp(iv.high)}]",
                                 fmt_seed_difference(iv), verdict(iv)])
    if not body:
        return ""
    return "\n".join(["### The paper's claims", "",
                      "Each claim is that the full MR-TGN identifies intent better than the other model or "
                      "ablation. It **holds** when the paired 95 % bootstrap interval of the IP difference lies "
                      "above 0, is **reversed** when it lies below 0, and is **not decided** otherwise.", "",
                      md_table(["Claim", "set (scenarios)", "protocol", "seeds", "IP difference (pp)",
                                "t over seeds (pp)", "verdict"], body), ""])


def resolution_note(found: Sequence[IntervalRow], split: str, observe: str = "full") -> str:
    """The smallest IP difference the report's split separates: the half-width of the paired
    interval of MR-TGN − TGN there (else of the first comparison that has one); empty without one."""
    diffs = [r for r in found if r.eval_set == split and r.observe == observe and r.minus is not None
             and r.figure == "ip_accuracy"]
    if not diffs:
        return ""
    pick = next((r for r in diffs if r.minus == "tgn"), diffs[0])
    iv = pick.interval
    others = [r for r in found if r.eval_set != split and r.observe == observe and r.minus == pick.minus
              and r.variant == pick.variant and r.figure == "ip_accuracy"]
    text = (f"**What the `{split}` split can resolve:** on its {iv.scenarios} scenarios the paired 95 % interval "
            f"of {MODEL_LABELS.get(pick.variant, pick.variant)} − {MODEL_LABELS.get(pick.minus, pick.minus)} IP "
            f"({observe}, {iv.seeds} seed(s)) is "
            f"{_pp(iv.estimate, sign=True)} [{_pp(iv.low)}, {_pp(iv.high)}] pp, a half-width of "
            f"{100 * (iv.half_width or 0.0):.2f} pp: an IP difference smaller than about that is not decided on it.")
    for r in others:
        text += (f" On `{r.eval_set}` ({r.interval.scenarios} scenarios) the same interval's half-width is "
                 f"{100 * (r.interval.half_width or 0.0):.2f} pp.")
    return text
