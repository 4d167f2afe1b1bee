"""Generic numpy helpers of the streaming plans (each part's ``dense_plan`` / ``plan`` /
``stream_plan``, which sit beside their torch twins and run one sample of n agents on the CPU).

Why numpy and not torch: one sample is ~130 small operations on (n, d) and (n, n, E) arrays, so
the per-call cost decides the latency, and a numpy call on arrays this small costs less than a
torch call. The exception is :func:`pair_hidden`, the (n, n, d) hidden layers, which run in
torch on zero-copy views from :data:`PAIR_TORCH_MIN_ELEMENTS` on, where torch's kernels win.
Measured: bench/README.md, Predictor latency and ``bench_pair_hidden``. The plans copy the
weights to host arrays once, when they are made; every array here is float32 unless named
otherwise.
"""

from __future__ import annotations

import functools

import numpy as np
import torch
from scipy.special import expit
from torch import Tensor

__all__ = ["expit", "host", "linear", "linear_weights", "pair_hidden", "relu_", "softmax", "diagonal_bias",
           "uniform_neighbours"]


def host(t: Tensor) -> np.ndarray:
    """A contiguous host copy of a weight (or a composed weight) for a numpy plan."""
    return np.array(t.detach().cpu().numpy(), dtype=None, order="C", copy=True)


def linear_weights(layer) -> tuple[np.ndarray, np.ndarray | None]:
    """(W^T (in, out), b (out,) or None) of an ``nn.Linear``, for ``x @ W^T + b``."""
    return host(layer.weight.T), (host(layer.bias) if layer.bias is not None else None)


def linear(x: np.ndarray, weight_t: np.ndarray, bias: np.ndarray | None) -> np.ndarray:
    """x (..., in) @ W^T (in, out) + b, on the last axis (a 2-D product for any leading shape)."""
    y = x.reshape(-1, x.shape[-1]) @ weight_t
    if bias is not None:
        y += bias
    return y.reshape(*x.shape[:-1], weight_t.shape[1])


PAIR_TORCH_MIN_ELEMENTS = 32_768
"""Size of an (n, n, d) hidden layer from which :func:`pair_hidden` runs in torch: 32 agents at
d = 32 (the message function), 46 at d = 16 (the team head's edge MLP); measured with
``bench.bench_train.bench_pair_hidden`` (bench/README.md)."""


def pair_hidden(e: np.ndarray, weight_t: np.ndarray, bias: np.ndarray | None = None,
                rows: np.ndarray | None = None, cols: np.ndarray | None = None) -> np.ndarray:
    """ReLU(e_ij W^T + b + rows_i + cols_j) for every pair: e (n, n, E), W^T (E, d), b (d,),
    rows / cols (n, d) -> (n, n, d). In numpy below :data:`PAIR_TORCH_MIN_ELEMENTS`, in torch on
    zero-copy views above (the same values to float rounding)."""
    n, d = e.shape[0], weight_t.shape[1]
    if n * n * d < PAIR_TORCH_MIN_ELEMENTS:
        hidden = linear(e, weight_t, bias)
        if rows is not None:
            hidden += rows[:, None]
        if cols is not None:
            hidden += cols[None, :]
        return relu_(hidden)
    hidden = torch.mm(torch.from_numpy(e).reshape(n * n, -1), torch.from_numpy(weight_t)).view(n, n, d)
    for extra in (bias, None if rows is None else rows[:, None], None if cols is None else cols[None, :]):
        if extra is not None:
            hidden += torch.from_numpy(np.ascontiguousarray(extra))
    return torch.relu_(hidden).numpy()


def relu_(x: np.ndarray) -> np.ndarray:
    """ReLU in place (x is a fresh intermediate)."""
    return np.maximum(x, 0.0, out=x)


def softmax(x: np.ndarray) -> np.ndarray:
    """Softmax over the last axis."""
    y = x - x.max(axis=-1, keepdims=True)
    np.exp(y, out=y)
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
