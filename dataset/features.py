"""Node and edge features of the temporal interaction graph (paper, "Case Study").

One implementation of each formula, shared by the batch path (a whole scenario as dense
``(T, N)`` arrays, :func:`scenario_features`) and the incremental path (:class:`OnlineFeatures`,
one sample at a time for the streaming Predictor). Both give the same values.

Node features ``x_i^t`` (10, physical units), in :data:`NODE_FEATURE_NAMES` order::

    x, y, z          position p_i (m, ENU)
    vx, vy, vz       velocity v_i (m/s, ENU)
    speed            s_i = |v_i| (m/s)
    heading          theta_i = atan2(vx, vy) (rad, clockwise from north, in (-pi, pi]: the
                     same convention as yaw); where the horizontal speed is below
                     HEADING_MIN_SPEED_MPS the velocity has no direction and the recorded yaw is
                     used (0 when the source has no yaw)
    turn_rate        omega_i^t = wrap(theta^t - theta^prev) / (t - t_prev) (rad/s)
    acceleration     a_i^t = (s^t - s^prev) / (t - t_prev) (m/s^2)

"prev" is the same agent's previous sample, which must be the immediately preceding sample of
the scenario: differences are never taken across agents or across a gap in an agent's
presence. An agent's first sample, and its first sample after a gap, has no previous sample:
there ``turn_rate = acceleration = 0`` and ``first_sample`` is True (stored as a separate
array so that the node feature count stays 10).

Edge features ``e_ij^t`` (11) for every ordered pair of distinct active agents, in
:data:`EDGE_FEATURE_NAMES` order (edge i -> j describes j relative to i)::

    d        |p_j - p_i| (m)
    dx dy dz p_j - p_i (m)
    dvx dvy dvz  v_j - v_i (m/s)
    ds       s_j - s_i (m/s)
    dalt     z_j - z_i (m)   (equal to dz; kept because the paper lists both)
    dheading wrap(theta_j - theta_i) in (-pi, pi] (rad)
    closing  v_c = -(p_j - p_i).(v_j - v_i) / d_ij (m/s, positive when the two close in;
             0 where d_ij == 0)

Self-edges (i == i) and edges with an inactive end are all zeros. Nothing at sample t depends on
any sample after t.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NODE_FEATURE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "vx", "vy", "vz", "speed", "heading", "turn_rate", "acceleration",
)
EDGE_FEATURE_NAMES: tuple[str, ...] = (
    "distance", "dx", "dy", "dz", "dvx", "dvy", "dvz",
    "speed_diff", "altitude_diff", "heading_diff", "closing_velocity",
)
NODE_DIM = len(NODE_FEATURE_NAMES)
EDGE_DIM = len(EDGE_FEATURE_NAMES)

HEADING_MIN_SPEED_MPS = 1e-3
"""Below this horizontal speed the velocity has no usable direction: heading falls back to yaw."""

FEATURE_DTYPE = np.float32
"""Stored feature dtype; every formula is evaluated in float64 first."""

EDGE_CHUNK_SAMPLES = 64
"""Samples per block when computing a scenario's edges (keeps the N^2 temporaries in cache)."""


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap radians to (-pi, pi]: ``pi - ((pi - a) mod 2 pi)`` (so +pi stays +pi, -pi -> +pi)."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def speed_heading(velocity: np.ndarray, yaw: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Speed ``|v|`` and heading ``atan2(vx, vy)`` of velocities ``(..., 3)``.

    Heading is the direction of motion, clockwise from north; where the horizontal speed is
    below :data:`HEADING_MIN_SPEED_MPS` it is the recorded yaw (or 0 without one).
    """
    vx, vy = velocity[..., 0], velocity[..., 1]
    speed = np.sqrt(np.sum(velocity * velocity, axis=-1))
    heading = wrap_angle(np.arctan2(vx, vy))
    slow = np.hypot(vx, vy) < HEADING_MIN_SPEED_MPS
    if slow.any():  # rare (aircraft move), and the streaming Predictor calls this every sample
        fallback = np.zeros_like(heading) if yaw is None else wrap_angle(np.asarray(yaw, dtype=np.float64))
        heading = np.where(slow, fallback, heading)
    return speed, heading


def rates(
    heading: np.ndarray,
    speed: np.ndarray,
    prev_heading: np.ndarray,
    prev_speed: np.ndarray,
    dt_s: np.ndarray,
    has_prev: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Turn rate ``wrap(theta - theta_prev) / dt`` and acceleration ``(s - s_prev) / dt``.

    Both are 0 where ``has_prev`` is False (an agent's first sample or first after a gap).
    """
    if has_prev.all():  # the usual sample: no masking needed (same values)
        return wrap_angle(heading - prev_heading) / dt_s, (speed - prev_speed) / dt_s
    safe_dt = np.where(has_prev, dt_s, 1.0)
    turn_rate = np.where(has_prev, wrap_angle(heading - prev_heading) / safe_dt, 0.0)
    acceleration = np.where(has_prev, (speed - prev_speed) / safe_dt, 0.0)
    return turn_rate, acceleration


def assemble_nodes(position, velocity, speed, heading, turn_rate, acceleration) -> np.ndarray:
    """Stack the 10 node features in :data:`NODE_FEATURE_NAMES` order -> ``(..., 10)``."""
    return np.concatenate(
        [position, velocity, np.stack([speed, heading, turn_rate, acceleration], axis=-1)], axis=-1
    )


def edge_features(nodes: np.ndarray, active: np.ndarray, dtype: np.dtype = np.float64) -> np.ndarray:
    """Edge features ``(..., N, N, 11)`` from node features ``(..., N, 10)`` and ``active (..., N)``.

    Edge i -> j sits at ``[..., i, j]`` and describes j relative to i; zero on the diagonal and
    wherever either end is inactive. Evaluated in float64 and cast once into an array of ``dtype``.
    """
    nodes = nodes.astype(np.float64, copy=False)
    n = active.shape[-1]
    # one subtraction for position, velocity, speed and heading: diff[..., i, j, :] = node_j - node_i
    diff = nodes[..., None, :, 0:8] - nodes[..., :, None, 0:8]  # (..., N, N, 8)
    dp = diff[..., 0:3]
    dist = np.sqrt(np.einsum("...k,...k->...", dp, dp))  # (..., N, N)
    radial = np.einsum("...k,...k->...", dp, diff[..., 3:6])  # (p_j - p_i).(v_j - v_i)
    closing = np.divide(-radial, dist, out=np.zeros_like(dist), where=dist > 0.0)
    # dist, dp, dv, speed difference, dz, heading difference, closing: one cast into ``dtype``
    out = np.concatenate([dist[..., None], diff[..., 0:7], dp[..., 2:3], wrap_angle(diff[..., 7:8]),
                          closing[..., None]], axis=-1, dtype=dtype)
    if not active.all():  # the diagonal is zero already: every difference there is 0
        mask = active[..., :, None] & active[..., None, :] & ~np.eye(n, dtype=bool)
        out *= mask[..., None]
    return out


@dataclass(frozen=True)
class ScenarioFeatures:
    """Features of a whole scenario as dense arrays (T samples x N agents)."""

    node_features: np.ndarray  # (T, N, 10) float32, 0 where inactive
    edge_features: np.ndarray  # (T, N, N, 11) float32
    first_sample: np.ndarray  # (T, N) bool: no previous sample (turn rate, acceleration = 0)


def first_sample_mask(active: np.ndarray) -> np.ndarray:
    """``(T, N)`` True where an agent is active at t but was not active at t - 1."""
    prev_active = np.zeros_like(active)
    prev_active[1:] = active[:-1]
    return active & ~prev_active


def node_features(
    time_s: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    active: np.ndarray,
    yaw: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Node features ``(T, N, 10)`` float64 and ``first_sample (T, N)`` of a dense scenario.

    ``time_s (T,)``, ``position/velocity (T, N, 3)``, ``active (T, N)``, ``yaw (T, N)`` or None.
    Values at inactive entries of the inputs are ignored; outputs there are 0.
    """
    speed, heading = speed_heading(velocity, yaw)
    first = first_sample_mask(active)
    has_prev = active & ~first
    prev_heading = np.concatenate([heading[:1], heading[:-1]], axis=0)
    prev_speed = np.concatenate([speed[:1], speed[:-1]], axis=0)
    dt = np.concatenate([[1.0], np.diff(time_s)])[:, None]  # (T, 1)
    turn_rate, accel = rates(heading, speed, prev_heading, prev_speed, dt, has_prev)
    nodes = assemble_nodes(position, velocity, speed, heading, turn_rate, accel)
    return nodes * active[..., None], first


def scenario_features(
    time_s: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    active: np.ndarray,
    yaw: np.ndarray | None = None,
    node_override: np.ndarray | None = None,
) -> ScenarioFeatures:
    """Node and edge features of a dense scenario (see the module docstring for definitions).

    ``node_override (T, N, 4)``: speed, heading, turn rate, acceleration given by the source
    (the published node-feature CSV) to use instead of the computed ones.
    """
    nodes, first = node_features(time_s, position, velocity, active, yaw)
    if node_override is not None:
        nodes[..., 6:10] = np.where(active[..., None], node_override, 0.0)
    t_count, n = active.shape
    edges = np.empty((t_count, n, n, EDGE_DIM), dtype=FEATURE_DTYPE)
    for t0 in range(0, t_count, EDGE_CHUNK_SAMPLES):  # cache-sized blocks (bench/README.md, Graphs)
        t1 = t0 + EDGE_CHUNK_SAMPLES
        edges[t0:t1] = edge_features(nodes[t0:t1], active[t0:t1], FEATURE_DTYPE)
    return ScenarioFeatures(nodes.astype(FEATURE_DTYPE), edges, first)


@dataclass
class OnlineFeatures:
    """Incremental node/edge features, one sample per :meth:`update` (streaming Predictor).

    Keeps each agent's previous heading and speed. An agent absent from the previous call (new,
    or back after a gap) gets ``first_sample = True`` and zero turn rate / acceleration, exactly
    as the batch computation over the whole scenario (:func:`scenario_features`).
    """

    _prev_time_s: float | None = None
    # the previous call's agents, in its order, with their heading and speed (n,) each
    _prev_ids: list[int] = field(default_factory=list)
    _prev_heading: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _prev_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def reset(self) -> None:
        self._prev_time_s = None
        self._prev_ids, self._prev_heading, self._prev_speed = [], np.zeros(0), np.zeros(0)

    def update(
        self, time_s: float, agent_ids: np.ndarray, states: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Features of one sample.

        ``agent_ids (n,)`` int; ``states (n, 6 or 7)``: x, y, z, vx, vy, vz[, yaw] in m, m/s, rad.
        Returns ``node_features (n, 10)``, ``edge_features (n, n, 11)`` (float32) and
        ``first_sample (n,)`` bool, in the order of ``agent_ids``.
        """
        ids = np.asarray(agent_ids, dtype=np.int64)
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or states.shape[0] != ids.shape[0] or states.shape[1] not in (6, 7):
            raise ValueError(f"states must be (n, 6|7) for n={ids.shape[0]} agents, got {states.shape}")
        if self._prev_time_s is not None and not time_s > self._prev_time_s:
            raise ValueError(f"time must increase: {time_s} after {self._prev_time_s}")
        yaw = states[:, 6] if states.shape[1] == 7 else None
        speed, heading = speed_heading(states[:, 3:6], yaw)
        id_list = ids.tolist()
        if id_list == self._prev_ids:  # the usual sample: the same agents in the same order
            has_prev = np.ones(len(id_list), dtype=bool)
            prev_heading, prev_speed = self._prev_heading, self._prev_speed
        else:
            row_of = {agent: k for k, agent in enumerate(self._prev_ids)}
            rows = np.array([row_of.get(agent, -1) for agent in id_list], dtype=np.int64)
            has_prev = rows >= 0
            prev_heading = np.where(has_prev, self._prev_heading[rows] if len(row_of) else 0.0, 0.0)
            prev_speed = np.where(has_prev, self._prev_speed[rows] if len(row_of) else 0.0, 0.0)
        dt = time_s - self._prev_time_s if self._prev_time_s is not None else 1.0
        turn_rate, accel = rates(heading, speed, prev_heading, prev_speed, np.float64(dt), has_prev)
        nodes = assemble_nodes(states[:, 0:3], states[:, 3:6], speed, heading, turn_rate, accel)
        edges = edge_features(nodes, np.ones(ids.shape[0], dtype=bool), FEATURE_DTYPE)
        # Only agents present now carry over: one absent for a sample restarts its differences.
        self._prev_ids, self._prev_heading, self._prev_speed = id_list, heading, speed
        self._prev_time_s = float(time_s)
        return nodes.astype(FEATURE_DTYPE), edges, ~has_prev
