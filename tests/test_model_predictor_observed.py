"""The streaming Predictor equals batch prediction on observed graphs (issue 23): the graph is
built through an observation spec (``mask``: an agent present only at its reports; ``hold``:
from its first report on) and the Predictor is fed the observed table's rows, sample by sample
(an empty call where no track reports)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from mrtgn.dataset.build import graph_from_dense
from mrtgn.dataset.observation import NoiseObservation, observe
from mrtgn.dataset.raw import read_mrtgn_parquet
from mrtgn.model.registry import build_model
from mrtgn.model.run import Run, RunConfig
from mrtgn.model.train import TrainConfig
from test_model_predictor import SMALL, STATE_COLUMNS, _norm, one_thread, toy  # noqa: F401 (fixtures)

SPECS = {
    "mask": NoiseObservation(position_sigma_h_m=20.0, position_sigma_v_m=10.0, update_interval_s=0.3,
                             detection_probability=0.9, between_reports="mask"),
    "hold": NoiseObservation(position_sigma_h_m=20.0, position_sigma_v_m=10.0, update_interval_s=0.5,
                             detection_probability=0.8, between_reports="hold"),
}
SEED = 7


@pytest.mark.parametrize("name", ["mr-tgn", "tgn"])
@pytest.mark.parametrize("between", sorted(SPECS))
def test_stream_equals_batch_on_an_observed_graph(toy, name, between):
    root, dataset, _, _ = toy
    path = root / "raw" / f"{dataset[0].scenario_id}.parquet"
    spec = SPECS[between]
    scenario = graph_from_dense(read_mrtgn_parquet(path, spec, SEED), "mrtgn")
    clean = graph_from_dense(read_mrtgn_parquet(path), "mrtgn")
    observed = observe(pd.read_parquet(path), spec, SEED)
    # the observation really thins the graph, and under mask agents come and go
    assert scenario.active.sum() < clean.active.sum()
    if between == "mask":
        assert (scenario.first_sample.sum(axis=0) > 1).any()

    torch.manual_seed(0)
    model = build_model(name, SMALL).eval()
    run = Run(root=None, model_name=name, model=model, config=RunConfig(model.config, TrainConfig()),
              normalization=_norm(dataset, model), info={}, epoch=0)
    batch = run.predict_scenario(scenario)
    predictor = run.predictor()
    col = {int(a): k for k, a in enumerate(scenario.agent_ids)}
    rows_at = dict(tuple(observed.groupby("time", sort=True)))
    rng = np.random.default_rng(0)
    compared = 0
    for t, time_s in enumerate(scenario.time):
        rows = rows_at.get(time_s, observed.iloc[:0])
        rows = rows.iloc[rng.permutation(len(rows))]
        out = predictor.step(time_s, rows.agent_id.to_numpy(), rows[STATE_COLUMNS].to_numpy())
        cols = np.array([col[int(a)] for a in out.agent_ids], dtype=np.int64)
        assert batch.observed[t].sum() == len(cols) and batch.observed[t, cols].all()
        if not len(cols):
            continue
        np.testing.assert_allclose(out.intent_prob, batch.intent_prob[t, cols], rtol=0, atol=2e-5)
        np.testing.assert_array_equal(out.intent, batch.intent_pred[t, cols])
        bt = batch.team_pred[t, cols]
        np.testing.assert_array_equal(out.team[:, None] == out.team[None, :], bt[:, None] == bt[None, :])
        compared += len(cols)
    assert compared == int(scenario.active.sum())
