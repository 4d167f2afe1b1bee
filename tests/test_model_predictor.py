"""The streaming Predictor equals batch ``Run.predict_scenario`` on the same scenario, for every
registered model, with agents that appear late, leave early, and leave and come back."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
import torch

from mrtgn.dataset.build import graph_from_dense
from mrtgn.dataset.pipeline import fit_pipeline
from mrtgn.dataset.raw import read_mrtgn_parquet
from mrtgn.dataset.synthetic import write_raw_parquet, write_toy_dataset
from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_NAMES
from mrtgn.model.config import ModelConfig
from mrtgn.model.registry import MODELS, build_model
from mrtgn.model.run import Run, RunConfig, load_run
from mrtgn.model.train import TrainConfig, train

SMALL = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2,
                    num_prototypes=4, window=6, behaviour_window=4, team_dim=4)
STATE_COLUMNS = ["x", "y", "z", "vx", "vy", "vz", "yaw"]


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """A toy graph folder plus one scenario edited so that agents leave early, have a 4-sample
    gap, and miss a single sample."""
    root = tmp_path_factory.mktemp("toy")
    dataset = write_toy_dataset(root / "raw", root / "graphs", scenarios=4, seed=1, samples=24)
    df = pd.read_parquet(root / "raw" / f"{dataset[0].scenario_id}.parquet")
    ids = np.sort(df.agent_id.unique())
    times = np.sort(df.time.unique())
    leaves, gap, blink = ids[0], ids[1], ids[2]
    drop = ((df.agent_id == leaves) & (df.time > times[9])) | \
           ((df.agent_id == gap) & (df.time >= times[5]) & (df.time <= times[8])) | \
           ((df.agent_id == blink) & (df.time == times[12]))
    edited = df[~drop].reset_index(drop=True)
    write_raw_parquet(edited, root / "edited.parquet", {})
    scenario = graph_from_dense(read_mrtgn_parquet(root / "edited.parquet"), "mrtgn")
    active = scenario.active
    col = {int(a): k for k, a in enumerate(scenario.agent_ids)}
    assert not active[10:, col[int(leaves)]].any() and active[:10, col[int(leaves)]].all()
    assert not active[5:9, col[int(gap)]].any() and active[9:, col[int(gap)]].all()
    assert not active[12, col[int(blink)]] and active[13:, col[int(blink)]].all()
    assert (~active[0]).any(), "the toy generator's late entrant is missing"
    return root, dataset, scenario, edited


def _samples(df: pd.DataFrame, shuffle_seed: int, columns=("agent_id", *STATE_COLUMNS)):
    """The raw rows sample by sample in time order, each sample's rows (in table order) in a
    shuffled order: yield (time_s, that sample's ``columns`` as arrays). NumPy, not a pandas
    groupby: the streaming tests feed thousands of samples and only the order matters."""
    rng = np.random.default_rng(shuffle_seed)
    time = df["time"].to_numpy()
    values = [df[c].to_numpy() for c in columns]
    order = np.argsort(time, kind="stable")
    starts = np.flatnonzero(np.r_[True, time[order][1:] != time[order][:-1]])
    for rows in np.split(order, starts[1:]):
        rows = rows[rng.permutation(len(rows))]
        yield time[rows[0]], [v[rows] for v in values]


def _stream(predictor, df: pd.DataFrame, shuffle_seed: int):
    """Feed the raw rows sample by sample, agents in a shuffled order; yield (t, output)."""
    for t, (time_s, (ids, *states)) in enumerate(_samples(df, shuffle_seed)):
        yield t, predictor.step(time_s, ids, np.stack(states, axis=1))


def _assert_stream_equals_batch(run: Run, scenario, df: pd.DataFrame, engine: str = "auto", stream=None) -> int:
    batch = run.predict_scenario(scenario)
    col = {int(a): k for k, a in enumerate(scenario.agent_ids)}
    compared = 0
    for t, out in (stream or _stream)(run.predictor(engine=engine), df, shuffle_seed=t_seed(scenario)):
        cols = np.array([col[int(a)] for a in out.agent_ids])
        assert batch.observed[t, cols].all() and batch.observed[t].sum() == len(cols)
        np.testing.assert_allclose(out.intent_prob, batch.intent_prob[t, cols], rtol=0, atol=2e-5)
        np.testing.assert_array_equal(out.intent, batch.intent_pred[t, cols])
        same_stream = out.team[:, None] == out.team[None, :]
        bt = batch.team_pred[t, cols]
        np.testing.assert_array_equal(same_stream, bt[:, None] == bt[None, :])
        if batch.role_probs is None:
            assert out.role_probs is None
        else:
            np.testing.assert_allclose(out.role_probs, batch.role_probs[t, cols], rtol=0, atol=2e-5)
        compared += len(cols)
    return compared


def t_seed(scenario) -> int:
    return len(scenario.agent_ids)


def _norm(dataset, model):
    """The input pipeline of the model's feature set, fitted on the training split."""
    return fit_pipeline(dataset.split("train"), model.config.input_features)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_stream_equals_batch_for_every_model(toy, name):
    _, dataset, scenario, edited = toy
    torch.manual_seed(0)
    model = build_model(name, SMALL).eval()
    run = Run(root=None, model_name=name, model=model, config=RunConfig(model.config, TrainConfig()),
              normalization=_norm(dataset, model), info={}, epoch=0)
    compared = _assert_stream_equals_batch(run, scenario, edited)
    assert compared == int(scenario.active.sum())


# Every switch the TGN family's streaming plan branches on. The behaviour window of 8 is longer
# than the toy's 4-sample gap, so a returning agent's ring still holds valid differences.
DENSE_VARIANTS = {
    "mr-tgn": {}, "tgn": {"use_role_memory": False}, "no-node-memory": {"use_node_memory": False},
    "no-attention": {"use_attention": False}, "no-team-head": {"use_team_head": False},
    "fuse-sum": {"fuse": "sum"}, "fuse-gate": {"fuse": "gate"},
    "dot-roles": {"role_similarity": "dot"}, "long-behaviour": {"behaviour_window": 8},
    "bilinear-team": {"team_score": "bilinear"}, "average-linkage": {"team_decoder": "average-linkage"},
    "components": {"team_decoder": "components"}, "paper-features": {"input_features": "paper"},
    "linear-team-head": {"team_head_hidden": 0}, "edge-team-head": {"team_edge_hidden": 4},
}


@pytest.mark.parametrize("variant", sorted(DENSE_VARIANTS))
def test_dense_and_window_engines_equal_batch(toy, variant):
    """The dense engine (streaming plans over the agents present) and the window engine (padded
    one-sample windows) both reproduce batch prediction, for every switch of the TGN family."""
    _, dataset, scenario, edited = toy
    torch.manual_seed(0)
    model = build_model("mr-tgn", SMALL.replace(**DENSE_VARIANTS[variant])).eval()
    run = Run(None, "mr-tgn", model, RunConfig(model.config, TrainConfig()), _norm(dataset, model), {}, 0)
    assert run.predictor().engine_name == "dense"
    for engine in ("dense", "window"):
        assert _assert_stream_equals_batch(run, scenario, edited, engine) == int(scenario.active.sum())


@pytest.mark.parametrize("variant", ["mr-tgn", "edge-team-head"])
def test_dense_engine_with_the_torch_pair_layers_equals_batch(toy, variant, monkeypatch):
    """The same with the (n, n, d) pair layers in torch (what large samples use;
    ``hostops.PAIR_TORCH_MIN_ELEMENTS``), which the toy's few agents would otherwise not reach."""
    from mrtgn.model import hostops

    monkeypatch.setattr(hostops, "PAIR_TORCH_MIN_ELEMENTS", 0)
    _, dataset, scenario, edited = toy
    torch.manual_seed(0)
    model = build_model("mr-tgn", SMALL.replace(**DENSE_VARIANTS[variant])).eval()
    run = Run(None, "mr-tgn", model, RunConfig(model.config, TrainConfig()), _norm(dataset, model), {}, 0)
    assert _assert_stream_equals_batch(run, scenario, edited, "dense") == int(scenario.active.sum())


def test_engine_choice_is_checked(toy):
    _, dataset, _, _ = toy
    gat = build_model("gat", SMALL)
    run = Run(None, "gat", gat, RunConfig(gat.config, TrainConfig()), _norm(dataset, gat), {}, 0)
    assert run.predictor().engine_name == "window"  # no streaming plan: padded windows
    with pytest.raises(MrtgnError, match="engine: unknown engine 'dense' for model 'gat'"):
        run.predictor(engine="dense")
    with pytest.raises(MrtgnError, match="engine: unknown engine 'fast'"):
        run.predictor(engine="fast")


def test_trained_run_predictor_equals_batch_and_resets(toy, tmp_path):
    root, dataset, scenario, edited = toy
    train(root / "graphs", tmp_path / "run", model_name="mr-tgn", model_config=SMALL,
          train_config=TrainConfig(epochs=1, batch_size=2, num_threads=1))
    run = load_run(tmp_path / "run")
    _assert_stream_equals_batch(run, scenario, edited)
    # the dict views, and reset() giving the same outputs as a fresh predictor
    predictor = run.predictor()
    first = [out for _, out in _stream(predictor, edited, 0)]
    assert predictor.num_slots == scenario.num_agents
    predictor.reset()
    assert predictor.num_slots == 0
    again = [out for _, out in _stream(predictor, edited, 0)]
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a.intent_prob, b.intent_prob)
    last = first[-1]
    assert set(last.teams) == set(int(a) for a in last.agent_ids)
    intent = last.intents[int(last.agent_ids[0])]
    assert intent.name in INTENT_NAMES and intent.probs.shape == (5,)
    assert abs(float(intent.probs.sum()) - 1.0) < 1e-5
    assert intent.name == INTENT_NAMES[int(np.argmax(intent.probs))]


def test_batch_prediction_does_not_depend_on_the_window_length(toy):
    """State is carried across windows: 6-sample windows give the whole-scenario result."""
    _, dataset, scenario, _ = toy
    torch.manual_seed(0)
    short = build_model("mr-tgn", SMALL).eval()
    whole = build_model("mr-tgn", SMALL.replace(window=scenario.num_samples)).eval()
    whole.load_state_dict(short.state_dict())
    preds = [Run(None, "mr-tgn", m, RunConfig(m.config, TrainConfig()), _norm(dataset, m), {}, 0)
             .predict_scenario(scenario) for m in (short, whole)]
    assert scenario.num_samples > SMALL.window
    np.testing.assert_allclose(preds[0].intent_prob, preds[1].intent_prob, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(preds[0].team_pred, preds[1].team_pred)
    np.testing.assert_array_equal(preds[0].observed, scenario.active)


def test_released_slots_change_nothing_for_the_agents_present(toy):
    """max_absence_samples=2: the gap agent (absent at samples 5..8) loses its slot at sample 8;
    until it returns (sample 9) every output still equals batch, with one slot fewer."""
    _, dataset, scenario, edited = toy
    torch.manual_seed(0)
    model = build_model("mr-tgn", SMALL).eval()
    run = Run(None, "mr-tgn", model, RunConfig(model.config, TrainConfig()), _norm(dataset, model), {}, 0)
    batch = run.predict_scenario(scenario)
    col = {int(a): k for k, a in enumerate(scenario.agent_ids)}
    bounded, unbounded = run.predictor(max_absence_samples=2), run.predictor()
    for (t, out), (_, ref) in zip(_stream(bounded, edited, 3), _stream(unbounded, edited, 3)):
        if t == 9:
            break
        cols = np.array([col[int(a)] for a in out.agent_ids])
        np.testing.assert_allclose(out.intent_prob, batch.intent_prob[t, cols], rtol=0, atol=2e-5)
        expected_slots = unbounded.num_slots - (1 if t == 8 else 0)
        assert bounded.num_slots == expected_slots, t
    with pytest.raises(MrtgnError, match="max_absence_samples"):
        run.predictor(max_absence_samples=-1)


def test_predictor_rejects_bad_samples(toy):
    _, dataset, _, _ = toy
    model = build_model("tgn", SMALL)
    run = Run(None, "tgn", model, RunConfig(model.config, TrainConfig()), _norm(dataset, model), {}, 0)
    predictor = run.predictor()
    states = np.zeros((2, 6))
    with pytest.raises(MrtgnError, match="states"):
        predictor.step(0.0, [1, 2], np.zeros((2, 5)))
    with pytest.raises(MrtgnError, match="agent_ids"):
        predictor.step(0.0, [1, 1], states)
    with pytest.raises(MrtgnError, match="states: non-finite"):
        predictor.step(0.0, [1, 2], np.full((2, 6), np.nan))
    predictor.step(0.0, [1, 2], states)
    with pytest.raises(MrtgnError, match="time_s"):
        predictor.step(0.0, [1, 2], states)
    # an agent alone (no neighbour) gives finite outputs; an empty sample gives empty outputs
    out = predictor.step(0.1, [7], np.ones((1, 6)))
    assert np.isfinite(out.intent_prob).all() and out.team.tolist() == [0]
    empty = predictor.step(0.2, [], np.zeros((0, 6)))
    assert empty.intent_prob.shape == (0, 5) and empty.teams == {}
    assert predictor.num_slots == 3


# -- track starts: a tracker's reused slot resets that agent's memory ---------------------------

def _with_starts(toy):
    """The toy scenario with track starts (a tracker's slot taken by a new track): the gap
    agent's return at sample 9, and the blink agent at sample 15 without a gap; with windows of
    6 samples both fall inside a window, not at its start."""
    _, dataset, scenario, edited = toy
    ids = np.sort(edited.agent_id.unique())
    times = np.sort(edited.time.unique())
    gap, blink = ids[1], ids[2]
    start = ((edited.agent_id == gap) & (edited.time == times[9])) | \
            ((edited.agent_id == blink) & (edited.time == times[15]))
    col = {int(a): k for k, a in enumerate(scenario.agent_ids)}
    starts = np.zeros(scenario.active.shape, dtype=bool)
    starts[9, col[int(gap)]] = starts[15, col[int(blink)]] = True
    return dataset, dataclasses.replace(scenario, track_start=starts), edited.assign(track_start=start.to_numpy())


def _stream_with_starts(predictor, df: pd.DataFrame, shuffle_seed: int):
    columns = ("agent_id", "track_start", *STATE_COLUMNS)
    for t, (time_s, (ids, starts, *states)) in enumerate(_samples(df, shuffle_seed, columns)):
        yield t, predictor.step(time_s, ids, np.stack(states, axis=1), track_start=starts)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_stream_with_track_starts_equals_batch_for_every_model(toy, name):
    dataset, scenario, edited = _with_starts(toy)
    torch.manual_seed(0)
    model = build_model(name, SMALL).eval()
    run = Run(None, name, model, RunConfig(model.config, TrainConfig()), _norm(dataset, model), {}, 0)
    engines = ("dense", "window") if run.predictor().engine_name == "dense" else ("window",)
    for engine in engines:
        compared = _assert_stream_equals_batch(run, scenario, edited, engine, stream=_stream_with_starts)
        assert compared == int(scenario.active.sum())


def test_track_starts_reset_the_agent_and_no_starts_change_nothing(toy):
    dataset, scenario, _ = _with_starts(toy)
    torch.manual_seed(0)
    model = build_model("mr-tgn", SMALL).eval()
    run = Run(None, "mr-tgn", model, RunConfig(model.config, TrainConfig()), _norm(dataset, model), {}, 0)
    plain = run.predict_scenario(dataclasses.replace(scenario, track_start=None))
    none_true = run.predict_scenario(dataclasses.replace(scenario, track_start=np.zeros_like(scenario.track_start)))
    np.testing.assert_array_equal(plain.intent_prob, none_true.intent_prob)
    np.testing.assert_array_equal(plain.team_pred, none_true.team_pred)
    reset = run.predict_scenario(scenario)
    blink = int(np.flatnonzero(scenario.track_start[15])[0])
    # before the first start nothing changes; from the blink agent's restart its output does
    np.testing.assert_array_equal(reset.intent_prob[:9], plain.intent_prob[:9])
    assert not np.allclose(reset.intent_prob[15:, blink], plain.intent_prob[15:, blink], atol=1e-6)


def test_track_start_flags_must_match_the_agents(toy):
    _, dataset, scenario, edited = toy
    model = build_model("mr-tgn", SMALL).eval()
    run = Run(None, "mr-tgn", model, RunConfig(model.config, TrainConfig()), _norm(dataset, model), {}, 0)
    rows = edited[edited.time == edited.time.min()]
    with pytest.raises(MrtgnError) as err:
        run.predictor().step(0.0, rows.agent_id.to_numpy(), rows[STATE_COLUMNS].to_numpy(), track_start=[True])
    assert err.value.field == "track_start"


def test_training_windows_with_track_starts_back_propagate(toy):
    from mrtgn.dataset.loader import WindowLoader
    from mrtgn.model.windows import carried_windows
    dataset, scenario, _ = _with_starts(toy)
    torch.manual_seed(0)
    model = build_model("mr-tgn", SMALL).train()
    loader = WindowLoader([scenario], _norm(dataset, model), window=6, batch_size=1, shuffle=False)
    windows = 0
    for batch, out in carried_windows(model, loader):
        assert batch.track_start is not None and out.intent_logits.shape[1] == batch.observed.shape[1]
        loss, _ = model.loss(out, batch)
        loss.backward()
        windows += 1
    assert windows == 4
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
