"""The consolidation guard: two studies' results.csv must agree exactly.

    python docs/results/consolidation/compare_results.py OLD/results.csv NEW/results.csv \
        [--runs OLD_STUDY NEW_STUDY]

Rows are matched on their key columns (variant, model, ablation, k, seed, split, observe, and
eval_set where both files have it). Every metric column that exists in both files, after mapping
old column names through the column registry's aliases (``mrtgn.eval.columns``), must hold the
same value in every row: the same float (formatting may differ), or both empty. Columns only one
side has are listed, not compared. With ``--runs``, every ``runs/**/checkpoints/*.pt`` of the two
study folders is also compared tensor by tensor (``model_state``), so the weights are checked too.
Exit 0 when everything compared is equal, 1 otherwise; the report goes to stdout.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

KEYS = ("variant", "model", "ablation", "k", "seed", "split", "observe", "eval_set")


def _aliases() -> dict[str, str]:
    """Old results.csv column name -> today's, from the column registry (empty when it has none)."""
    try:
        from mrtgn.eval import columns
    except ImportError:
        return {}
    return dict(columns.ALIASES)


def _read(path: Path, aliases: dict[str, str]) -> tuple[list[str], dict[tuple, dict[str, str]]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        header = [aliases.get(c, c) for c in reader.fieldnames or []]
        rows = [{aliases.get(k, k): v for k, v in row.items()} for row in reader]
    return header, {tuple(r.get(k, "") for k in KEYS if k in header): r for r in rows}


def _value(text: str) -> float | None:
    return None if text in ("", "nan", "None") else float(text)


def compare_csv(old: Path, new: Path) -> tuple[bool, list[str]]:
    aliases = _aliases()
    old_header, old_rows = _read(old, aliases)
    new_header, new_rows = _read(new, aliases)
    keys = [k for k in KEYS if k in old_header and k in new_header]
    shared = [c for c in old_header if c in new_header and c not in KEYS]
    lines = [f"rows: {len(old_rows)} old, {len(new_rows)} new; compared columns: {len(shared)}"]
    only_old = [c for c in old_header if c not in new_header and c not in KEYS]
    only_new = [c for c in new_header if c not in old_header and c not in KEYS]
    if only_old:
        lines.append(f"only in old (not compared): {', '.join(only_old)}")
    if only_new:
        lines.append(f"only in new (not compared): {', '.join(only_new)}")
    ok = True
    old_by = {tuple(r.get(k, "") for k in keys): r for r in old_rows.values()}
    new_by = {tuple(r.get(k, "") for k in keys): r for r in new_rows.values()}
    if set(old_by) != set(new_by):
        ok = False
        lines.append(f"row keys differ: old only {sorted(set(old_by) - set(new_by))}, "
                     f"new only {sorted(set(new_by) - set(old_by))}")
    cells = diffs = 0
    for key in sorted(set(old_by) & set(new_by)):
        for col in shared:
            cells += 1
            a, b = _value(old_by[key][col]), _value(new_by[key][col])
            if a != b:
                diffs += 1
                ok = False
                lines.append(f"DIFF {dict(zip(keys, key))} {col}: {a!r} != {b!r}")
    lines.append(f"cells compared: {cells}, different: {diffs}")
    return ok, lines


def compare_runs(old_study: Path, new_study: Path) -> tuple[bool, list[str]]:
    import torch

    ok, lines = True, []
    old_ckpts = sorted(p.relative_to(old_study) for p in old_study.glob("runs/**/checkpoints/*.pt"))
    new_ckpts = {p.relative_to(new_study) for p in new_study.glob("runs/**/checkpoints/*.pt")}
    for rel in old_ckpts:
        if rel not in new_ckpts:
            ok = False
            lines.append(f"MISSING {rel}")
            continue
        a = torch.load(old_study / rel, map_location="cpu", weights_only=False)
        b = torch.load(new_study / rel, map_location="cpu", weights_only=False)
        sa, sb = a["model_state"], b["model_state"]
        same = list(sa) == list(sb) and all(torch.equal(sa[k], sb[k]) for k in sa)
        ok &= same
        lines.append(f"{'same' if same else 'DIFF'} weights {rel} ({len(sa)} tensors)")
    return ok, lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--runs", nargs=2, type=Path, metavar=("OLD_STUDY", "NEW_STUDY"))
    args = parser.parse_args(argv)
    ok, lines = compare_csv(args.old, args.new)
    if args.runs:
        runs_ok, run_lines = compare_runs(*args.runs)
        ok &= runs_ok
        lines += run_lines
    print("\n".join(lines))
    print("EQUAL" if ok else "DIFFERENT")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
