"""mrtgn: team-level intent prediction in multi-agent systems.

Stages (dependency direction sim -> dataset -> model -> eval; ``sim`` never imports torch):

- :mod:`mrtgn.sim`: JSBSim-flown phased missions recorded to parquet.
- :mod:`mrtgn.dataset`: temporal interaction graphs, splits, normalisation, loaders.
- :mod:`mrtgn.model`: MR-TGN and baselines, training runs, the streaming ``Predictor``.
- :mod:`mrtgn.eval`: metrics, observation protocols, plots, reports, experiments.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mrtgn")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0+unknown"

from mrtgn.errors import MrtgnError

__all__ = ["MrtgnError", "__version__"]
