"""What the latent role prototypes learned: usage, and agreement with the simulator's roles.

A model with K role prototypes gives every observed agent at every sample a soft assignment
``role_probs`` (K,) summing to 1. Pooled over all observed agent-samples:

- usage u_k = mean assignment to prototype k; entropy H = -sum_k u_k ln u_k (nats) and the
  effective number of prototypes exp(H) (K when used evenly, 1 when one prototype takes all);
  ``mean_assignment_entropy`` is the mean per-sample entropy (low = confident assignments).
- alignment: the argmax prototype of each agent-sample with a known true role (``role >= 0``)
  against that role: ``purity`` = sum over prototypes of the count of its most frequent true
  role / total (1 when every prototype holds one role; it rewards many prototypes, hence NMI
  as well), ``nmi`` = sklearn's normalized mutual information (arithmetic normalisation), and
  the prototype x role contingency table for the heatmap.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from sklearn.metrics import normalized_mutual_info_score

from mrtgn.eval.metrics import ScenarioResult, ratio
from mrtgn.labels import ROLE_NAMES


def prototype_usage(probs: np.ndarray) -> dict:
    """Usage statistics of soft assignments ``probs`` (M, K); see the module docstring."""
    probs = np.asarray(probs, dtype=np.float64)
    k = probs.shape[1]
    if probs.shape[0] == 0:
        return {"usage": [0.0] * k, "entropy": None, "effective_number": None, "mean_assignment_entropy": None}
    usage = probs.mean(axis=0)  # (K,)
    p = usage[usage > 0]
    entropy = float(-(p * np.log(p)).sum())
    with np.errstate(divide="ignore", invalid="ignore"):
        per = -np.where(probs > 0, probs * np.log(probs), 0.0).sum(axis=1)  # (M,)
    return {
        "usage": usage.tolist(),
        "entropy": entropy,
        "effective_number": float(np.exp(entropy)),
        "mean_assignment_entropy": float(per.mean()),
    }


def contingency(proto: np.ndarray, role: np.ndarray, k: int, n_roles: int = len(ROLE_NAMES)) -> np.ndarray:
    """(K, n_roles) counts of argmax prototype x true role."""
    return np.bincount(proto * n_roles + role, minlength=k * n_roles).reshape(k, n_roles)


def role_alignment(proto: np.ndarray, role: np.ndarray, k: int) -> dict:
    """Purity and NMI of argmax prototypes ``proto`` (M,) against true roles ``role`` (M,)."""
    proto = np.asarray(proto, dtype=np.int64)
    role = np.asarray(role, dtype=np.int64)
    table = contingency(proto, role, k)
    total = int(table.sum())
    return {
        "purity": ratio(table.max(axis=1).sum(), total),
        "nmi": float(normalized_mutual_info_score(role, proto)) if total else None,
        "scored": total,
        "contingency": table.tolist(),
        "role_names": list(ROLE_NAMES),
    }


def role_metrics(results: Sequence[ScenarioResult]) -> dict | None:
    """Usage and alignment pooled over all scenarios; None for a model without prototypes."""
    if not results or any(r.role_probs is None for r in results):
        return None
    k = results[0].role_probs.shape[-1]
    probs = np.concatenate([r.role_probs[r.observed] for r in results])  # (M, K)
    known = [r.observed & (r.role >= 0) for r in results]
    proto = np.concatenate([r.role_probs[m].argmax(axis=-1) for r, m in zip(results, known)])
    role = np.concatenate([r.role[m] for r, m in zip(results, known)])
    return {"k": k, **prototype_usage(probs), **role_alignment(proto, role, k)}
