"""WindowLoader / stream: windows, padding masks, reset flags, determinism, protocols."""

import numpy as np
import pytest
import torch

from mrtgn.dataset import build_graphs, load_graphs, observation_mask
from mrtgn.dataset.loader import WindowLoader, stream
from mrtgn.dataset.pipeline import fit_pipeline, scenario_inputs
from mrtgn.dataset.synthetic import toy_raw_scenario, write_raw_parquet, write_toy_dataset
from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_INDEX


@pytest.fixture(scope="module")
def uneven(tmp_path_factory):
    """Three scenarios of different lengths (60, 45, 33 samples) and sizes (12, 6, 9 agents)."""
    root = tmp_path_factory.mktemp("uneven")
    specs = [("a", ("SSS", "EPS", "NM", "NM", "NM", "NM"), 60), ("b", ("Recon", "NM", "NM", "NM"), 45),
             ("c", ("ASS", "NM", "NM", "NM", "NM", "NM"), 33)]
    for sid, teams, samples in specs:
        write_raw_parquet(toy_raw_scenario(sid, 7, teams=teams, samples=samples), root / "raw" / f"{sid}.parquet", {})
    build_graphs(root / "raw", root / "g")
    return load_graphs(root / "g")


@pytest.fixture(scope="module")
def uneven_paper(uneven):
    """The paper features' pipeline fitted on ``uneven``'s training split."""
    return fit_pipeline(uneven.split("train"))


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("toy")
    return write_toy_dataset(root / "raw", root / "g", scenarios=8, seed=0)


@pytest.fixture(scope="module")
def toy_paper(toy):
    return fit_pipeline(toy.split("train"))


def test_windows_padding_masks_and_reset(uneven, uneven_paper):
    scs = list(uneven)
    assert [s.num_samples for s in scs] == [60, 45, 33] and [s.num_agents for s in scs] == [12, 6, 9]
    loader = WindowLoader(scs, uneven_paper, window=20, batch_size=3, shuffle=False)
    batches = list(loader)
    assert len(batches) == len(loader) == 3  # ceil(60 / 20) windows of one group
    assert [b.reset.tolist() for b in batches] == [[True] * 3, [False] * 3, [False] * 3]
    last = batches[2]
    assert last.node_features.shape == (3, 20, 12, 10) and last.edge_features.shape == (3, 20, 12, 12, 11)
    # scenario b (45 samples): 5 valid samples in the window [40, 60); scenario c: none
    assert last.valid_time.sum(dim=1).tolist() == [20, 5, 0]
    assert last.time_index[1].tolist() == list(range(40, 45)) + [-1] * 15
    assert last.agent_ids[1].tolist() == list(scs[1].agent_ids) + [-1] * 6
    first = batches[0]
    assert not first.observed[1, :, 6:].any() and not first.observed[2, :, 9:].any()  # padding agents
    assert not last.observed[1, 5:].any() and not last.node_features[1, 5:].any()  # time padding
    assert (first.intent[~first.observed] == -1).all() and (first.team[~first.observed] == -1).all()
    # values: normalised raw features where observed, zeros elsewhere, self-edges zero
    sc, norm = scs[1], uneven_paper
    obs = sc.active[0:20]
    np.testing.assert_allclose(first.node_features[1, :, :6].numpy(), norm.statistics.nodes(sc.node_features[0:20]) * obs[..., None])
    expected_edges = norm.statistics.edges(sc.edge_features[0:20]) * sc.edge_mask()[0:20, :, :, None]
    np.testing.assert_allclose(first.edge_features[1, :, :6, :6].numpy(), expected_edges)
    assert not first.edge_features[:, :, range(12), range(12)].any()
    assert first.node_features.abs().max() <= norm.clip


def test_late_agent_not_observed_before_entry(uneven, uneven_paper):
    sc = uneven[0]
    late = int(np.argmin(sc.active.all(axis=0)))
    entry = int(np.argmax(sc.active[:, late]))
    assert entry > 0
    batch = next(iter(WindowLoader([sc], uneven_paper, window=20, batch_size=1, shuffle=False)))
    assert not batch.observed[0, :entry, late].any() and batch.observed[0, entry:, late].all()
    assert not batch.edge_features[0, :entry, late].any() and not batch.edge_features[0, :entry, :, late].any()


def test_stream_equals_window_loader(uneven, uneven_paper):
    loader = WindowLoader(list(uneven), uneven_paper, window=20, batch_size=3, shuffle=False)
    windows = list(loader)
    for b, sc in enumerate(uneven):
        n = sc.num_agents
        steps = list(stream(sc, uneven_paper))
        assert len(steps) == sc.num_samples and steps[0].reset.item() and not steps[1].reset.item()
        for t, step in enumerate(steps):
            w, l = divmod(t, 20)
            win = windows[w]
            assert step.node_features.shape == (1, 1, n, 10)
            assert (step.node_features[0, 0] == win.node_features[b, l, :n]).all()
            assert (step.edge_features[0, 0] == win.edge_features[b, l, :n, :n]).all()
            assert (step.observed[0, 0] == win.observed[b, l, :n]).all()
            assert (step.intent[0, 0] == win.intent[b, l, :n]).all()
            assert step.time_index.item() == win.time_index[b, l].item() == t


def test_determinism_same_seed_same_order(toy, toy_paper):
    train = toy.split("train")

    def orders(seed, epochs=3):
        loader = WindowLoader(train, toy_paper, batch_size=2, seed=seed)
        return [[tuple(b.scenario_ids) for b in loader if b.reset.all()] for _ in range(epochs)]

    a = orders(0)
    assert a == orders(0)
    assert a[0] != a[1] or a[1] != a[2]  # epochs are reshuffled
    assert a != orders(1)
    first = [s for group in a[0] for s in group]
    assert sorted(first) == sorted(s.scenario_id for s in train)  # every scenario once per epoch
    b1 = next(iter(WindowLoader(train, toy_paper, batch_size=2, seed=5)))
    b2 = next(iter(WindowLoader(train, toy_paper, batch_size=2, seed=5)))
    assert (b1.edge_features == b2.edge_features).all() and b1.scenario_ids == b2.scenario_ids


def test_from_phase_2_protocol(toy, toy_paper):
    for sc in toy:
        mask = observation_mask(sc, "from-phase-2")
        nm = (sc.intent == INTENT_INDEX["NM"]).any(axis=0)
        starts = {}
        for col in np.flatnonzero(~nm):
            team = sc.team[sc.active[:, col], col][0]
            reached = ((sc.team == team) & (sc.phase >= 2)).any(axis=1)
            starts[col] = int(np.argmax(reached))
            expected = sc.active[:, col] & (np.arange(sc.num_samples) >= starts[col])
            np.testing.assert_array_equal(mask[:, col], expected)
        earliest = min(starts.values())
        for col in np.flatnonzero(nm):
            np.testing.assert_array_equal(mask[:, col], sc.active[:, col] & (np.arange(sc.num_samples) >= earliest))
        assert not mask[:earliest].any() and mask[earliest:].any()
    sc = toy[0]
    batch = next(iter(WindowLoader([sc], toy_paper, batch_size=1, shuffle=False, observe="from-phase-2")))
    np.testing.assert_array_equal(batch.observed[0].numpy(), observation_mask(sc, "from-phase-2")[:20])
    assert not batch.node_features[0][~batch.observed[0]].any()


def test_unknown_protocol(toy, toy_paper):
    with pytest.raises(MrtgnError, match="unknown observation protocol"):
        WindowLoader(list(toy), toy_paper, observe="later")


def test_toy_dataset_is_complete(tmp_path):
    # (its speed is not a test's business: speed lives in bench/)
    ds = write_toy_dataset(tmp_path / "raw", tmp_path / "g", scenarios=8, seed=3)
    assert len(ds) == 8 and len(ds.split("train")) == 6
    intents = {int(i) for sc in ds for i in np.unique(sc.intent[sc.active])}
    assert intents == set(range(5))
    phases = {int(p) for sc in ds for p in np.unique(sc.phase[sc.active])}
    assert phases == {0, 1, 2, 3}
    assert all(not sc.active[0].all() for sc in ds)  # each has a late entrant


def _per_window(sc, pipeline, observe, t0, t1):
    """The loader's features as every window computed them before the inputs were cached."""
    obs = observation_mask(sc, observe)[t0:t1]
    pair = obs[:, :, None] & obs[:, None, :] & ~np.eye(sc.num_agents, dtype=bool)
    node_x, edge_x = pipeline.apply(sc.node_features[t0:t1], sc.edge_features[t0:t1])
    return torch.from_numpy(node_x * obs[..., None]), torch.from_numpy(edge_x * pair[..., None])


@pytest.mark.parametrize("features", ["paper", "invariant"])
def test_cached_inputs_equal_the_per_window_features(uneven, toy, features):
    """Windows sliced from the inputs computed once per scenario are bit-identical to the
    features computed window by window, for every window length and start."""
    for ds, observe in ((uneven, "full"), (toy, "from-phase-2")):
        pipeline = fit_pipeline(ds.split("train"), features)
        for sc in ds:
            inputs = scenario_inputs(sc, pipeline, observe)
            n = sc.num_agents
            for window in (1, 7, 20):
                batches = list(WindowLoader([inputs], pipeline, window=window, batch_size=1, observe=observe,
                                            shuffle=False))
                for b, t0 in zip(batches, range(0, sc.num_samples, window)):
                    t1 = min(t0 + window, sc.num_samples)
                    nodes, edges = _per_window(sc, pipeline, observe, t0, t1)
                    assert torch.equal(b.node_features[0, :t1 - t0, :n], nodes)
                    assert torch.equal(b.edge_features[0, :t1 - t0, :n, :n], edges)
            lazily = list(WindowLoader([sc], pipeline, window=20, batch_size=1, observe=observe, shuffle=False))
            cached = list(WindowLoader([inputs], pipeline, window=20, batch_size=1, observe=observe, shuffle=False))
            for x, y in zip(lazily, cached):
                assert torch.equal(x.node_features, y.node_features) and torch.equal(x.edge_features, y.edge_features)


def test_inputs_of_another_pipeline_are_refused(uneven, uneven_paper):
    inputs = scenario_inputs(uneven[0], uneven_paper)
    with pytest.raises(ValueError, match="another pipeline or observation protocol"):
        WindowLoader([inputs], fit_pipeline(uneven.split("train")))
    with pytest.raises(ValueError, match="another pipeline or observation protocol"):
        WindowLoader([inputs], uneven_paper, observe="from-phase-2")
