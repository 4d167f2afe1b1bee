"""Score a study's runs once on a second held-out test set and print mean ± sample std per variant.

    python second_test.py STUDY_RUNS TEST_GRAPHS OUT [--variants mr-tgn tgn ...] [--workers 2]

TEST_GRAPHS: a graph folder whose ``test`` split holds scenarios from the same distributions as
the training data that no run was trained, tuned or calibrated on (``../levers/subset.py
--test N`` on ``scenarios/large.toml``'s graphs). Each run's evaluation goes to
OUT/<variant>/seed-<s>/<observe>/ (a rerun reuses finished ones); the study's own folders are
not touched. Rows: IP, IP from phase 2, mission-only IP, phase-1 / phase-3 IP, TA, pair F1.
"""

from __future__ import annotations

import argparse
import statistics as st
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

PROTOCOLS = ("full", "from-phase-2")


def _evaluate(job: tuple[str, str, str, str]) -> dict:
    run, graphs, observe, out = job
    metrics = Path(out) / "metrics.json"
    if not metrics.is_file():
        import torch

        from mrtgn.eval.evaluate import evaluate_run

        torch.set_num_threads(1)
        evaluate_run(run, graphs, split="test", observe=observe, out_dir=out)
    from mrtgn.eval import columns

    m = columns.read_metrics(metrics)  # any metrics.json version, read with the flat names it had
    return {**m, **{name: columns.value(m, name) for name in ("ip_accuracy", "ip_mission_accuracy", "ta_accuracy",
                                                                "ta_pair_f1")}}


def _cell(values: list[float | None], scale: float = 100.0, digits: int = 1) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "--"
    spread = st.stdev(values) if len(values) > 1 else 0.0
    return f"{scale * st.mean(values):.{digits}f} ± {scale * spread:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("graphs")
    parser.add_argument("out", type=Path)
    parser.add_argument("--variants", nargs="+", default=["tgn", "mr-tgn"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    seeds = {v: sorted(p.name for p in (args.runs / v).glob("seed-*")) for v in args.variants}
    jobs = [(str(args.runs / v / s), args.graphs, o, str(args.out / v / s / o))
            for v in args.variants for s in seeds[v] for o in PROTOCOLS]
    with ProcessPoolExecutor(args.workers) as pool:
        results = dict(zip(jobs, pool.map(_evaluate, jobs)))
    first = next(iter(results.values()))
    print(f"{args.graphs}, split test ({len(first['data']['scenarios'])} scenarios), mean ± sample std over seeds\n")
    print("| model | test IP | IP from phase 2 | mission-only IP | phase-1 IP | phase-3 IP | TA | pair F1 | IP per seed |")
    print("|---|---|---|---|---|---|---|---|---|")
    for v in args.variants:
        full = [results[(str(args.runs / v / s), args.graphs, "full", str(args.out / v / s / "full"))] for s in seeds[v]]
        late = [results[(str(args.runs / v / s), args.graphs, "from-phase-2", str(args.out / v / s / "from-phase-2"))]
                for s in seeds[v]]
        print(f"| {v} | {_cell([m['ip_accuracy'] for m in full])} | {_cell([m['ip_accuracy'] for m in late])} | "
              f"{_cell([m['ip_mission_accuracy'] for m in full])} | "
              f"{_cell([m['by_phase']['1']['ip_accuracy'] for m in full])} | "
              f"{_cell([m['by_phase']['3']['ip_accuracy'] for m in full])} | {_cell([m['ta_accuracy'] for m in full])} | "
              f"{_cell([m['ta_pair_f1'] for m in full], 1.0, 3)} | "
              + ", ".join(f"{100 * m['ip_accuracy']:.1f}" for m in full) + " |")
    ref = first["reference"]
    print(f"\nReference rows (full history): every agent alone TA {100 * ref['every_agent_alone']['ta_accuracy']:.1f} %, "
          f"majority class IP {100 * ref['majority_class']['ip_accuracy']:.1f} %")


if __name__ == "__main__":
    main()
