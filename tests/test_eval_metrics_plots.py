"""Every eval plot is written, is a real PNG, and shows something (not a blank canvas)."""

import matplotlib.image as mpimg
import numpy as np
import pytest

from mrtgn.eval import plots
from mrtgn.labels import ROLE_NAMES


@pytest.fixture(autouse=True)
def shipped_dpi(small_figures, monkeypatch):
    """These tests draw at the shipped resolution (conftest's ``small_figures`` lowers it)."""
    monkeypatch.setattr(plots, "DPI", small_figures)


def assert_png(path):
    assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(path)
    assert img.shape[0] > 50 and img.shape[1] > 50
    assert img[..., :3].std() > 0.01  # not one flat colour
    assert not list(path.parent.glob(".*.tmp"))  # written atomically, nothing left behind


def test_confusion(tmp_path):
    c = np.diag([5, 4, 3, 2, 1]) + 1
    assert_png(plots.plot_confusion(c.tolist(), tmp_path / "c.png"))


def test_accuracy_vs_samples(tmp_path):
    curve = {"index": [0, 1, 2, 3], "accuracy": [0.2, 0.5, 0.9, 1.0], "count": [4, 4, 3, 1]}
    assert_png(plots.plot_accuracy_vs_samples({"a": curve, "b": curve}, tmp_path / "a.png", min_count=2))


def test_cumulative_ecs_and_ttss_heatmap(tmp_path):
    assert_png(plots.plot_cumulative_ecs({"mr-tgn": [0, 3, 7, None], "tgn": [2, 9, None, None]}, tmp_path / "e.png"))
    values = {"mr-tgn": {"s/1": 0, "s/2": None, "s/3": 12}, "tgn": {"s/1": 4, "s/2": 8}}
    assert_png(plots.plot_ttss_heatmap(values, tmp_path / "t.png", max_agents=2))
    assert_png(plots.plot_ttss_heatmap({"m": {"a": None}}, tmp_path / "never.png"))  # all never


def test_role_usage(tmp_path):
    table = np.zeros((4, len(ROLE_NAMES)), dtype=int)
    table[0, 0], table[1, 3], table[2, 0], table[3, 8] = 10, 5, 2, 7
    assert_png(plots.plot_role_usage(table.tolist(), ROLE_NAMES, tmp_path / "r.png"))


def test_validation_curves_and_k_sweep_scatter(tmp_path):
    curves = {"mr-tgn": ([1, 2, 3], [0.5, 0.7, 0.8]), "tgn": ([1, 2, 3], [0.4, 0.6, 0.65])}
    assert_png(plots.plot_validation_curves(curves, tmp_path / "v.png"))
    pts = {"K=2": [(1, 4), (None, None), (3, 3)], "K=8": [(0, 0), (2, 5), (1, None)]}
    assert_png(plots.plot_ecs_vs_ttss(pts, tmp_path / "k.png"))


def test_scatter_is_deterministic(tmp_path):
    pts = {"K=4": [(1, 4), (2, 2), (None, None)]}
    a = plots.plot_ecs_vs_ttss(pts, tmp_path / "a.png").read_bytes()
    b = plots.plot_ecs_vs_ttss(pts, tmp_path / "b.png").read_bytes()
    # pytest.approx's own tolerance (rel 1e-6, abs 1e-12), vectorised: approx walks a
    # megapixel image element by element in Python for many seconds
    np.testing.assert_allclose(mpimg.imread(tmp_path / "a.png"), mpimg.imread(tmp_path / "b.png"),
                               rtol=1e-6, atol=1e-12)
    assert len(a) == len(b)
