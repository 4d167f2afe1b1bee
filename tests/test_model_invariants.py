"""Invariants every registered model (and every MR-TGN ablation) must satisfy: causality,
window == step, reset, padding, permutation, no NaN without neighbours, gradient flow."""

from dataclasses import replace

import pytest
import torch

from mrtgn.errors import MrtgnError
from mrtgn.model import MODELS, ModelConfig, build_model
from mrtgn.model.synthetic import synthetic_scenarios

SMALL = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2, num_prototypes=4,
                    window=4, behaviour_window=3, team_dim=4, dropout=0.3,
                    input_features="paper")  # the synthetic windows have the paper's 10 / 11 feature widths

VARIANTS = [(name, {}) for name in MODELS] + [
    ("mr-tgn", {"use_node_memory": False}),
    ("mr-tgn", {"use_attention": False}),
    ("mr-tgn", {"use_team_head": False}),
    ("mr-tgn", {"fuse": "gate", "role_similarity": "dot", "team_score": "bilinear"}),
    ("mr-tgn", {"team_edge_hidden": 4, "team_grad_scale": 0.1}),
]
IDS = [name + "".join(f"-{k}={v}" for k, v in over.items()) for name, over in VARIANTS]


def _model(name, over, seed=0):
    torch.manual_seed(seed)
    return build_model(name, SMALL.replace(**over)).eval()


def _outputs(out):
    """The output tensors to compare, with the agent axis at position 2."""
    items = {"intent": out.intent_logits}
    if out.team_logits is not None:
        items["team"] = out.team_logits
    if out.role_probs is not None:
        items["role"] = out.role_probs
    return items


def _run(model, window, state=None):
    b, n = window.observed.shape[0], window.observed.shape[2]
    state = model.initial_state(b, n) if state is None else state
    with torch.no_grad():
        return model(window, state)


def _assert_close_observed(a, b, observed, atol=1e-5):
    for key in a:
        x, y = a[key], b[key]
        if key == "team":
            pair = observed[..., :, None] & observed[..., None, :]
            assert torch.allclose(x[pair], y[pair], atol=atol), key
        else:
            assert torch.allclose(x[observed], y[observed], atol=atol), key


@pytest.fixture(scope="module")
def window():
    return synthetic_scenarios(2, 5, 11, seed=3, active_fraction=0.75)


@pytest.mark.parametrize("name,over", VARIANTS, ids=IDS)
def test_window_by_window_equals_sample_by_sample(name, over, window):
    model = _model(name, over)
    whole, _ = _run(model, window)
    for step in (1, 4):
        state, pieces = model.initial_state(2, 5), []
        for start in range(0, 11, step):
            out, state = _run(model, window.slice_time(start, start + step), state.detach())
            pieces.append(_outputs(out))
        joined = {k: torch.cat([p[k] for p in pieces], dim=1) for k in pieces[0]}
        _assert_close_observed(_outputs(whole), joined, window.observed)


@pytest.mark.parametrize("name,over", VARIANTS, ids=IDS)
def test_causal_future_inputs_do_not_change_the_past(name, over, window):
    model = _model(name, over)
    base = _outputs(_run(model, window)[0])
    t0 = 5
    gen = torch.Generator().manual_seed(9)
    x, e = window.node_features.clone(), window.edge_features.clone()
    x[:, t0 + 1:] += torch.randn(x[:, t0 + 1:].shape, generator=gen)
    e[:, t0 + 1:] += torch.randn(e[:, t0 + 1:].shape, generator=gen)
    pert = _outputs(_run(model, replace(window, node_features=x, edge_features=e))[0])
    past = window.observed.clone()
    past[:, t0 + 1:] = False
    _assert_close_observed(base, pert, past, atol=1e-6)
    future = window.observed & ~past
    assert not torch.allclose(base["intent"][future], pert["intent"][future], atol=1e-4)


@pytest.mark.parametrize("name,over", VARIANTS, ids=IDS)
def test_scenario_a_then_b_equals_b_alone(name, over):
    model = _model(name, over)
    a = synthetic_scenarios(2, 5, 7, seed=1, active_fraction=0.8)
    b = synthetic_scenarios(2, 5, 7, seed=2, active_fraction=0.8)
    alone, _ = _run(model, b)
    _, state = _run(model, a)
    after_a, _ = _run(model, b, state)                       # b.reset is True
    _assert_close_observed(_outputs(alone), _outputs(after_a), b.observed)
    if name not in ("gat",):                                 # GAT has no state: nothing carries
        carried, _ = _run(model, replace(b, reset=torch.zeros(2, dtype=torch.bool)), state)
        assert not torch.allclose(carried.intent_logits[b.observed], alone.intent_logits[b.observed], atol=1e-4)


def _pad_agents(w, extra, gen):
    """Append ``extra`` padding agents holding garbage features (observed False)."""
    b, t, n = w.observed.shape
    m = n + extra
    x = torch.randn(b, t, m, w.node_features.shape[-1], generator=gen)
    x[:, :, :n] = w.node_features
    e = torch.randn(b, t, m, m, w.edge_features.shape[-1], generator=gen)
    e[:, :, :n, :n] = w.edge_features
    pad = lambda v, fill: torch.cat([v, torch.full((b, t, extra), fill, dtype=v.dtype)], dim=2)
    return replace(w, node_features=x, edge_features=e, observed=pad(w.observed, False),
                   team=pad(w.team, -1), intent=pad(w.intent, -1), phase=pad(w.phase, -1), role=pad(w.role, -1),
                   agent_ids=torch.cat([w.agent_ids, torch.full((b, extra), -1)], dim=1))


@pytest.mark.parametrize("name,over", VARIANTS, ids=IDS)
def test_padding_agents_change_nothing(name, over, window):
    model = _model(name, over)
    base, _ = _run(model, window)
    padded_w = _pad_agents(window, 3, torch.Generator().manual_seed(4))
    padded, _ = _run(model, padded_w)
    n = window.observed.shape[2]
    cut = {k: (v[:, :, :n, :n] if k == "team" else v[:, :, :n]) for k, v in _outputs(padded).items()}
    _assert_close_observed(_outputs(base), cut, window.observed)
    loss_base = model.loss(base, window)[0]
    loss_pad = model.loss(padded, padded_w)[0]
    assert torch.allclose(loss_base, loss_pad, atol=1e-5)


@pytest.mark.parametrize("name,over", VARIANTS, ids=IDS)
def test_permuting_agents_permutes_outputs(name, over, window):
    model = _model(name, over)
    base, _ = _run(model, window)
    perm = torch.tensor([3, 0, 4, 1, 2])
    e = window.edge_features[:, :, perm][:, :, :, perm]
    pw = replace(window, node_features=window.node_features[:, :, perm], edge_features=e,
                 observed=window.observed[:, :, perm], team=window.team[:, :, perm],
                 intent=window.intent[:, :, perm], agent_ids=window.agent_ids[:, perm])
    permuted, _ = _run(model, pw)
    want = {k: (v[:, :, perm][:, :, :, perm] if k == "team" else v[:, :, perm]) for k, v in _outputs(base).items()}
    _assert_close_observed(want, _outputs(permuted), pw.observed)


@pytest.mark.parametrize("name,over", VARIANTS, ids=IDS)
def test_isolated_and_absent_agents_give_finite_outputs_and_gradients(name, over):
    w = synthetic_scenarios(1, 4, 6, seed=5)
    obs = w.observed.clone()
    obs[:, :, 3] = False                     # never seen
    obs[:, 2:4, 1:] = False                  # agent 0 alone at samples 2-3
    obs[:, 5] = False                        # nobody at the last sample
    w = replace(w, observed=obs, node_features=w.node_features * obs[..., None],
                edge_features=w.edge_features * (obs[..., :, None] & obs[..., None, :])[..., None],
                team=torch.where(obs, w.team, -1), intent=torch.where(obs, w.intent, -1))
    model = _model(name, over).train()
    out, _ = model(w, model.initial_state(1, 4))
    for v in _outputs(out).values():
        assert torch.isfinite(v).all()
    loss, parts = model.loss(out, w)
    loss.backward()
    assert torch.isfinite(loss)
    for p in model.parameters():
        assert p.grad is None or torch.isfinite(p.grad).all()


def test_gradients_reach_memory_messages_attention_and_prototypes(window):
    model = _model("mr-tgn", {}).train()
    out, _ = model(window, model.initial_state(2, 5))
    loss, parts = model.loss(out, window)
    assert set(parts) >= {"loss/intent", "loss/team", "loss/role_reg", "role/usage_entropy"}
    loss.backward()
    enc = model.encoder
    for label, module in [("gru", enc.memory.gru), ("message", enc.message), ("node_maps", enc.aggregator.node_maps),
                          ("phi_beh", model.roles.phi_beh), ("team", model.team_head)]:
        grads = [p.grad for p in module.parameters()]
        assert all(g is not None for g in grads) and sum(float(g.abs().sum()) for g in grads) > 0, label
    assert float(enc.aggregator.key_edge.grad.abs().sum()) > 0
    assert model.roles.prototypes.grad is not None and bool((model.roles.prototypes.grad.abs().sum(1) > 0).all())


def test_second_window_backward_after_detach_works(window):
    """Carried state is detached between windows: backward on window 2 must not re-enter window 1."""
    model = _model("mr-tgn", {}).train()
    first, second = window.slice_time(0, 5), window.slice_time(5, 11)
    out, state = model(first, model.initial_state(2, 5))
    model.loss(out, first)[0].backward()
    out, state = model(second, state.detach())
    model.loss(out, second)[0].backward()


def test_registry_resolves_forced_switches_and_rejects_unknown_names():
    assert build_model("tgn").config.use_role_memory is False
    assert build_model("attn-lstm").config.use_team_head is False
    assert build_model("gat").config.use_node_memory is False
    assert build_model("mr-tgn", ModelConfig(use_attention=False)).config.use_attention is False
    with pytest.raises(MrtgnError, match="unknown model"):
        build_model("transformer")


def test_models_without_team_head_decode_no_partition(window):
    for name, over in (("attn-lstm", {}), ("mr-tgn", {"use_team_head": False})):
        model = _model(name, over)
        out, _ = _run(model, window)
        assert out.team_logits is None
        team, intent, prob = model.decode(out, window.observed)
        assert bool((team == -1).all())
        assert torch.equal(intent[window.observed], out.intent_logits.argmax(-1)[window.observed])
        assert bool((intent[~window.observed] == -1).all())
        assert torch.allclose(prob.sum(-1), torch.ones_like(prob[..., 0]))


def test_decode_gives_every_team_member_the_same_intent(window):
    model = _model("mr-tgn", {})
    out, _ = _run(model, window)
    team, intent, prob = model.decode(out, window.observed)
    obs = window.observed
    assert bool((team[~obs] == -1).all()) and bool((team[obs] >= 0).all())
    same = (team[..., :, None] == team[..., None, :]) & obs[..., :, None] & obs[..., None, :]
    diff = (prob[..., :, None, :] - prob[..., None, :, :]).abs().amax(-1)
    assert bool((diff[same] < 1e-6).all())


def test_inference_mode_then_training_in_one_process(window):
    """Cached helpers built under inference_mode (the streaming Predictor) must not break a later
    training step in the same process."""
    from mrtgn.model import aggregation

    aggregation._eye.cache_clear()
    aggregation._off_diagonal.cache_clear()
    model = _model("mr-tgn", {})
    with torch.inference_mode():
        model(window, model.initial_state(2, 5))
    model.train()
    out, _ = model(window, model.initial_state(2, 5))
    model.loss(out, window)[0].backward()


def test_same_seed_same_model_and_outputs(window):
    a, b = _model("mr-tgn", {}, seed=7), _model("mr-tgn", {}, seed=7)
    for (na, pa), (nb, pb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert na == nb and torch.equal(pa, pb)
    oa, ob = _run(a, window)[0], _run(b, window)[0]
    assert torch.equal(oa.intent_logits, ob.intent_logits) and torch.equal(oa.team_logits, ob.team_logits)


def test_intent_pools_over_the_predicted_soft_teams_in_training_and_eval(window):
    from mrtgn.model.heads import team_pool

    model = _model("mr-tgn", {"dropout": 0.0}).train()
    obs = window.observed
    for mode in ("train", "eval"):
        model.train(mode == "train")
        out, _ = model(window, model.initial_state(2, 5))
        soft = model.intent_head(team_pool(out.embeddings, torch.sigmoid(out.team_logits), obs))
        assert torch.allclose(out.intent_logits[obs], soft[obs], atol=1e-6)


@pytest.mark.parametrize("through", [True, False])
def test_team_loss_reaches_the_encoder_only_when_allowed(through, window):
    model = _model("mr-tgn", {"team_grad_scale": 1.0 if through else 0.0, "team_head_hidden": 6, "intent_loss_weight": 0.0,
                              "role_loss_weight": 0.0, "role_balance_weight": 0.0}).train()
    out, _ = model(window, model.initial_state(2, 5))
    model.loss(out, window)[0].backward()
    encoder = sum(float(p.grad.abs().sum()) for p in model.encoder.parameters() if p.grad is not None)
    assert (encoder > 0) == through
    assert float(model.team_head.proj[0].weight.grad.abs().sum()) > 0      # the head itself always learns


def test_team_grad_scale_scales_the_encoder_gradient_and_nothing_else(window):
    """Only the team loss: scale s gives s times the encoder gradient of s = 1, the same team
    head gradient and the same forward values (eval mode, so dropout draws nothing)."""
    grads = {}
    for scale in (1.0, 0.25):
        torch.manual_seed(0)
        model = _model("mr-tgn", {"team_grad_scale": scale, "team_head_hidden": 6, "intent_loss_weight": 0.0,
                                  "role_loss_weight": 0.0, "role_balance_weight": 0.0}).eval()
        out, _ = model(window, model.initial_state(2, 5))
        model.loss(out, window)[0].backward()
        grads[scale] = (out.team_logits.detach(),
                        torch.cat([p.grad.flatten() for p in model.encoder.parameters() if p.grad is not None]),
                        torch.cat([p.grad.flatten() for p in model.team_head.parameters()]))
    (logits1, enc1, head1), (logits_s, enc_s, head_s) = grads[1.0], grads[0.25]
    assert torch.equal(logits1, logits_s)
    assert float(enc1.abs().sum()) > 0
    assert torch.allclose(enc_s, 0.25 * enc1, rtol=1e-4, atol=1e-7)
    assert torch.allclose(head_s, head1, rtol=1e-5, atol=1e-7)


def test_team_grad_scale_outside_unit_interval_is_refused():
    with pytest.raises(MrtgnError, match="team_grad_scale"):
        ModelConfig(team_grad_scale=1.5)


def test_intent_loss_stays_out_of_the_team_head(window):
    """The soft pool's weights are detached: without the team loss the team head gets no gradient."""
    model = _model("mr-tgn", {"team_loss_weight": 0.0}).train()
    out, _ = model(window, model.initial_state(2, 5))
    model.loss(out, window)[0].backward()
    grad = sum(float(p.grad.abs().sum()) for p in model.team_head.proj.parameters() if p.grad is not None)
    assert grad == 0
    assert sum(float(p.grad.abs().sum()) for p in model.encoder.parameters() if p.grad is not None) > 0


def test_balance_regulariser_spreads_collapsed_prototypes():
    """All agents start on one prototype; minimising the usage regulariser alone spreads them
    (the regulariser's gradient reaches the unused prototypes too)."""
    from mrtgn.model.losses import prototype_usage_entropy, role_balance_penalty
    from mrtgn.model.roles import MetaRoleModule

    torch.manual_seed(0)
    role = MetaRoleModule(3, 8, 4, window=2, similarity="cosine", temperature=0.1, fuse="concat")
    v = torch.randn(8)
    z = v.abs() + 0.3 * torch.randn(40, 8)                    # every agent points roughly along |v|
    d = torch.randn(40, 3)
    with torch.no_grad():
        role.prototypes[0] = v.abs()
    mask = torch.ones(40, dtype=torch.bool)
    before = float(prototype_usage_entropy(role(z, d)[1].detach(), mask))
    opt = torch.optim.Adam([role.prototypes], lr=0.05)
    for _ in range(40):
        loss = role_balance_penalty(role(z, d)[1], mask)
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = float(prototype_usage_entropy(role(z, d)[1].detach(), mask))
    assert before < 0.3 and after > before + 0.5


def test_memory_of_unobserved_agents_is_untouched():
    w = synthetic_scenarios(1, 4, 6, seed=8)
    obs = w.observed.clone()
    obs[:, :, 3] = False                                        # never observed
    obs[:, 3:, 2] = False                                       # leaves after sample 2
    w = replace(w, observed=obs)
    model = _model("tgn", {})
    _, early = _run(model, w.slice_time(0, 4))                  # memory updated at samples 1..3
    _, late = _run(model, w.slice_time(4, 6), early)
    assert float(late["memory"][0, 3].abs().sum()) == 0.0 and not bool(late["pending_mask"][0, 3])
    assert torch.equal(late["memory"][0, 2], early["memory"][0, 2])   # absent since sample 3
    assert not torch.equal(late["memory"][0, 0], early["memory"][0, 0])


@pytest.mark.parametrize("name", list(MODELS))
def test_window_with_nobody_observed(name):
    """A window of pure time padding (past every scenario's end) runs, gives finite outputs and
    a zero loss with a usable backward."""
    w = synthetic_scenarios(2, 3, 4, seed=2)
    w = replace(w, observed=torch.zeros_like(w.observed), valid_time=torch.zeros_like(w.valid_time))
    model = _model(name, {}).train()
    out, _ = model(w, model.initial_state(2, 3))
    assert torch.isfinite(out.intent_logits).all()
    loss, _ = model.loss(out, w)
    loss.backward()
    assert float(loss.detach()) == 0.0


def test_lone_agent_keeps_memory_and_pending_messages_until_it_interacts_again():
    w = synthetic_scenarios(1, 3, 5, seed=9)
    obs = torch.ones(1, 5, 3, dtype=torch.bool)
    obs[:, 2:4, 1:] = False                                     # agent 0 alone at samples 2, 3
    w = replace(w, observed=obs)
    model = _model("tgn", {})
    _, s2 = _run(model, w.slice_time(0, 2))
    _, s4 = _run(model, w.slice_time(2, 4), s2)
    assert torch.equal(s4["memory"][0, 0], s2["memory"][0, 0])
    assert torch.equal(s4["pending"][0, 0], s2["pending"][0, 0]) and bool(s4["pending_mask"][0, 0])
    _, s5 = _run(model, w.slice_time(4, 5), s4)
    with torch.no_grad():
        want = model.encoder.memory.gru(s2["pending"][0, :1], s2["memory"][0, :1])[0]
    assert torch.allclose(s5["memory"][0, 0], want, atol=1e-6)
