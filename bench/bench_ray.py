"""The Ray executor against the local process pool on the same machine, in one run.

Part 1: ``mrtgn simulate`` of the first ``--count`` (20) scenarios of ``scenarios/default.toml``
with the local pool of ``--workers`` (2) processes, then with a local Ray of as many CPUs
(started before the timer: a cluster is started once, not per command; its start-up is printed
apart). Each side starts from an empty folder, so both pay their workers' start-up and imports.
Figure of merit: Ray wall / pool wall (goal <= 1.10); the two output folders are checked equal
byte for byte. ``--repeats`` alternates the two sides and keeps each one's best wall time.

Part 2: per-task overhead: ``--tasks`` (200) tasks that do nothing but return 0.5 MB (about one
scenario's two parquet files, what a simulate task sends back), through each executor's
``map_unordered``, after one warm-up batch; milliseconds per task.

    .venv/bin/python -m bench.bench_ray [--count 20] [--workers 2] [--repeats 1] [--tasks 200]
"""

from __future__ import annotations

import argparse
import filecmp
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

from mrtgn.executor import ExecutorConfig, open_executor
from mrtgn.sim.batch import simulate

REPO = Path(__file__).resolve().parents[1]
RATIO_GOAL = 1.10
PAYLOAD = 512 * 1024


def payload_task(i: int) -> bytes:
    """A task that does no work and returns what a simulated scenario returns (0.5 MB)."""
    return bytes(PAYLOAD)


def children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def simulate_wall(out: Path, count: int, executor: ExecutorConfig) -> tuple[float, float]:
    """Wall seconds, and CPU seconds of this process's reaped children (the pool's workers)."""
    shutil.rmtree(out, ignore_errors=True)
    t0, cpu0 = time.perf_counter(), children_cpu_s()
    summary = simulate(REPO / "scenarios" / "default.toml", out, count=count, executor=executor)
    wall = time.perf_counter() - t0
    assert summary.ran == count and summary.failed == 0, summary
    return wall, children_cpu_s() - cpu0


def same_folders(a: Path, b: Path) -> bool:
    names = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    return names == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file()) and all(
        filecmp.cmp(a / n, b / n, shallow=False) for n in names)


def overhead_ms(executor: ExecutorConfig, tasks: int) -> float:
    with open_executor(executor) as ex:
        list(ex.map_unordered(payload_task, ((i,) for i in range(2 * ex.slots)), count=2 * ex.slots))  # warm-up
        t0 = time.perf_counter()
        results = list(ex.map_unordered(payload_task, ((i,) for i in range(tasks)), count=tasks))
        wall = time.perf_counter() - t0
    assert len(results) == tasks and all(len(r) == PAYLOAD for r in results)
    return 1e3 * wall / tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--tasks", type=int, default=200)
    args = parser.parse_args()
    import ray

    print(f"machine: {os.cpu_count()} core(s), load average {os.getloadavg()[0]:.1f} at start; ray {ray.__version__}")
    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
    print(f"local Ray with {args.workers} CPU(s) started in {time.perf_counter() - t0:.1f} s (not timed below)")
    pool = ExecutorConfig("local", workers=args.workers)
    on_ray = ExecutorConfig("ray", workers=args.workers)
    root = Path(tempfile.mkdtemp(prefix="bench-ray-"))
    try:
        walls: dict[str, list[float]] = {"pool": [], "ray": []}
        pool_cpu = []
        for _ in range(args.repeats):
            wall, cpu = simulate_wall(root / "pool", args.count, pool)
            walls["pool"].append(wall)
            pool_cpu.append(cpu)
            walls["ray"].append(simulate_wall(root / "ray", args.count, on_ray)[0])
        equal = same_folders(root / "pool", root / "ray")
        best = {k: min(v) for k, v in walls.items()}
        ratio = best["ray"] / best["pool"]
        print(f"simulate {args.count} default scenarios, {args.workers} workers (best of {args.repeats}):")
        print(f"  local pool  {best['pool']:7.1f} s   ({', '.join(f'{w:.1f}' for w in walls['pool'])})")
        print(f"  Ray         {best['ray']:7.1f} s   ({', '.join(f'{w:.1f}' for w in walls['ray'])})")
        print(f"  Ray / pool  {ratio:7.3f}     goal <= {RATIO_GOAL:.2f}: {'met' if ratio <= RATIO_GOAL else 'missed'}; "
              f"outputs byte-identical: {equal}")
        raw_mb = sum(p.stat().st_size for p in (root / "pool").glob("*.parquet")) / 1e6 / args.count
        print(f"  per scenario: {min(pool_cpu) / args.count:.2f} CPU s in the pool's workers (start-up and "
              f"imports included), {raw_mb:.2f} MB of parquet (what a Ray task sends back)")
        pool_ms = overhead_ms(pool, args.tasks)
        ray_ms = overhead_ms(on_ray, args.tasks)
        print(f"per-task overhead ({args.tasks} no-op tasks returning {PAYLOAD // 1024} KiB, {args.workers} workers):")
        print(f"  local pool  {pool_ms:7.2f} ms/task")
        print(f"  Ray         {ray_ms:7.2f} ms/task")
        print(f"load average {os.getloadavg()[0]:.1f} at the end")
    finally:
        shutil.rmtree(root, ignore_errors=True)
        ray.shutdown()


if __name__ == "__main__":
    main()
