"""The README table: mean ± sample std per variant from a study's results.csv, plus each run's best-epoch
validation IP from its metrics.csv.  python summarise.py STUDY/results.csv STUDY/runs"""
import csv, sys, statistics as st
from pathlib import Path
rows = list(csv.DictReader(open(sys.argv[1]))); runs = Path(sys.argv[2])
order = ["gat", "attn-lstm", "gnn-bilstm", "stgcn", "dysat", "tgn", "mr-tgn", "mr-tgn-no-role-memory",
         "mr-tgn-no-node-memory", "mr-tgn-no-attention", "mr-tgn-no-team-head"]
def cell(vals, pct=True):
    vals = [float(v) for v in vals if v not in ("", None)]
    if not vals: return "--"
    m = st.mean(vals); s = st.stdev(vals) if len(vals) > 1 else 0.0
    return f"{100*m:.1f} ± {100*s:.1f}" if pct else f"{m:.3f}"
def best_val(v):
    out = []
    for s in range(3):
        m = list(csv.DictReader(open(runs / v / f"seed-{s}" / "metrics.csv")))
        out.append(max(float(r["val/ip_accuracy"]) for r in m))
    return out
print("| model | test IP | IP from phase 2 | TA | pair F1 | phase-3 IP | phase-1 IP | validation IP (best epoch) | test IP per seed |")
print("|---|---|---|---|---|---|---|---|---|")
for v in order:
    full = [r for r in rows if r["variant"] == v and r["observe"] == "full"]
    p2 = [r for r in rows if r["variant"] == v and r["observe"] == "from-phase-2"]
    print(f"| {v} | {cell([r['ip_accuracy'] for r in full])} | {cell([r['ip_accuracy'] for r in p2])} | "
          f"{cell([r['ta_accuracy'] for r in full])} | {cell([r['ta_pair_f1'] for r in full], False)} | "
          f"{cell([r['3/ip_accuracy'] for r in full])} | {cell([r['1/ip_accuracy'] for r in full])} | {cell(best_val(v))} | "
          + ", ".join("%.1f" % (100 * float(r["ip_accuracy"])) for r in sorted(full, key=lambda r: r["seed"])) + " |")
