"""Run every benchmark with its default options, one after another (``make bench``).

Each benchmark prints its own ratios against a reference measured in the same run; the latest
figures, and the commands that made them, are kept in ``bench/README.md``.
"""

from __future__ import annotations

import subprocess
import sys

BENCHMARKS = ("bench.bench_flight", "bench.bench_simulate", "bench.bench_graphs", "bench.bench_train", "bench.bench_decode",
              "bench.bench_ray")
"""Run with their defaults; `bench.bench_models GRAPH_DIR` needs a graph folder and `bench.gpu_check` a GPU:
both are run by hand."""


def main() -> int:
    status = 0
    for module in BENCHMARKS:
        print(f"=== {module}", flush=True)
        # a fresh interpreter each: thread settings and caches of one do not leak into the next
        status |= subprocess.call([sys.executable, "-m", module])
    return status


if __name__ == "__main__":
    sys.exit(main())
