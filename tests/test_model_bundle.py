"""The bundled default model: it loads and predicts on CPU, and its card's figures are its stored
metrics."""

from __future__ import annotations

import json

import numpy as np

from mrtgn.dataset.profile import PROFILE_FILE, read_profile
from mrtgn.model import default_run, load_run
from mrtgn.models.build_bundle import CARD, figures_table

BUNDLE_LIMIT_BYTES = 1_000_000


def test_bundle_loads_and_predicts_on_cpu():
    run = load_run(default_run(), device="cpu")
    predictor = run.predictor()
    rng = np.random.default_rng(0)
    start = np.concatenate([rng.uniform(-5e3, 5e3, (6, 2)), np.full((6, 1), 4000.0)], axis=1)
    heading = np.repeat([0.3, 2.0], 3)
    velocity = np.stack([200 * np.sin(heading), 200 * np.cos(heading), np.zeros(6)], axis=1)
    for k in range(12):
        out = predictor.step(0.1 * k, np.arange(6), np.concatenate([start + velocity * 0.1 * k, velocity], axis=1))
    assert out.intent_prob.shape == (6, 5) and np.allclose(out.intent_prob.sum(axis=1), 1.0, atol=1e-5)
    assert (out.team >= 0).all()
    assert read_profile(default_run() / PROFILE_FILE).scenarios > 0


def test_card_figures_match_the_stored_metrics():
    bundle = default_run()
    card = (bundle / CARD).read_text(encoding="utf-8")
    table = figures_table(bundle)
    assert table in card
    test = json.loads((bundle / "eval" / "test" / "metrics.json").read_text())
    assert f"{100 * test['ip']['accuracy']:.1f} %" in table  # the table is the metrics, not typed in
    assert f"{100 * test['reference']['majority_class']['ip_accuracy']:.1f} %" in table


def test_bundle_is_small_and_complete():
    bundle = default_run()
    files = sorted(str(p.relative_to(bundle)) for p in bundle.rglob("*") if p.is_file())
    assert "checkpoints/best.pt" in files and "checkpoints/last.pt" not in files
    assert {"config.toml", "run.json", "normalization.json", PROFILE_FILE, CARD, "eval/val/metrics.json",
            "eval/test/metrics.json"} <= set(files)
    assert sum((bundle / f).stat().st_size for f in files) < BUNDLE_LIMIT_BYTES
