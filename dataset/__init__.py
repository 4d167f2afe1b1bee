"""Dataset stage: trajectories -> fully connected temporal interaction graphs, splits, loaders.

Public API (torch-free except :mod:`mrtgn.dataset.loader`):

- :func:`build_graphs` / :class:`BuildConfig`: raw folder (``mrtgn`` parquet or ``htid`` CSV) ->
  graph folder (one ``.npz`` per scenario, ``manifest.json``, ``splits.json``); on-disk format
  in ``dataset/README.md``.
- :func:`load_graphs` -> :class:`GraphDataset`; :func:`load_scenario` -> :class:`ScenarioGraph`.
- :func:`observation_mask` (protocols ``full``, ``from-phase-2``).
- :class:`InputPipeline` (a run's feature set + statistics, :func:`fit_pipeline`),
  :class:`Splits`, :class:`OnlineFeatures` (streaming features),
  :func:`toy_raw_scenario` / :func:`write_toy_dataset` (toy data for tests).
- ``mrtgn.dataset.loader``: ``WindowBatch``, ``WindowLoader``, ``stream`` (imports torch).
"""

from mrtgn.dataset.build import BuildConfig, BuildReport, build_graphs
from mrtgn.dataset.features import EDGE_FEATURE_NAMES, NODE_FEATURE_NAMES, OnlineFeatures, scenario_features
from mrtgn.dataset.folder import GraphDataset, load_graphs
from mrtgn.dataset.graphs import ScenarioGraph, load_scenario, save_scenario
from mrtgn.dataset.normalization import NormalizationConfig, Statistics
from mrtgn.dataset.pipeline import InputPipeline, fit_pipeline
from mrtgn.dataset.protocols import PROTOCOLS, observation_mask
from mrtgn.dataset.splits import SplitConfig, Splits, make_splits
from mrtgn.dataset.synthetic import toy_raw_scenario, write_toy_dataset

__all__ = [
    "BuildConfig", "BuildReport", "build_graphs",
    "EDGE_FEATURE_NAMES", "NODE_FEATURE_NAMES", "OnlineFeatures", "scenario_features",
    "GraphDataset", "load_graphs", "ScenarioGraph", "load_scenario", "save_scenario",
    "InputPipeline", "NormalizationConfig", "Statistics", "fit_pipeline",
    "PROTOCOLS", "observation_mask", "SplitConfig", "Splits", "make_splits",
    "toy_raw_scenario", "write_toy_dataset",
]
