"""Fixtures shared by several test modules."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

# One intra-op thread per test process (torch reads this on import; subprocesses, pools and Ray
# workers inherit it): the tests' tensors are tiny, and make test's two workers with two threads
# each on two cores spin-wait on one another (test_model_overfit: 52 s with two, 14 s with one).
os.environ.setdefault("OMP_NUM_THREADS", "1")


SLOW_FIRST = ("test_study_run.py", "test_study_variants.py", "test_ray_executor.py", "test_model_train.py",
              "test_eval_evaluate_e2e.py", "test_eval_replay.py", "test_eval_evaluate.py")
"""The test files that take longest (``--durations``), run first: ``make test`` hands whole files
to its two workers in collection order, so a long file started last would leave one worker idle."""


def pytest_collection_modifyitems(session, config, items):
    """Move the files of ``SLOW_FIRST`` to the front, in that order; each file stays in one piece
    and keeps its own order."""
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep theirs


FIGURE_DPI = 40
"""The resolution of the figures evaluations and studies draw in the tests (shipped: ``plots.DPI``)."""


@pytest.fixture(scope="session", autouse=True)
def small_figures():
    """Draw every figure at ``FIGURE_DPI``: rendering the PNGs is most of a toy evaluation's time,
    and what the tests check of one (a real PNG showing something, its name in metrics.json and
    REPORT.md) does not depend on its resolution. Yields the shipped resolution, which
    ``test_eval_metrics_plots`` draws at. Studies run in another process keep the shipped one."""
    from mrtgn.eval import plots

    shipped = plots.DPI
    plots.DPI = FIGURE_DPI
    yield shipped
    plots.DPI = shipped


@pytest.fixture()
def no_evaluation_figures(monkeypatch):
    """Evaluations draw none of their figures (``metrics.json`` lists none): for the tests whose
    subject is not the figures (observation plumbing, warnings), where drawing them is most of
    an evaluation's time. ``test_eval_evaluate_e2e`` checks the figures an evaluation draws."""
    from mrtgn.eval import evaluate

    monkeypatch.setattr(evaluate, "_write_plots", lambda m, out_dir, label: [])


STUDY_TOY = dict(scenarios=8, seed=0, samples=24)
"""The toy graph folder of the study tests: 8 scenarios (every split has one) of 24 samples, so
each phase lasts a few samples and the toy study's trainings and evaluations take seconds."""


@pytest.fixture(scope="session")
def toy_graphs(tmp_path_factory) -> Path:
    """One toy graph folder for every study test (``test_study_run``, ``test_study_variants``):
    the studies only read it, their outputs go to their own folders."""
    from mrtgn.dataset.synthetic import write_toy_dataset

    root = tmp_path_factory.mktemp("toy")
    write_toy_dataset(root / "raw", root / "graphs", **STUDY_TOY)
    return root / "graphs"


@pytest.fixture(scope="session")
def ray_cluster():
    """One local Ray (2 CPUs, no dashboard) for every test that needs one: its start-up costs
    seconds. Executors opened on it use it and leave it running (``RayExecutor`` only shuts down
    a Ray it started); what they unpack into the node cache is content-addressed, so tests
    sharing it see the same files a fresh Ray would. Skips where Ray is not installed."""
    ray = pytest.importorskip("ray")
    from mrtgn.executor import CACHE_DIR

    cache = Path(tempfile.gettempdir()) / CACHE_DIR
    before = set(cache.iterdir()) if cache.is_dir() else set()
    # address="local": a new Ray for the session, whatever cluster this machine may run or have left behind
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
    for stale in (set(cache.iterdir()) if cache.is_dir() else set()) - before:  # folders unpacked here
        shutil.rmtree(stale, ignore_errors=True)
