"""Hard team partitions from pairwise same-team probabilities.

The number of teams is inferred, never fixed. ``components``: connected components of the graph
{P_ij > threshold} over the observed agents, computed for every (batch, sample) at once by
boolean transitive closure (repeated squaring; log2 N matrix products). ``average-linkage``:
agglomerative clustering on the distance 1 - P, cut at 1 - threshold, batched over samples in
torch (at most N - 1 merge steps); it does not chain two teams through one ambiguous pair.

Labels are 0..M-1 numbered by the lowest agent slot of each team; -1 for unobserved agents.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch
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


def partition_components_dense(prob: np.ndarray, threshold: float) -> np.ndarray:
    """``partition_components`` of one sample whose N agents are all observed, in numpy (the
    streaming plans): prob (N, N) float32 -> labels (N,) int64, without masks (0.5 (p + p^T) > t
    is p + p^T > 2t exactly: halving is exact in binary floating point)."""
    adj = (prob + prob.T) > 2.0 * threshold
    adj.flat[:: adj.shape[0] + 1] = True                                      # every agent reaches itself
    return _labels_from_representatives(_representatives_np(adj))


def _representatives_np(adj: np.ndarray) -> np.ndarray:
    """:func:`_representatives` of one (N, N) bool matrix in numpy (the same closure)."""
    n = adj.shape[0]
    reach = adj.astype(np.float32)
    for _ in range(max(1, math.ceil(math.log2(max(n, 2))))):
        grown = np.minimum(reach @ reach, 1.0)                                # stays 0/1
        if np.array_equal(grown, reach):
            break
        reach = grown
    return reach.argmax(axis=1)                                               # the lowest slot


def _labels_from_representatives(rep: np.ndarray) -> np.ndarray:
    """(N,) lowest slot of each agent's team -> labels 0..M-1 in slot order (int64)."""
    is_root = rep == np.arange(rep.shape[0])
    return (np.cumsum(is_root) - 1)[rep]


def partition_average_linkage(prob: Tensor, observed: Tensor, threshold: float) -> Tensor:
    """Average-linkage clustering of each sample's observed agents on 1 - P, cut at 1 - threshold."""
    return average_linkage_cuts(prob, observed, (threshold,))[0]


def average_linkage_cuts(prob: Tensor, observed: Tensor, thresholds: tuple[float, ...]) -> list[Tensor]:
    """:func:`partition_average_linkage` at several thresholds from one merge sequence per sample
    (the calibration sweep), every sample of the batch at once.

    Agglomerative UPGMA on D = 1 - (P + P^T) / 2 (float64): repeatedly merge the closest pair of
    clusters (a, b), a < b, into slot a, with the Lance-Williams update of average linkage

        D(k, a + b) = (n_a D(k, a) + n_b D(k, b)) / (n_a + n_b),

    which keeps D(k, c) the mean distance between the members of k and c. Average linkage has
    no inversions (merge heights never decrease), so stopping a sample at its first merge above
    1 - t gives exactly the flat clusters of ``scipy.cluster.hierarchy.fcluster(linkage(...,
    "average"), 1 - t, "distance")`` (tested against it). At most N - 1 merge steps of batched
    (S, N, N) tensor work; the loop ends as soon as no sample has a merge left below the
    largest cut. Slot a stays the lowest slot of its cluster, the representative the labels use.
    """
    shape = observed.shape
    n = shape[-1]
    obs = observed.reshape(-1, n).bool()
    s = obs.shape[0]
    eye = torch.eye(n, dtype=torch.bool, device=obs.device)
    live = obs[:, :, None] & obs[:, None, :] & ~eye
    dist = 1.0 - _symmetric(prob.detach()).reshape(s, n, n).to(torch.float64)
    dist = torch.where(live, dist, torch.full_like(dist, math.inf))               # (S, N, N)
    size = obs.to(torch.float64)                                                  # (S, N) members per slot
    rep = torch.arange(n, device=obs.device).expand(s, n).clone()                 # (S, N) each agent's slot
    cuts = [1.0 - t for t in thresholds]
    reps = [rep.clone() for _ in cuts]
    rows = torch.arange(s, device=obs.device)
    for _ in range(n - 1):
        height, flat = dist.view(s, n * n).min(dim=-1)                            # (S,)
        merge = height <= max(cuts)                                               # inf never merges
        if not bool(merge.any()):
            break
        lo, hi = torch.minimum(flat // n, flat % n), torch.maximum(flat // n, flat % n)
        n_lo, n_hi = size[rows, lo], size[rows, hi]
        merged = (n_lo[:, None] * dist[rows, lo] + n_hi[:, None] * dist[rows, hi]) / (n_lo + n_hi)[:, None]
        merged[rows, lo] = math.inf                                               # the diagonal
        new_lo = torch.where(merge[:, None], merged, dist[rows, lo])              # (S, N)
        gone = torch.where(merge[:, None], torch.full_like(new_lo, math.inf), dist[rows, hi])
        dist[rows, lo], dist[rows, :, lo] = new_lo, new_lo
        dist[rows, hi], dist[rows, :, hi] = gone, gone
        size[rows, lo] = torch.where(merge, n_lo + n_hi, n_lo)
        rep = torch.where(merge[:, None] & (rep == hi[:, None]), lo[:, None], rep)
        for k, cut in enumerate(cuts):
            reps[k] = torch.where((merge & (height <= cut))[:, None], rep, reps[k])
    return [_relabel_by_representative(r.view(shape), observed.bool()) for r in reps]


PARTITIONERS: dict[str, Callable[[Tensor, Tensor, float], Tensor]] = {
    "components": partition_components,
    "average-linkage": partition_average_linkage,
}
"""``ModelConfig.team_decoder`` -> partition function."""


def partition_average_linkage_dense(prob: np.ndarray, threshold: float) -> np.ndarray:
    """``partition_average_linkage`` of one sample whose N agents are all observed, in numpy (as
    ``partition_components_dense``): prob (N, N) float32 -> labels (N,) int64.

    Average linkage only merges two clusters whose mean distance is <= 1 - t, so some pair
    between them has P >= t: its clusters refine the connected components of {P >= t}. So the
    components come first (cheap); a component whose pairs all have P >= t is final (every mean
    distance in it is <= 1 - t), and UPGMA runs only inside the others (usually a team or two
    that a stray pair chained), on their small submatrices.
    """
    sym = 0.5 * (prob + prob.T)
    adj = sym >= threshold
    adj.flat[:: adj.shape[0] + 1] = True                                      # every agent reaches itself
    rep = _representatives_np(adj)                                            # (N,) lowest slot
    # a component whose pairs all have P >= t is one cluster (every mean distance <= 1 - t)
    chained = ((rep[:, None] == rep[None, :]) & ~adj).any(axis=1)             # (N,) in a non-clique
    if chained.any():
        for root in set(rep[chained].tolist()):
            members = np.flatnonzero(rep == root)                             # ascending slots
            dist = 1.0 - sym[np.ix_(members, members)].astype(np.float64)     # as the batched decoder
            rep[members] = members[_upgma_roots(dist, 1.0 - threshold)]
    return _labels_from_representatives(rep)


def _upgma_roots(dist: np.ndarray, cut: float) -> np.ndarray:
    """Average linkage of one small (m, m) distance matrix stopped above ``cut``: the index of
    each point's cluster representative (its lowest index), as in :func:`average_linkage_cuts`.

    The same merges in the same arithmetic as the batched torch loop (so the same labels, ties
    included); the merged row is updated in place and the members kept in Python lists, which
    halves the numpy calls per merge (the loop is call-bound at these sizes)."""
    m = dist.shape[0]
    d = dist.copy()
    d.flat[:: m + 1] = np.inf
    size = [1.0] * m
    members = [[k] for k in range(m)]
    for _ in range(m - 1):
        k = int(d.argmin())
        if not d.item(k) <= cut:
            break
        lo, hi = sorted(divmod(k, m))
        n_lo, n_hi = size[lo], size[hi]
        row = d[lo]                                                           # a view: row lo in place
        row *= n_lo
        row += d[hi] * n_hi
        row /= n_lo + n_hi                                                    # (n_lo D_lo + n_hi D_hi) / n
        row[lo] = row[hi] = np.inf
        d[:, lo] = row
        d[hi] = np.inf
        d[:, hi] = np.inf
        size[lo] = n_lo + n_hi
        members[lo] += members[hi]
        members[hi] = []
    rep = np.empty(m, dtype=np.int64)
    for root, group in enumerate(members):
        rep[group] = root                                                     # lo stays the lowest member
    return rep


DENSE_PARTITIONERS: dict[str, Callable[[np.ndarray, float], np.ndarray]] = {
    "components": partition_components_dense,
    "average-linkage": partition_average_linkage_dense,
}
"""The same for one sample with every agent observed, in numpy: prob (N, N) -> labels (N,)."""


def same_team_matrix(team_pred: Tensor) -> Tensor:
    """(..., N) labels -> (..., N, N) float 0/1 (unobserved agents, label -1, in no team)."""
    same = (team_pred[..., :, None] == team_pred[..., None, :]) & (team_pred[..., :, None] >= 0)
    return same.to(torch.float32)
