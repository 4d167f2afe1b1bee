"""Hard partitions from hand-made probability matrices; losses against hand-computed values."""

import dataclasses
import math
from types import SimpleNamespace

import pytest
import numpy as np
import torch
import torch.nn.functional as F

from mrtgn.model.decode import PARTITIONERS, partition_average_linkage, partition_components, same_team_matrix
from mrtgn.model.losses import intent_loss, prototype_usage_entropy, role_balance_penalty, team_loss, total_loss
from mrtgn.errors import MrtgnError
from mrtgn.model.config import ModelConfig


def _prob(n, groups, p_in=0.9, p_out=0.1):
    prob = torch.full((n, n), p_out)
    for g in groups:
        for i in g:
            for j in g:
                prob[i, j] = p_in
    return prob


@pytest.mark.parametrize("method", sorted(PARTITIONERS))
def test_partition_recovers_hand_made_teams(method):
    prob = _prob(6, [(0, 3), (1, 4, 5), (2,)])
    labels = PARTITIONERS[method](prob, torch.ones(6, dtype=torch.bool), 0.5)
    assert labels.tolist() == [0, 1, 2, 0, 1, 1]          # numbered by the lowest slot of each team


@pytest.mark.parametrize("method", sorted(PARTITIONERS))
def test_partition_skips_unobserved_and_batches(method):
    prob = torch.stack([_prob(4, [(0, 1, 2, 3)]), _prob(4, [(0, 2), (1, 3)])])  # (2, 4, 4)
    observed = torch.tensor([[True, False, True, True], [True, True, True, True]])
    labels = PARTITIONERS[method](prob, observed, 0.5)
    assert labels.tolist() == [[0, -1, 0, 0], [0, 1, 0, 1]]


def test_components_chain_but_average_linkage_does_not():
    """0-1 and 1-2 strongly linked, 0-2 not: components chains them into one team, average
    linkage keeps the two-member team and leaves the third apart when the mean link is weak."""
    prob = torch.tensor([[1.0, 0.9, 0.0], [0.9, 1.0, 0.55], [0.0, 0.55, 1.0]])
    observed = torch.ones(3, dtype=torch.bool)
    assert partition_components(prob, observed, 0.5).tolist() == [0, 0, 0]
    assert partition_average_linkage(prob, observed, 0.5).tolist() == [0, 0, 1]


def _scipy_average_linkage(prob, observed, threshold):
    """Reference: scipy's average linkage + fcluster at distance 1 - threshold, labels 0..M-1
    numbered by each team's lowest slot, -1 unobserved."""
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    p = (0.5 * (prob + prob.T)).double().numpy()
    idx = np.flatnonzero(observed.numpy())
    labels = np.full(observed.shape[0], -1)
    if idx.size == 1:
        labels[idx] = 0
    if idx.size < 2:
        return labels.tolist()
    dist = 1.0 - p[np.ix_(idx, idx)]
    np.fill_diagonal(dist, 0.0)
    cluster = fcluster(linkage(squareform(dist, checks=False), method="average"), t=1.0 - threshold,
                       criterion="distance")
    order = {c: k for k, c in enumerate(dict.fromkeys(cluster))}   # first appearance = lowest slot
    labels[idx] = [order[c] for c in cluster]
    return labels.tolist()


def test_average_linkage_equals_scipy_on_random_batches():
    """The batched torch UPGMA gives scipy's flat clusters at every threshold, with masks."""
    from mrtgn.model.decode import average_linkage_cuts

    gen = torch.Generator().manual_seed(0)
    n = 9
    # block structure plus noise, so there are teams to find and near-ties to break
    team = torch.randint(0, 4, (3, 4, n), generator=gen)
    prob = 0.6 * (team[..., :, None] == team[..., None, :]) + 0.4 * torch.rand(3, 4, n, n, generator=gen)
    observed = torch.rand(3, 4, n, generator=gen) > 0.2
    observed[0, 0] = False                                    # an empty sample
    observed[0, 1] = torch.arange(n) == 3                     # a lone agent
    thresholds = (0.3, 0.5, 0.65, 0.8, 0.95)
    cuts = average_linkage_cuts(prob, observed, thresholds)
    checked = 0
    for t, labels in zip(thresholds, cuts):
        assert labels.shape == (3, 4, n)
        for b in range(3):
            for l in range(4):
                assert labels[b, l].tolist() == _scipy_average_linkage(prob[b, l], observed[b, l], t)
                checked += len(set(labels[b, l].tolist()) - {-1}) > 1
    assert checked > 20                                       # most samples have several teams


def test_average_linkage_never_merges_two_separated_cliques():
    """Two cliques at P = 0.9 inside, 0.2 across but one cross pair at 0.7: components joins them
    at 0.5; average linkage closes each clique first (height 0.1) and then sees the mean cross
    distance (0.3 + 15 x 0.8) / 16 = 0.77 > 0.5, so it keeps them apart."""
    prob = torch.full((8, 8), 0.2)
    prob[:4, :4] = prob[4:, 4:] = 0.9
    prob[0, 4] = prob[4, 0] = 0.7
    observed = torch.ones(8, dtype=torch.bool)
    assert partition_average_linkage(prob, observed, 0.5).tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    assert partition_components(prob, observed, 0.5).tolist() == [0] * 8


def test_components_uses_the_symmetrised_probability_and_long_chains():
    n = 9                                                     # a path 0-1-...-8 needs log2 closure steps
    prob = torch.zeros(n, n)
    for i in range(n - 1):
        prob[i, i + 1] = 0.8                                  # only one triangle: mean 0.4 < 0.5
    assert partition_components(prob, torch.ones(n, dtype=torch.bool), 0.5).tolist() == list(range(n))
    prob = prob + prob.T
    assert partition_components(prob, torch.ones(n, dtype=torch.bool), 0.5).tolist() == [0] * n


def test_same_team_matrix():
    m = same_team_matrix(torch.tensor([0, 1, 0, -1]))
    assert m.tolist() == [[1, 0, 1, 0], [0, 1, 0, 0], [1, 0, 1, 0], [0, 0, 0, 0]]


def test_intent_loss_is_mean_over_labelled_observed():
    logits = torch.tensor([[[[2.0, 0.0], [0.0, 1.0], [5.0, 5.0]]]])           # (1, 1, 3, 2)
    intent = torch.tensor([[[0, 1, -1]]])
    mask = torch.tensor([[[True, True, True]]])
    want = 0.5 * (-F.log_softmax(torch.tensor([2.0, 0.0]), 0)[0] - F.log_softmax(torch.tensor([0.0, 1.0]), 0)[1])
    assert torch.allclose(intent_loss(logits, intent, mask), want)
    assert float(intent_loss(logits, intent, torch.zeros_like(mask))) == 0.0


def test_role_loss_is_cross_entropy_outside_phase_1_and_weighted():
    """Two agents: the phase-1 one is left out of the role loss, the phase-2 one scores
    -log softmax(role logits)[role]; the total adds role_loss_weight times that."""
    cfg = ModelConfig(role_loss_weight=0.5)
    role_logits = torch.zeros(1, 1, 2, 9)
    role_logits[0, 0, 1, 3] = 2.0
    out = SimpleNamespace(intent_logits=torch.zeros(1, 1, 2, 5), team_logits=None, role_probs=None,
                          aux_loss=torch.tensor(0.0), role_logits=role_logits)
    window = SimpleNamespace(observed=torch.ones(1, 1, 2, dtype=torch.bool), valid_time=torch.ones(1, 1, dtype=torch.bool),
                             intent=torch.tensor([[[0, 0]]]), team=torch.tensor([[[0, 0]]]),
                             role=torch.tensor([[[5, 3]]]), phase=torch.tensor([[[1, 2]]]))
    total, parts = total_loss(cfg, out, window)
    want = -float(F.log_softmax(role_logits[0, 0, 1], 0)[3])
    assert math.isclose(float(parts["loss/role"]), want, rel_tol=1e-6)
    assert math.isclose(float(total), math.log(5) + 0.5 * want, rel_tol=1e-6)


def test_team_loss_is_class_balanced():
    # 3 agents, teams [0, 0, 1]: ordered pairs i != j: 2 same-team, 4 different-team
    logits = torch.tensor([[0.0, 2.0, -1.0], [2.0, 0.0, 0.5], [-1.0, 0.5, 0.0]])[None, None]
    team = torch.tensor([[[0, 0, 1]]])
    mask = torch.ones(1, 1, 3, dtype=torch.bool)
    bce = lambda x, y: float(F.binary_cross_entropy_with_logits(torch.tensor(x), torch.tensor(y)))
    pos = bce(2.0, 1.0)
    neg = (2 * bce(-1.0, 0.0) + 2 * bce(0.5, 0.0)) / 4
    assert math.isclose(float(team_loss(logits, team, mask)), 0.5 * pos + 0.5 * neg, rel_tol=1e-6)
    # one team only: the mean over the same-team pairs alone
    assert math.isclose(float(team_loss(logits, torch.tensor([[[0, 0, 0]]]), mask)),
                        (2 * bce(2.0, 1.0) + 2 * bce(-1.0, 1.0) + 2 * bce(0.5, 1.0)) / 6, rel_tol=1e-6)
    assert float(team_loss(logits, team, torch.tensor([[[True, False, False]]]))) == 0.0


def test_prototype_usage_entropy_and_penalty():
    uniform = torch.full((2, 3, 4), 0.25)
    mask = torch.ones(2, 3, dtype=torch.bool)
    assert math.isclose(float(prototype_usage_entropy(uniform, mask)), math.log(4), rel_tol=1e-6)
    collapsed = torch.zeros(2, 3, 4)
    collapsed[..., 1] = 1.0
    assert math.isclose(float(role_balance_penalty(collapsed, mask)), math.log(4), rel_tol=1e-5)
    assert float(role_balance_penalty(collapsed, torch.zeros_like(mask))) == 0.0
    # two agents on different one-hot prototypes, an unobserved third ignored: H = log 2
    probs = torch.eye(4)[[0, 1, 1]][None]
    assert math.isclose(float(prototype_usage_entropy(probs, torch.tensor([[True, True, False]]))), math.log(2),
                        rel_tol=1e-6)


def test_total_loss_weights_parts():
    cfg = ModelConfig(intent_loss_weight=2.0, team_loss_weight=0.5)
    out = SimpleNamespace(intent_logits=torch.zeros(1, 1, 2, 5), team_logits=torch.zeros(1, 1, 2, 2),
                          role_probs=None, aux_loss=torch.tensor(0.25), role_logits=None)
    window = SimpleNamespace(observed=torch.ones(1, 1, 2, dtype=torch.bool), valid_time=torch.ones(1, 1, dtype=torch.bool),
                             intent=torch.tensor([[[0, 3]]]), team=torch.tensor([[[0, 1]]]))
    total, parts = total_loss(cfg, out, window)
    assert math.isclose(float(parts["loss/intent"]), math.log(5), rel_tol=1e-6)
    assert math.isclose(float(parts["loss/team"]), math.log(2), rel_tol=1e-6)
    assert math.isclose(float(total), 2 * math.log(5) + 0.5 * math.log(2) + 0.25, rel_tol=1e-6)


def test_the_role_head_is_a_linear_map_of_h_and_trains():
    from mrtgn.labels import ROLE_NAMES
    from mrtgn.model.registry import build_model
    from mrtgn.model.synthetic import synthetic_scenarios

    torch.manual_seed(0)
    model = build_model("mr-tgn", ModelConfig(embed_dim=8, memory_dim=8, message_dim=8,
                                              num_heads=2, num_prototypes=4, window=4, behaviour_window=3,
                                              team_dim=4, input_features="paper"))
    linear = model.role_head
    assert isinstance(linear, torch.nn.Linear) and (linear.in_features, linear.out_features) == (8, len(ROLE_NAMES))
    assert build_model("mr-tgn", ModelConfig(role_loss_weight=0.0)).role_head is None
    window = synthetic_scenarios(2, 5, 4, seed=0)
    window = dataclasses.replace(window, role=torch.randint(0, len(ROLE_NAMES), window.team.shape),
                                 phase=torch.full_like(window.team, 2))     # labelled, outside phase 1
    out, _ = model(window, model.initial_state(2, 5))
    assert out.role_logits.shape == (2, 4, 5, len(ROLE_NAMES))
    loss, parts = model.loss(out, window)
    loss.backward()
    assert parts["loss/role"] > 0 and model.role_head.weight.grad.abs().sum() > 0


@pytest.mark.parametrize("threshold", [0.3, 0.5, 0.7, 0.85])
def test_dense_average_linkage_equals_the_batched_one(threshold):
    """The Predictor's one-sample decoders (numpy; average linkage: components first, UPGMA
    inside the big ones) give the batched decoders' labels, on samples where components chain
    teams."""
    from mrtgn.model.decode import DENSE_PARTITIONERS

    gen = torch.Generator().manual_seed(1)
    n = 14
    chained = 0
    for _ in range(30):
        team = torch.randint(0, 5, (n,), generator=gen)
        same = team[:, None] == team[None, :]
        prob = torch.where(same, 0.6 + 0.4 * torch.rand(n, n, generator=gen), 0.5 * torch.rand(n, n, generator=gen))
        stray = torch.randint(0, n, (2, 4), generator=gen)            # four strong cross-team links
        prob[stray[0], stray[1]] = 0.7 + 0.3 * torch.rand(4, generator=gen)
        observed = torch.ones(n, dtype=torch.bool)
        want = partition_average_linkage(prob, observed, threshold)
        assert DENSE_PARTITIONERS["average-linkage"](prob.numpy(), threshold).tolist() == want.tolist()
        assert DENSE_PARTITIONERS["components"](prob.numpy(), threshold).tolist() == \
            partition_components(prob, observed, threshold).tolist()
        chained += not torch.equal(partition_components(prob, observed, threshold), want)
    assert chained > 5                                          # the refinement step was exercised


def test_dense_average_linkage_equals_the_batched_one_on_one_big_chain_and_ties():
    """The one-sample UPGMA (in-place rows, members in lists) merges exactly as the batched torch
    loop: every agent in one chained component (a random model's case), and probabilities on a
    0.1 grid, where equal distances make the float rounding of the merged rows decide the order
    of merges (a merged row computed as a weighted sum of weights n_a / n instead of
    (n_a D_a + n_b D_b) / n fails here)."""
    from mrtgn.model.decode import DENSE_PARTITIONERS

    gen = torch.Generator().manual_seed(0)
    observed = torch.ones(30, dtype=torch.bool)
    merges = 0
    for k in range(40):
        chain = 0.45 + 0.3 * torch.rand(30, 30, generator=gen)            # one component, not a clique
        grid = torch.round(torch.rand(30, 30, generator=gen) * 10) / 10  # ties
        for prob, threshold in [(chain, 0.5)] + [(grid, t) for t in (0.3, 0.4, 0.5, 0.6)]:
            want = partition_average_linkage(prob, observed, threshold)
            assert DENSE_PARTITIONERS["average-linkage"](prob.numpy(), threshold).tolist() == want.tolist()
            merges += 30 - int(want.max()) - 1
    assert merges > 2000                                                  # many merges per sample
