"""Model parts against the paper's equations written out naively (loops, explicit concatenations)."""

import math

import pytest
import numpy as np
import torch

from mrtgn.errors import MrtgnError
from mrtgn.model.config import ModelConfig
from mrtgn.model.aggregation import (
    CausalWindowAttention,
    EdgeEncoder,
    MeanAggregation,
    TemporalAttention,
    causal_conv_window,
    pair_mask,
)
from mrtgn.model.heads import TeamHead, pair_logits, team_pool
from mrtgn.model.memory import MessageFunction, NodeMemory
from mrtgn.model.roles import Fuse, MetaRoleModule, behaviour_descriptor
from mrtgn.model.state import RecurrentState, StateSpec


def _node_maps(agg):
    """(W_Q, b_Q), (W_V node part, b_V), (W_K node part, b_K) out of the fused node projection."""
    d = agg.embed_dim
    w, b = agg.node_maps.weight, agg.node_maps.bias
    return [(w[k * d:(k + 1) * d], b[k * d:(k + 1) * d]) for k in range(agg.num_node_maps)]


def _reference_attention(att: TemporalAttention, c, e, mask):
    """Paper eqs: q = W_Q c_i; k_ij = W_K [c_j || g_ij] + b_K; v_ij = W_V [c_j || g_ij] + b_V;
    softmax over neighbours; z = sum alpha v + q per head; heads concatenated. Loops over i, j,
    heads."""
    b, n, _ = c.shape
    h, dk = att.num_heads, att.head_dim
    (wq, bq), (wvn, bv), (wkn, bk) = _node_maps(att)
    w_k = torch.cat([wkn, att.key_edge], dim=1)                         # W_K acting on [c || g]
    w_v = torch.cat([wvn, att.value_edge], dim=1)
    z = torch.zeros(b, n, h * dk)
    for bi in range(b):
        for i in range(n):
            q = wq @ c[bi, i] + bq
            neigh = [j for j in range(n) if mask[bi, i, j]]
            for k in range(h):
                sl = slice(k * dk, (k + 1) * dk)
                out = q[sl].clone()
                if neigh:
                    keys, vals = [], []
                    for j in neigh:
                        cg = torch.cat([c[bi, j], att.edge_encoder(e[bi, i, j])])
                        keys.append(w_k[sl] @ cg + bk[sl])
                        vals.append(w_v[sl] @ cg + bv[sl])
                    scores = torch.stack([q[sl] @ kk for kk in keys]) / math.sqrt(dk)
                    alpha = torch.softmax(scores, 0)
                    out = out + sum(a * v for a, v in zip(alpha, vals))
                z[bi, i, sl] = out
    return z


def test_temporal_attention_matches_paper_equations():
    torch.manual_seed(0)
    enc = EdgeEncoder(3, 6)
    att = TemporalAttention(5, enc, 8, 2)
    c, e = torch.randn(2, 4, 5), torch.randn(2, 4, 4, 3)
    observed = torch.tensor([[True, True, True, False], [True, False, True, True]])
    mask = pair_mask(observed)
    got = att(c, e, mask)
    want = _reference_attention(att, c, e, mask)
    assert torch.allclose(got[observed], want[observed], atol=1e-5)


def test_attention_uses_the_attending_agents_view_of_the_edge():
    """Agent i's output depends on e[i, j] (its own row) and not on e[j, i]."""
    torch.manual_seed(1)
    att = TemporalAttention(4, EdgeEncoder(3, 4), 8, 2)
    c, e = torch.randn(1, 3, 4), torch.randn(1, 3, 3, 3)
    mask = pair_mask(torch.ones(1, 3, dtype=torch.bool))
    base = att(c, e, mask)
    e2 = e.clone()
    e2[0, 1, 0] += 5.0                                  # edge 1 -> 0 only
    out = att(c, e2, mask)
    assert torch.allclose(out[0, 0], base[0, 0]) and torch.allclose(out[0, 2], base[0, 2])
    assert not torch.allclose(out[0, 1], base[0, 1])


def test_isolated_agent_gets_its_query_and_no_nan():
    torch.manual_seed(2)
    for cls in (TemporalAttention, MeanAggregation):
        att = cls(4, EdgeEncoder(3, 4), 8, 2)
        c, e = torch.randn(1, 3, 4, requires_grad=True), torch.randn(1, 3, 3, 3)
        observed = torch.tensor([[True, False, False]])  # agent 0 alone
        z = att(c, e, pair_mask(observed))
        (wq, bq) = _node_maps(att)[0]
        assert torch.allclose(z[0, 0], wq @ c[0, 0] + bq)
        z[0, 0].sum().backward()
        assert torch.isfinite(c.grad).all()


def test_mean_aggregation_is_uniform_average_of_values():
    torch.manual_seed(3)
    agg = MeanAggregation(4, EdgeEncoder(3, 4), 4, 1)
    c, e = torch.randn(1, 3, 4), torch.randn(1, 3, 3, 3)
    mask = pair_mask(torch.ones(1, 3, dtype=torch.bool))
    z = agg(c, e, mask)
    (wq, bq), (wvn, bv) = _node_maps(agg)
    w_v = torch.cat([wvn, agg.value_edge], dim=1)
    vals = [w_v @ torch.cat([c[0, j], agg.edge_encoder(e[0, 0, j])]) + bv for j in (1, 2)]
    assert torch.allclose(z[0, 0], wq @ c[0, 0] + bq + 0.5 * (vals[0] + vals[1]), atol=1e-6)


def test_message_function_is_mean_of_mlp_over_senders():
    torch.manual_seed(4)
    fn = MessageFunction(6, 3, 5)
    z, e = torch.randn(1, 4, 6), torch.randn(1, 4, 4, 3)
    observed = torch.tensor([[True, True, False, True]])
    msg, has = fn(z, e, pair_mask(observed))
    w_s, w_r = fn.nodes.weight.split(5)
    b_1 = fn.nodes.bias[:5] + fn.nodes.bias[5:]
    w1 = torch.cat([w_s, w_r, fn.edge.weight], dim=1)                   # MLP_m's first layer on [z_u || z_i || e_ui]
    for i in (0, 1, 3):
        senders = [u for u in (0, 1, 3) if u != i]
        ms = [fn.out(torch.relu(w1 @ torch.cat([z[0, u], z[0, i], e[0, u, i]]) + b_1)) for u in senders]
        assert torch.allclose(msg[0, i], sum(ms) / len(ms), atol=1e-5)
    assert has.tolist() == [[True, True, False, True]]


def test_node_memory_changes_only_nodes_with_messages():
    torch.manual_seed(5)
    mem = NodeMemory(3, 4)
    memory, pending = torch.randn(1, 3, 4), torch.randn(1, 3, 3)
    pending_mask = torch.tensor([[True, False, True]])
    interacting = torch.tensor([[True, True, False]])
    out = mem(memory, pending, pending_mask, interacting)
    assert not torch.allclose(out[0, 0], memory[0, 0])
    assert torch.equal(out[0, 1], memory[0, 1]) and torch.equal(out[0, 2], memory[0, 2])
    assert torch.allclose(out[0, 0], mem.gru(pending[0, :1], memory[0, :1])[0])


def test_behaviour_descriptor_hand_values():
    diffs = torch.tensor([[1.0, -2.0], [3.0, 4.0], [100.0, 100.0]])
    valid = torch.tensor([True, True, False])
    assert torch.allclose(behaviour_descriptor(diffs, valid), torch.tensor([2.0, 1.0]))
    assert torch.equal(behaviour_descriptor(diffs, torch.zeros(3, dtype=torch.bool)), torch.zeros(2))


def test_role_descriptors_are_sliding_means_of_consecutive_differences():
    role = MetaRoleModule(1, 4, 3, window=2, similarity="cosine",
                          temperature=0.5, fuse="concat")
    x = torch.tensor([0.0, 1.0, 3.0, 6.0, 10.0]).view(1, 5, 1, 1)          # B=1, L=5, N=1, F=1
    observed = torch.tensor([True, True, False, True, True]).view(1, 5, 1)
    st = RecurrentState.zeros(MetaRoleModule.state_specs(1, 2), 1, 1)
    d, *_ = role.descriptors(x, observed, st["beh_last_x"], st["beh_last_obs"], st["beh_hist"],
                             st["beh_hist_valid"])
    # valid differences: t=1: 1; t=2 none (unobserved); t=3 none (t=2 unobserved); t=4: 4
    assert d.flatten().tolist() == [0.0, 1.0, 1.0, 0.0, 4.0]


def test_role_assignment_equations():
    torch.manual_seed(6)
    role = MetaRoleModule(2, 4, 3, window=2, similarity="cosine",
                          temperature=0.5, fuse="sum")
    z, d = torch.randn(5, 4), torch.randn(5, 2)
    h, alpha = role(z, d)
    b = z * torch.sigmoid(role.gate(role.phi_beh(d)))
    sim = torch.stack([torch.cosine_similarity(b, r[None], dim=-1) for r in role.prototypes], dim=-1)
    want_alpha = torch.softmax(sim / 0.5, dim=-1)
    assert torch.allclose(alpha, want_alpha, atol=1e-6)
    assert torch.allclose(h, z + want_alpha @ role.prototypes, atol=1e-6)


@pytest.mark.parametrize("kind", ["concat", "sum", "gate"])
def test_fuse_shapes_soft_form_and_gate_interpolates(kind):
    fuse = Fuse(4, kind)
    z, r = torch.randn(3, 4), torch.randn(3, 4)
    out = fuse(z, r)
    assert out.shape == (3, 4)
    alpha, protos = torch.softmax(torch.randn(3, 5), -1), torch.randn(5, 4)
    assert torch.allclose(fuse.soft(z, alpha, fuse.constants(protos)), fuse(z, alpha @ protos), atol=1e-6)
    if kind == "gate":
        lo, hi = torch.minimum(z, r), torch.maximum(z, r)
        assert bool(((out >= lo - 1e-6) & (out <= hi + 1e-6)).all())


@pytest.mark.parametrize("kind", ["distance", "bilinear"])
def test_team_head_is_symmetric(kind):
    head = TeamHead(6, 4, kind)
    logits = head(torch.randn(2, 5, 6))
    assert torch.allclose(logits, logits.transpose(-1, -2), atol=1e-5)


def test_team_head_edge_term_hand_values():
    """With the edge term the logits are the node score plus (g(e_ij) + g(e_ji)) / 2, exactly:
    g(e) = relu(e) summed (unit weights), so e_01 = 2, e_10 = 0 adds 1 to both l_01 and l_10."""
    head = TeamHead(3, 2, "distance", edge_dim=1, edge_hidden=1)
    with torch.no_grad():
        head.edge[0].weight.fill_(1.0), head.edge[0].bias.zero_(), head.edge[2].weight.fill_(1.0), head.edge[2].bias.zero_()
    z = torch.randn(3, 3)
    e = torch.zeros(3, 3, 1)
    e[0, 1, 0], e[2, 1, 0] = 2.0, 4.0
    base = pair_logits(head.proj(z), head.beta, "distance")
    added = head(z, e) - base
    assert torch.allclose(added, torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 2.0], [0.0, 2.0, 0.0]]), atol=1e-6)
    with torch.no_grad():                                              # the streaming (numpy) closure agrees
        np.testing.assert_allclose(head.plan()(z.numpy(), e.numpy()), head(z, e).numpy(), atol=1e-6)
        plain = TeamHead(3, 2, "distance")                             # no edge term: e is not read
        assert plain.edge is None and torch.equal(plain(z, e), plain(z))
        np.testing.assert_allclose(plain.plan()(z.numpy(), e.numpy()), plain(z).numpy(), atol=1e-6)


def test_team_pool_hand_values():
    h = torch.tensor([[1.0], [3.0], [10.0]])
    w = torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.5, 0.0]])
    observed = torch.tensor([True, True, True])
    u = team_pool(h, w, observed)
    assert u.flatten().tolist() == [2.0, 2.0, (0.5 + 1.5 + 10.0) / 2.0]
    u = team_pool(h, w, torch.tensor([True, False, True]))      # unobserved mates are ignored
    assert u.flatten()[[0, 2]].tolist() == [1.0, (0.5 + 10.0) / 1.5]


def test_causal_conv_window_equals_whole_sequence_conv():
    torch.manual_seed(7)
    conv = torch.nn.Conv1d(2, 3, 3)
    x = torch.randn(1, 1, 7, 2)
    whole = conv(torch.cat([torch.zeros(1, 2, 2), x[0].transpose(1, 2)], dim=2)).transpose(1, 2)
    hist = torch.zeros(1, 1, 2, 2)
    parts = []
    for a, b in ((0, 3), (3, 4), (4, 7)):
        y, hist = causal_conv_window(conv, hist, x[:, :, a:b])
        parts.append(y)
    assert torch.allclose(torch.cat(parts, dim=2)[0], whole, atol=1e-6)


def test_causal_window_attention_sees_only_its_window():
    torch.manual_seed(8)
    att = CausalWindowAttention(4, 2, window=3, positional=True)
    seq, valid = torch.randn(1, 1, 6, 4), torch.ones(1, 1, 6, dtype=torch.bool)
    out = att(seq, valid, 4)                                   # queries at positions 2..5
    seq2 = seq.clone()
    seq2[0, 0, 0] += 10.0                                      # outside every window but the first
    out2 = att(seq2, valid, 4)
    assert torch.allclose(out[0, 0, 1:], out2[0, 0, 1:]) and not torch.allclose(out[0, 0, 0], out2[0, 0, 0])
    seq3 = seq.clone()
    seq3[0, 0, 5] += 10.0                                      # the future of queries 0..2
    assert torch.allclose(att(seq3, valid, 4)[0, 0, :3], out[0, 0, :3])


def test_state_reset_detach_pad():
    st = RecurrentState.zeros({"m": StateSpec((2,)), "f": StateSpec((), torch.bool)}, 2, 3)
    st = st.replace(m=torch.ones(2, 3, 2, requires_grad=True) * 2, f=torch.ones(2, 3, dtype=torch.bool))
    r = st.reset(torch.tensor([True, False]))
    assert r["m"][0].abs().sum() == 0 and bool((r["m"][1] == 2).all())
    assert not r["f"][0].any() and r["f"][1].all()
    assert not st.detach()["m"].requires_grad
    p = st.pad_agents(5)
    assert p["m"].shape == (2, 5, 2) and p["m"][:, 3:].abs().sum() == 0 and not p["f"][:, 3:].any()
    assert st.select_agents(torch.tensor([2, 0]))["m"].shape == (2, 2, 2)


def test_config_validation_names_the_field():
    with pytest.raises(MrtgnError, match="embed_dim"):
        ModelConfig(embed_dim=30, num_heads=4)
    with pytest.raises(MrtgnError, match="fuse"):
        ModelConfig(fuse="product")
    with pytest.raises(MrtgnError, match="dropout"):
        ModelConfig(dropout=1.5)
    assert ModelConfig().head_dim == 8


def test_sliding_descriptor_equals_per_window_descriptor():
    from mrtgn.model.roles import sliding_behaviour_descriptor

    gen = torch.Generator().manual_seed(10)
    valid = torch.rand(2, 3, 9, generator=gen) < 0.7
    seq = torch.randn(2, 3, 9, 4, generator=gen) * valid[..., None]
    got = sliding_behaviour_descriptor(seq, valid, 4)                  # windows ending at 4..8
    want = torch.stack([behaviour_descriptor(seq[:, :, l + 1:l + 5], valid[:, :, l + 1:l + 5])
                        for l in range(5)], dim=2)
    assert torch.allclose(got, want, atol=1e-6)


def test_bounded_softmax_equals_softmax():
    from mrtgn.model.roles import bounded_softmax, bounded_softmax_np

    x = torch.rand(6, 8) * 20 - 10                               # cosine / tau with tau = 0.1
    assert torch.allclose(bounded_softmax(x, 10.0), torch.softmax(x, -1), atol=1e-6)
    y = torch.rand(6, 8) * 200 - 100                             # tau = 0.01: the fallback
    assert torch.allclose(bounded_softmax(y, 100.0), torch.softmax(y, -1))
    for logits, bound in ((x, 10.0), (y, 100.0)):                # the numpy twin of the streaming plans
        np.testing.assert_allclose(bounded_softmax_np(logits.numpy(), bound), bounded_softmax(logits, bound).numpy(),
                                   rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("line,scale", [("team_grad_to_encoder = false", 0.0), ("team_grad_to_encoder = true", 1.0)])
def test_a_stored_config_with_the_replaced_boolean_gets_the_gradient_scale_it_meant(tmp_path, line, scale):
    """Runs from before ``team_grad_scale`` stored ``team_grad_to_encoder``: false is scale 0
    (the detached head), true without a scale is the full pull they trained with."""
    from mrtgn.model.runfolder import config_toml, load_run_config
    from mrtgn.model.trainconfig import TrainConfig

    text = config_toml(ModelConfig(), TrainConfig())
    kept = [ln for ln in text.splitlines() if ln.split(" = ")[0].strip() != "team_grad_scale"]
    at = kept.index("[model]") + 1
    (tmp_path / "config.toml").write_text("\n".join(kept[:at] + [line] + kept[at:]) + "\n")
    assert load_run_config(tmp_path / "config.toml", stored=True).model.team_grad_scale == scale
    with pytest.raises(MrtgnError, match="team_grad_to_encoder"):       # a new config may not use it
        load_run_config(tmp_path / "config.toml")


@pytest.mark.parametrize("n", [3, 40])
def test_pair_hidden_is_the_same_in_numpy_and_in_torch(n, monkeypatch):
    """The streaming plans' pair layer relu(e W^T + b + rows_i + cols_j): hand values on a tiny
    case, and the torch branch (large layers) equal to the numpy one (small layers)."""
    from mrtgn.model import hostops

    rng = np.random.default_rng(n)
    e = rng.normal(size=(n, n, 3)).astype(np.float32)
    weight, bias = rng.normal(size=(3, 4)).astype(np.float32), rng.normal(size=4).astype(np.float32)
    rows, cols = rng.normal(size=(n, 4)).astype(np.float32), rng.normal(size=(n, 4)).astype(np.float32)
    want = np.maximum(np.einsum("ijk,kd->ijd", e, weight) + bias + rows[:, None] + cols[None, :], 0.0)
    outs = []
    for threshold in (np.iinfo(np.int64).max, 0):                     # numpy branch, then torch
        monkeypatch.setattr(hostops, "PAIR_TORCH_MIN_ELEMENTS", threshold)
        outs.append(hostops.pair_hidden(e, weight, bias, rows, cols))
        np.testing.assert_allclose(outs[-1], want, rtol=1e-5, atol=1e-5)
        assert outs[-1].dtype == np.float32 and outs[-1].shape == (n, n, 4)
    assert (outs[0] == 0).any() and (outs[0] > 0).any()               # the ReLU cut something
    monkeypatch.setattr(hostops, "PAIR_TORCH_MIN_ELEMENTS", 0)
    np.testing.assert_allclose(hostops.pair_hidden(e, weight), np.maximum(np.einsum("ijk,kd->ijd", e, weight), 0.0),
                               rtol=1e-5, atol=1e-5)                  # no bias, rows or cols
