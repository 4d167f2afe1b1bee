"""The team head's edge score with its broadcast input gradient (``TeamHead._edge_score``) gives
bit for bit the gradients of the plain ``self.edge(e)`` it replaces."""

from __future__ import annotations

import torch

from mrtgn.model.heads import TeamHead, symmetric_edge_score


def test_edge_score_gradients_equal_plain_autograd():
    torch.manual_seed(0)
    head = TeamHead(embed_dim=8, team_dim=4, kind="distance", hidden=6, edge_dim=5, edge_hidden=7)
    e = torch.randn(2, 3, 6, 6, 5)
    grads = []
    for fast in (False, True):
        head.zero_grad(set_to_none=True)
        e_in = e.clone().requires_grad_(True)  # a gradient into e checks the input path end to end
        score = head._edge_score(e_in) if fast else head.edge(e_in)
        (symmetric_edge_score(score) * torch.linspace(-1, 2, 36).view(6, 6)).sum().backward()
        grads.append([e_in.grad] + [p.grad for p in head.edge.parameters()])
        assert torch.equal(score, head.edge(e))
    for plain, fast in zip(*grads):
        assert torch.equal(plain, fast)
