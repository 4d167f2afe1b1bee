"""Every registered model and every MR-TGN ablation fits a tiny learnable dataset."""

import pytest
import torch

from mrtgn.model import ModelConfig, build_model
from mrtgn.model.synthetic import synthetic_scenarios

TINY = ModelConfig(embed_dim=16, memory_dim=16, message_dim=16, num_heads=2, num_prototypes=4,
                   window=4, behaviour_window=4, team_dim=8, dropout=0.0,
                   input_features="paper")  # synthetic windows: the paper's 10 / 11 feature widths

VARIANTS = [("mr-tgn", {}), ("tgn", {}), ("gat", {}), ("attn-lstm", {}), ("gnn-bilstm", {}), ("stgcn", {}),
            ("dysat", {}), ("mr-tgn", {"use_node_memory": False}), ("mr-tgn", {"use_attention": False}),
            ("mr-tgn", {"use_team_head": False})]
IDS = [name + "".join(f"-{k}={v}" for k, v in over.items()) for name, over in VARIANTS]


def _pair_accuracy(team_pred, team, observed):
    pair = observed[..., :, None] & observed[..., None, :]
    pair &= ~torch.eye(team.shape[-1], dtype=torch.bool)
    same_pred = team_pred[..., :, None] == team_pred[..., None, :]
    same_true = team[..., :, None] == team[..., None, :]
    return float((same_pred == same_true)[pair].float().mean())


@pytest.mark.parametrize("name,over", VARIANTS, ids=IDS)
def test_overfits_tiny_dataset(name, over):
    torch.manual_seed(0)
    data = synthetic_scenarios(4, 6, 6, seed=11, noise=0.1)
    model = build_model(name, TINY.replace(**over))
    opt = torch.optim.Adam(model.parameters(), lr=0.02)
    model.train()
    for _ in range(60):
        out, _ = model(data, model.initial_state(4, 6))
        loss, _ = model.loss(out, data)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        out, _ = model(data, model.initial_state(4, 6))
        team_pred, intent_pred, _ = model.decode(out, data.observed)
    obs = data.observed
    assert float((intent_pred[obs] == data.intent[obs]).float().mean()) >= 0.9
    if model.team_head is not None:
        assert _pair_accuracy(team_pred, data.team, obs) >= 0.9
    else:
        assert bool((team_pred == -1).all())
