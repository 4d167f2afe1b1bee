"""Model inputs: feature sets computed from the stored features.

The graph files store the paper's features (:mod:`mrtgn.dataset.features`, raw units). What a
model sees is a *feature set* of them, chosen by ``ModelConfig.input_features`` and computed on
the fly by the loader and the streaming Predictor, so one graph folder serves every choice:

``paper``
    The stored 10 node / 11 edge features unchanged (the paper's definition).

``invariant``
    Features that do not identify a scenario: nothing depends on where the scene is or which way
    it faces (invariant under any rotation about the vertical axis and any horizontal
    translation). In this simulator target positions and approach bearings are random, so
    absolute x, y, heading and horizontal velocity components carry no intent, only a way to
    recognise a training scenario. Distances are log-compressed so that the short distances
    that separate formations (0.4-5 km) stay resolvable next to the 50 km ones.

    Node (6): ``z`` (m), ``vz`` (m/s), ``speed`` (m/s), ``turn_rate`` (rad/s), ``acceleration``
    (m/s^2), ``climb_angle = atan2(vz, |v_h|)`` (rad).

    Edge i -> j (11), expressed in agent i's horizontal frame (forward ``f_i = (sin th_i,
    cos th_i)``, right ``r_i = (cos th_i, -sin th_i)``; th = heading clockwise from north)::

        log_distance   log(1 + d / 100 m)
        fwd, right     slog(dp . f_i), slog(dp . r_i), slog(u) = sign(u) log(1 + |u| / 100 m)
        dz             slog(dz) with a 10 m unit
        dv_fwd, dv_right, dvz   (v_j - v_i) in i's frame (m/s)
        speed_diff     s_j - s_i (m/s)
        sin_dheading, cos_dheading   of wrap(th_j - th_i) (no jump at +-pi)
        closing        closing velocity (m/s)

Normalisation (:mod:`mrtgn.dataset.normalization`) is fitted per feature set on the training
split; the ``invariant`` set uses the wider of the IQR and the 1-99 % range as its scale
(``FeatureSet.wide_scale``), so level-flight-dominated features such as ``vz`` are not clipped
on the climbs and dives that matter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from mrtgn.dataset.features import EDGE_FEATURE_NAMES, NODE_FEATURE_NAMES

# Column indices of the stored (paper) features.
_X, _Y, _Z, _VX, _VY, _VZ, _SPEED, _HEADING, _TURN, _ACCEL = range(10)
_E_D, _E_DX, _E_DY, _E_DZ, _E_DVX, _E_DVY, _E_DVZ, _E_DS, _E_DALT, _E_DH, _E_CLOSE = range(11)

DISTANCE_UNIT_M = 100.0
"""Unit of the log-compressed horizontal distances: resolution ~1 % of the distance above 100 m."""
ALTITUDE_UNIT_M = 10.0
"""Unit of the log-compressed altitude difference."""


@dataclass(frozen=True)
class FeatureSet:
    """One choice of model inputs, computed from the stored features."""

    name: str
    node_names: tuple[str, ...]
    edge_names: tuple[str, ...]
    nodes: Callable[[np.ndarray], np.ndarray]
    """(..., N, 10) stored node features -> (..., N, node_dim)."""
    edges: Callable[[np.ndarray, np.ndarray], np.ndarray]
    """(..., N, 10) stored node features, (..., N, N, 11) stored edges -> (..., N, N, edge_dim)."""
    wide_scale: bool
    """Normalise with max(IQR, 1-99 % range) instead of the IQR (see the module docstring)."""
    identity: bool = False
    """The stored features themselves (nothing to compute)."""

    @property
    def node_dim(self) -> int:
        return len(self.node_names)

    @property
    def edge_dim(self) -> int:
        return len(self.edge_names)


def _slog(u: np.ndarray, unit: float) -> np.ndarray:
    """Signed log compression ``sign(u) log(1 + |u| / unit)``."""
    return np.copysign(np.log1p(np.abs(u) * (1.0 / unit)), u)


def invariant_nodes(nodes: np.ndarray) -> np.ndarray:
    """(..., N, 10) stored -> (..., N, 6) invariant node features (float32; 0 stays 0)."""
    nodes = nodes.astype(np.float64, copy=False)
    vh = np.hypot(nodes[..., _VX], nodes[..., _VY])
    climb = np.arctan2(nodes[..., _VZ], vh)
    out = np.stack([nodes[..., _Z], nodes[..., _VZ], nodes[..., _SPEED], nodes[..., _TURN],
                    nodes[..., _ACCEL], climb], axis=-1)
    return out.astype(np.float32)


def invariant_edges(nodes: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(..., N, 10) stored nodes, (..., N, N, 11) stored edges -> (..., N, N, 11) invariant edges.

    Entries whose stored distance is 0 (self-edges, inactive ends) are all zeros. Computed in
    float32 (the stored precision) with one product for the four frame projections: the streaming
    Predictor calls this every sample.
    """
    e = np.asarray(edges, dtype=np.float32)
    heading = np.asarray(nodes[..., _HEADING], dtype=np.float32)[..., :, None, None]  # (..., N, 1, 1): agent i
    sin_h, cos_h = np.sin(heading), np.cos(heading)
    xy = e[..., [_E_DX, _E_DY, _E_DVX, _E_DVY]].reshape(*e.shape[:-1], 2, 2)  # (..., N, N, 2 [dp, dv], 2 [x, y])
    fwd = xy[..., 0] * sin_h + xy[..., 1] * cos_h  # (..., N, N, 2): dp . f_i, dv . f_i
    right = xy[..., 0] * cos_h - xy[..., 1] * sin_h  # dp . r_i, dv . r_i
    dist = e[..., _E_D]
    out = np.empty(e.shape[:-1] + (11,), dtype=np.float32)
    out[..., 0] = np.log1p(dist / DISTANCE_UNIT_M)
    out[..., 1] = _slog(fwd[..., 0], DISTANCE_UNIT_M)
    out[..., 2] = _slog(right[..., 0], DISTANCE_UNIT_M)
    out[..., 3] = _slog(e[..., _E_DZ], ALTITUDE_UNIT_M)
    out[..., 4] = fwd[..., 1]
    out[..., 5] = right[..., 1]
    out[..., 6] = e[..., _E_DVZ]
    out[..., 7] = e[..., _E_DS]
    dh = e[..., _E_DH]
    out[..., 8] = np.sin(dh)
    out[..., 9] = np.cos(dh) * (dist > 0.0)
    out[..., 10] = e[..., _E_CLOSE]
    return out


FEATURE_SETS: dict[str, FeatureSet] = {
    "paper": FeatureSet("paper", NODE_FEATURE_NAMES, EDGE_FEATURE_NAMES,
                        nodes=lambda nodes: nodes, edges=lambda nodes, edges: edges,
                        wide_scale=False, identity=True),
    "invariant": FeatureSet(
        "invariant",
        ("z", "vz", "speed", "turn_rate", "acceleration", "climb_angle"),
        ("log_distance", "fwd", "right", "dz", "dv_fwd", "dv_right", "dvz", "speed_diff",
         "sin_dheading", "cos_dheading", "closing_velocity"),
        nodes=invariant_nodes, edges=invariant_edges, wide_scale=True),
}
"""``ModelConfig.input_features`` -> feature set."""


def feature_set(name: str) -> FeatureSet:
    try:
        return FEATURE_SETS[name]
    except KeyError:
        raise KeyError(f"unknown feature set {name!r} (known: {', '.join(FEATURE_SETS)})") from None
