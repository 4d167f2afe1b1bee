"""Mean ± sample std per variant over the seeds of one or more study results.csv files (test split):
    python more_seeds.py results.csv [results-seeds-3-5.csv ...] [--seeds 3,4,5]"""
import csv, statistics as st, sys

args = sys.argv[1:]
seeds = None
if "--seeds" in args:
    i = args.index("--seeds"); seeds = {int(s) for s in args[i + 1].split(",")}; args = args[:i] + args[i + 2:]
rows = [r for path in args for r in csv.DictReader(open(path)) if seeds is None or int(r["seed"]) in seeds]
variants = [v for v in ("tgn", "mr-tgn", "mr-tgn-no-team-head") if any(r["variant"] == v for r in rows)]

def cell(vals):
    vals = [100 * float(v) for v in vals]
    return f"{st.mean(vals):.1f} ± {st.stdev(vals):.1f}" if len(vals) > 1 else f"{vals[0]:.1f}"

print("| variant | seeds | test IP | IP from phase 2 | phase-3 IP | TA | test IP per seed |")
print("|---|---|---|---|---|---|---|")
for v in variants:
    full = sorted((r for r in rows if r["variant"] == v and r["observe"] == "full"), key=lambda r: int(r["seed"]))
    p2 = [r for r in rows if r["variant"] == v and r["observe"] == "from-phase-2"]
    ta = [r["ta_accuracy"] for r in full if r["ta_accuracy"]]
    print(f"| {v} | {','.join(r['seed'] for r in full)} | {cell([r['ip_accuracy'] for r in full])} | "
          f"{cell([r['ip_accuracy'] for r in p2])} | {cell([r['3/ip_accuracy'] for r in full])} | "
          f"{cell(ta) if ta else '--'} | " + ", ".join(f"{100 * float(r['ip_accuracy']):.1f}" for r in full) + " |")
