"""Hard team partitions from pairwise same-team probabilities.

The number of teams is inferred, never fixed. ``components``: connected components of the graph
{P_ij > threshold} over the observed agents, computed for every (batch, sample) at once by
boolean transitive closure (repeated squaring; log2 N matrix products). ``average-linkage``:
agglomerative clustering on the distance 1 - P (scipy), cut at 1 - threshold; it does not chain
two teams through one ambiguous pair, at the price of a Python loop over samples.

Labels are 0..M-1 numbered by the lowest agent slot of each team; -1 for unobserved agents.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform
from torch import Tensor


def _symmetric(prob: Tensor) -> Tensor:
    return 0.5 * (prob + prob.transpose(-1, -2))


def _relabel_by_representative(rep: Tensor, observed: Tensor) -> Tensor:
    """rep (..., N): the lowest slot of each agent's team -> labels 0..M-1 in slot order."""
    n = rep.shape[-1]
    slots = torch.arange(n, device=rep.device)
    is_root = (rep == slots) & observed
    root_label = torch.cumsum(is_root.to(torch.long), dim=-1) - 1
    labels = torch.gather(root_label, -1, rep.clamp(min=0))
    return torch.where(observed, labels, torch.full_like(labels, -1))


def _representatives(adj: Tensor) -> Tensor:
    """adj (..., N, N) bool, symmetric, True on the diagonal of every agent that counts ->
    the lowest slot connected to each agent (..., N), by boolean transitive closure."""
    n = adj.shape[-1]
    reach = adj.to(torch.float32)
    for _ in range(max(1, math.ceil(math.log2(max(n, 2))))):
        grown = (reach @ reach).clamp_(max=1.0)                              # stays 0/1: paths exist
        if torch.equal(grown, reach):                                        # closed: teams are small
            break
        reach = grown
    return torch.argmax(reach, dim=-1)  # argmax returns the first maximum: the lowest slot


def partition_components(prob: Tensor, observed: Tensor, threshold: float) -> Tensor:
    """prob (..., N, N), observed (..., N) -> team labels (..., N) long."""
    obs = observed.bool()
    adj = (_symmetric(prob) > threshold) & obs[..., :, None] & obs[..., None, :]
    return _relabel_by_representative(_representatives(adj | torch.diag_embed(obs)), obs)


def partition_components_dense(prob: Tensor, threshold: float) -> Tensor:
    """``partition_components`` of one sample whose N agents are all observed: prob (N, N) ->
    labels (N,), without masks (0.5 (p + p^T) > t is p + p^T > 2t exactly: halving is exact in
    binary floating point). The streaming Predictor's decode."""
    adj = (prob + prob.T) > 2.0 * threshold
    adj.fill_diagonal_(True)
    rep = _representatives(adj)
    is_root = rep == torch.arange(rep.shape[0], device=rep.device)
    return (torch.cumsum(is_root, dim=0) - 1)[rep]


def partition_average_linkage(prob: Tensor, observed: Tensor, threshold: float) -> Tensor:
    """Average-linkage clustering of each sample's observed agents on 1 - P, cut at 1 - threshold."""
    return average_linkage_cuts(prob, observed, (threshold,))[0]


def average_linkage_cuts(prob: Tensor, observed: Tensor, thresholds: tuple[float, ...]) -> list[Tensor]:
    """:func:`partition_average_linkage` at several thresholds, the tree built once per sample
    (the calibration sweep: building the tree is the cost, cutting it is cheap)."""
    shape = observed.shape
    p = _symmetric(prob).detach().cpu().numpy().reshape(-1, shape[-1], shape[-1])
    obs = observed.detach().cpu().numpy().reshape(-1, shape[-1]).astype(bool)
    reps = [np.zeros(obs.shape, dtype=np.int64) for _ in thresholds]
    for row in range(obs.shape[0]):
        idx = np.flatnonzero(obs[row])
        if idx.size == 0:
            continue
        if idx.size == 1:
            for rep in reps:
                rep[row, idx] = idx
            continue
        dist = 1.0 - p[row][np.ix_(idx, idx)]
        np.fill_diagonal(dist, 0.0)
        z = linkage(squareform(np.clip(dist, 0.0, None), checks=False), method="average")
        for rep, threshold in zip(reps, thresholds):
            cluster = fcluster(z, t=1.0 - threshold, criterion="distance")
            for c in np.unique(cluster):
                members = idx[cluster == c]
                rep[row, members] = members.min()
    return [_relabel_by_representative(torch.from_numpy(rep).to(observed.device).view(shape), observed.bool())
            for rep in reps]


PARTITIONERS: dict[str, Callable[[Tensor, Tensor, float], Tensor]] = {
    "components": partition_components,
    "average-linkage": partition_average_linkage,
}
"""``ModelConfig.team_decoder`` -> partition function."""

DENSE_PARTITIONERS: dict[str, Callable[[Tensor, float], Tensor]] = {
    "components": partition_components_dense,
    "average-linkage": lambda prob, threshold: partition_average_linkage(
        prob[None], torch.ones(prob.shape[:1], dtype=torch.bool, device=prob.device)[None], threshold)[0],
}
"""The same for one sample with every agent observed: prob (N, N) -> labels (N,)."""


def same_team_matrix(team_pred: Tensor) -> Tensor:
    """(..., N) labels -> (..., N, N) float 0/1 (unobserved agents, label -1, in no team)."""
    same = (team_pred[..., :, None] == team_pred[..., None, :]) & (team_pred[..., :, None] >= 0)
    return same.to(torch.float32)
