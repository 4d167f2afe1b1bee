"""Numpy building blocks of the streaming plans (``stream_plan`` and the parts' ``dense_plan`` /
``plan``), which run one sample of n agents on the CPU.

Why numpy and not torch: one sample is ~130 small operations on (n, d) and (n, n, E) arrays, so
the per-call cost decides the latency, and a numpy call on arrays this small costs about half a
torch call (measured in ``bench/README.md``: the whole default step 0.64x of the torch plan at
30 agents, the same labels and probabilities to ~3e-6). The plans copy the weights to host
arrays once, when they are made; every array here is float32 unless named otherwise.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.special import expit
from torch import Tensor

__all__ = ["expit", "host", "linear", "relu_", "softmax", "bounded_softmax", "diagonal_bias", "uniform_neighbours"]


def host(t: Tensor) -> np.ndarray:
    """A contiguous host copy of a weight (or a composed weight) for a numpy plan."""
    return np.ascontiguousarray(t.detach().cpu().numpy()).copy()


def linear_weights(layer) -> tuple[np.ndarray, np.ndarray | None]:
    """(W^T (in, out), b (out,) or None) of an ``nn.Linear``, for ``x @ W^T + b``."""
    return host(layer.weight.T), (host(layer.bias) if layer.bias is not None else None)


def linear(x: np.ndarray, weight_t: np.ndarray, bias: np.ndarray | None) -> np.ndarray:
    """x (..., in) @ W^T (in, out) + b, on the last axis (a 2-D product for any leading shape)."""
    y = x.reshape(-1, x.shape[-1]) @ weight_t
    if bias is not None:
        y += bias
    return y.reshape(*x.shape[:-1], weight_t.shape[1])


def relu_(x: np.ndarray) -> np.ndarray:
    """ReLU in place (x is a fresh intermediate)."""
    return np.maximum(x, 0.0, out=x)


def softmax(x: np.ndarray) -> np.ndarray:
    """Softmax over the last axis."""
    y = x - x.max(axis=-1, keepdims=True)
    np.exp(y, out=y)
    y /= y.sum(axis=-1, keepdims=True)
    return y


def bounded_softmax(x: np.ndarray, bound: float) -> np.ndarray:
    """``parts.bounded_softmax`` in numpy: logits known to lie in [-bound, bound] need no max."""
    if bound > 40.0:
        return softmax(x)
    y = np.exp(x - bound)
    y /= y.sum(axis=-1, keepdims=True)
    return y


@functools.lru_cache(maxsize=64)
def diagonal_bias(n: int, value: float) -> np.ndarray:
    """(n, 1, n): ``value`` at [i, 0, i], else 0 (read-only; added to (n, H, n) scores)."""
    out = (np.eye(n, dtype=np.float32) * np.float32(value))[:, None, :]
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=64)
def uniform_neighbours(n: int) -> np.ndarray:
    """(n, 1, n): 1 / (n - 1) off the diagonal (read-only; the mean over every other agent)."""
    out = ((1.0 - np.eye(n, dtype=np.float32)) / np.float32(max(n - 1, 1)))[:, None, :]
    out.flags.writeable = False
    return out
