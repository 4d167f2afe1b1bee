"""IP from stored test predictions with and without the samples that are ambiguous by design:
phase-1 agent-samples whose true intent is SSS or EPS (identical formations and ingress; the
issue-9 text: 11.2 % of the default test split, a coin flip on them). Reads each run's
eval/test-full/predictions.parquet, as written by the study; scores nothing anew.

    python unambiguous_ip.py RUNS_DIR[,RUNS_DIR ...] [--variants tgn mr-tgn mr-tgn-no-team-head]
"""
import argparse
import statistics as st
from pathlib import Path

import pandas as pd

AMBIGUOUS = ("SSS", "EPS")


def scores(path: Path) -> tuple[float, float, float, float]:
    d = pd.read_parquet(path, columns=["observed", "intent", "intent_pred", "phase"])
    d = d[d.observed & d.intent.notna()]
    ok = d.intent == d.intent_pred
    ambiguous = (d.phase == 1) & d.intent.isin(AMBIGUOUS)
    as_one = ok | (ambiguous & d.intent_pred.isin(AMBIGUOUS))
    return 100 * ok.mean(), 100 * as_one.mean(), 100 * ok[~ambiguous].mean(), 100 * ambiguous.mean()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", help="comma-separated study runs folders (seeds are pooled)")
    parser.add_argument("--variants", nargs="+", default=["tgn", "mr-tgn", "mr-tgn-no-team-head"])
    args = parser.parse_args()
    roots = [Path(p) for p in args.runs.split(",")]
    print("| variant | seeds | IP | IP, phase-1 SSS/EPS as one class | IP without phase-1 SSS/EPS samples | "
          "without them, per seed |")
    print("|---|---|---|---|---|---|")
    for v in args.variants:
        found = sorted((int(p.parents[2].name.split("-")[1]), p) for root in roots
                       for p in (root / v).glob("seed-*/eval/test-full/predictions.parquet"))
        rows = [scores(p) for _, p in found]
        cells = [f"{st.mean(r[k] for r in rows):.1f} ± {st.stdev(r[k] for r in rows):.1f}" for k in range(3)]
        print(f"| {v} | {', '.join(str(s) for s, _ in found)} | {' | '.join(cells)} | "
              + ", ".join(f"{r[2]:.1f}" for r in rows) + " |")
        share = rows[0][3]
    print(f"\nPhase-1 SSS/EPS samples: {share:.1f} % of the scored agent-samples.")


if __name__ == "__main__":
    main()
