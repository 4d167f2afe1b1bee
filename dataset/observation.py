"""The ``noise`` observation level: what a simple tracker makes of a raw trajectory table.

:func:`observe_trajectory` turns one truth table (the ``mrtgn simulate`` layout,
docs/architecture.md section 1) into an observed table in the same layout: reports every
``update_interval_s`` (each track with its own random phase), each detected with
``detection_probability`` and lost inside dropout bursts; Gaussian position noise at each
report; velocities from a per-track constant-velocity Kalman filter (:func:`kalman_cv`) or
the true velocity plus noise; between reports the last estimate is held, extrapolated with the
constant-velocity model (what a tracker outputs between updates), or the row dropped (the agent
is masked). Labels stay the truth of the aircraft the track follows (issue 23,
item 1). The spec is an ``[observation]`` TOML table (scenarios/README.md, "Observation spec").
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import math
import typing
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from mrtgn import tomlio
from mrtgn.errors import MrtgnError

LEVELS: dict[str, str] = {"noise": "mrtgn.dataset.observation:NoiseObservation",
                          "radar": "mrtgn.dataset.radar:RadarObservation"}
"""Observation level -> ``module:SpecClass``; each spec class has a frozen-dataclass layout
(read by :func:`load_observation`) and an ``observe(df, scenario_seed)`` method. Imported
lazily, so a level whose optional dependency is missing fails only when it is used."""
BETWEEN_REPORTS: tuple[str, ...] = ("hold", "mask", "predict")
"""What a track shows at a sample between two reports: ``hold`` the last estimate, ``mask`` no
row (the agent is inactive there), ``predict`` the last estimate moved on at its velocity,
``p + (t - t_report) v`` (velocity, pitch and yaw held)."""
VELOCITY_SOURCES: tuple[str, ...] = ("kalman", "truth-plus-noise")
INITIAL_VELOCITY_SIGMA_MPS = 300.0
"""Prior velocity sigma of a new track (m/s): about the fastest aircraft, so the second report
sets the velocity almost alone."""
MIN_POSITION_SIGMA_M = 1e-3
"""Floor on the filter's measurement sigma (m): keeps the innovation variance positive when the
spec asks for zero noise (the estimate then equals the truth to within this)."""
OBSERVED_COLUMNS: tuple[str, ...] = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw")


def check_fields(spec: Any, choices: dict[str, tuple[str, ...]]) -> None:
    """Every float field of a spec dataclass is a finite number >= 0, every int field an int
    >= 0 (bools refused), and each field named in ``choices`` one of its values: the check every
    observation level starts with."""
    for name, known in choices.items():
        if getattr(spec, name) not in known:
            raise MrtgnError(f"unknown value {getattr(spec, name)!r} (known: {', '.join(known)})", field=name)
    for f in fields(spec):
        value = getattr(spec, f.name)
        if f.type in ("float", float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise MrtgnError(f"expected float, got {type(value).__name__} {value!r}", field=f.name)
            if not math.isfinite(value):
                raise MrtgnError(f"must be finite, got {value!r}", field=f.name)
            if value < 0:
                raise MrtgnError(f"must be >= 0, got {value!r}", field=f.name)
        elif f.type in ("int", int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise MrtgnError(f"expected int, got {type(value).__name__} {value!r}", field=f.name)
            if value < 0:
                raise MrtgnError(f"must be >= 0, got {value!r}", field=f.name)


@dataclass(frozen=True)
class NoiseObservation:
    """One ``noise``-level observation spec; every field's unit is in its name (seconds, metres,
    metres per second, per second). The update interval, not a rate, sets the report times."""

    position_sigma_h_m: float = 25.0
    position_sigma_v_m: float = 25.0
    update_interval_s: float = 1.0
    detection_probability: float = 1.0
    dropout_rate_per_s: float = 0.0
    dropout_mean_s: float = 0.0
    between_reports: str = "hold"
    velocity: str = "kalman"
    velocity_sigma_mps: float = 0.0
    kalman_accel_sigma_mps2: float = 10.0
    seed: int = 0
    level: str = "noise"

    def __post_init__(self) -> None:
        check_fields(self, {"level": ("noise",), "between_reports": BETWEEN_REPORTS, "velocity": VELOCITY_SOURCES})
        if self.update_interval_s <= 0:
            raise MrtgnError(f"must be > 0, got {self.update_interval_s!r}", field="update_interval_s")
        if not 0 < self.detection_probability <= 1:
            raise MrtgnError(f"must be in (0, 1], got {self.detection_probability!r}", field="detection_probability")
        if self.dropout_rate_per_s > 0 and self.dropout_mean_s <= 0:
            raise MrtgnError("must be > 0 when dropout_rate_per_s > 0", field="dropout_mean_s")

    def observe(self, df: pd.DataFrame, scenario_seed: int = 0) -> pd.DataFrame:
        return observe_trajectory(df, self, scenario_seed)


def spec_class(level: str) -> type:
    """The spec class of an observation level (:data:`LEVELS`)."""
    if level not in LEVELS:
        raise MrtgnError(f"unknown value {level!r} (known: {', '.join(LEVELS)})", field="level")
    module, name = LEVELS[level].split(":")
    return getattr(importlib.import_module(module), name)


def observe(df: pd.DataFrame, spec: Any, scenario_seed: int = 0) -> pd.DataFrame:
    """The observed table of one scenario's truth table under ``spec`` (any level)."""
    return spec.observe(df, scenario_seed)


def _kind(annotation: Any) -> Callable[..., Any]:
    return {"float": float, "int": int, "bool": bool}.get(getattr(annotation, "__name__", annotation), str)


def load_observation(path: str | Path) -> Any:
    """The ``[observation]`` table of a TOML file as its level's spec (``level``, default
    ``noise``); errors name the file and the dotted key."""
    raw = tomlio.read_toml(path, "observation file")
    tomlio.check_keys(raw, ("observation",), path)
    if "observation" not in raw:
        raise MrtgnError("missing table", path=path, field="observation")
    table = tomlio.table(raw["observation"], path, "observation")
    level = tomlio.typed(table.get("level", "noise"), str, path, "observation.level")
    try:
        cls = spec_class(level)
    except MrtgnError as err:
        raise MrtgnError(err.message, path=path, field="observation.level") from None
    known = tuple(f.name for f in fields(cls))
    tomlio.check_keys(table, known, path, "observation")
    kinds = {f.name: _kind(f.type) for f in fields(cls)}
    hints = typing.get_type_hints(cls)
    values = {key: (tomlio.check_type(value, hints[key], path=path, field=f"observation.{key}")
                    if typing.get_origin(hints[key]) is tuple
                    else tomlio.typed(value, kinds[key], path, f"observation.{key}"))
              for key, value in table.items()}
    try:
        return cls(**values)
    except MrtgnError as err:
        raise MrtgnError(err.message, path=path, field=f"observation.{err.field}") from None


@dataclass(frozen=True)
class NamedObservation:
    """An observation spec of any level and the name results and reports call it by (the stem
    of its file: ``tracker-25m-1hz``)."""

    name: str
    spec: Any

    def resolved_fields(self) -> dict[str, Any]:
        """The spec's resolved fields (every default filled in): what a graph built under it
        depends on, so a changed field rebuilds and a renamed file does not."""
        return dataclasses.asdict(self.spec)

    def record(self) -> dict[str, Any]:
        """What a graph folder's manifest records of the observation: ``name`` and ``spec``."""
        return {"name": self.name, "spec": self.resolved_fields()}


def load_named_observation(path: str | Path) -> NamedObservation:
    """:func:`load_observation`, named by the file's stem."""
    return NamedObservation(Path(path).stem, load_observation(path))


def stable_hash(text: str) -> int:
    """A 64-bit hash of ``text`` that is the same in every process (unlike ``hash()``)."""
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "little")


def kalman_cv(time: np.ndarray, report: np.ndarray, z: np.ndarray, sigma_m: np.ndarray, accel_sigma_mps2: float,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A constant-velocity Kalman filter per track and axis, vectorised over tracks.

    ``time (T,)``, ``report (T, N)`` bool, ``z (T, N, 3)`` measured positions, ``sigma_m (3,)``
    measurement sigma per axis. With a diagonal measurement noise and a piecewise-constant
    acceleration (``Q = s^2 G G^T``, ``G = [dt^2/2, dt]``) the axes decouple into 2-state
    filters (position, velocity), stepped report by report (the k-th report of every track at
    once, so the loop runs over reports, not samples). A track starts at its first report (``p = z, v = 0``,
    ``P = diag(R, INITIAL_VELOCITY_SIGMA_MPS^2)``); each later report predicts over the time
    since the last one and updates. Returns position and velocity ``(T, N, 3)`` and the
    covariance ``(T, N, 3, 3)`` as ``[Ppp, Ppv, Pvv]`` on the last axis, valid at reports.
    """
    n_t, n = report.shape
    r = np.maximum(np.asarray(sigma_m, dtype=np.float64), MIN_POSITION_SIGMA_M) ** 2  # (3,)
    q = float(accel_sigma_mps2) ** 2
    out_p = np.zeros((n_t, n, 3))
    out_v = np.zeros((n_t, n, 3))
    out_cov = np.zeros((n_t, n, 3, 3))
    t_idx, a_idx = np.nonzero(report)
    if t_idx.size == 0:
        return out_p, out_v, out_cov
    # the k-th report of every track at once: (K, N) sample index of each, -1 past its last
    rank = (np.cumsum(report, axis=0) - 1)[t_idx, a_idx]
    at = np.full((int(rank.max()) + 1, n), -1, dtype=np.int64)
    at[rank, a_idx] = t_idx
    has = at >= 0
    safe = np.maximum(at, 0)
    t_k = time[safe]  # (K, N)
    z_k = z[safe, np.arange(n)[None, :]]  # (K, N, 3)
    p = z_k[0].copy()
    v = np.zeros((n, 3))
    ppp = np.broadcast_to(r, (n, 3)).copy()
    ppv = np.zeros((n, 3))
    pvv = np.full((n, 3), INITIAL_VELOCITY_SIGMA_MPS ** 2)
    est = np.zeros((len(at), n, 3, 5))  # p, v, Ppp, Ppv, Pvv after each report
    est[0] = np.stack([p, v, ppp, ppv, pvv], axis=-1)
    for k in range(1, len(at)):
        upd = has[k][:, None]
        dt = (t_k[k] - t_k[k - 1])[:, None]
        # predict over dt
        pp = p + dt * v
        a = ppp + 2.0 * dt * ppv + dt * dt * pvv + q * dt ** 4 / 4.0
        b = ppv + dt * pvv + q * dt ** 3 / 2.0
        c = pvv + q * dt * dt
        # update with z
        y = z_k[k] - pp
        s = a + r
        kp = a / s
        kv = b / s
        p = np.where(upd, pp + kp * y, p)
        v = np.where(upd, v + kv * y, v)
        ppp = np.where(upd, (1.0 - kp) * a, ppp)
        ppv = np.where(upd, (1.0 - kp) * b, ppv)
        pvv = np.where(upd, c - kv * b, pvv)
        est[k] = np.stack([p, v, ppp, ppv, pvv], axis=-1)
    done = est[rank, a_idx]  # (reports, 3, 5)
    out_p[t_idx, a_idx] = done[..., 0]
    out_v[t_idx, a_idx] = done[..., 1]
    out_cov[t_idx, a_idx] = done[..., 2:]
    return out_p, out_v, out_cov


def report_schedule(time: np.ndarray, active: np.ndarray, spec: NoiseObservation,
                    rng: np.random.Generator) -> np.ndarray:
    """``(T, N)`` bool: the samples at which each track gets a report.

    A report is due at the first sample of each update interval (per-track random phase), is
    detected with ``detection_probability`` and lost inside a dropout burst (bursts start as a
    Poisson process of ``dropout_rate_per_s``, exponential length of mean ``dropout_mean_s``).
    """
    n_t, n = active.shape
    phase = rng.random(n)
    detect_u = rng.random((n_t, n))
    burst_u = rng.random((n_t, n))
    burst_len = rng.exponential(1.0, (n_t, n)) * spec.dropout_mean_s
    step = np.diff(time, prepend=time[0] - (time[1] - time[0] if n_t > 1 else 1.0))[:, None]
    rel = np.concatenate([[-step[0, 0]], time - time[0]])[:, None]  # a virtual sample before the first
    slot = np.floor(rel / spec.update_interval_s + phase[None, :] + 1e-9)
    due = slot[1:] != slot[:-1]
    detected = detect_u < spec.detection_probability
    start = burst_u < -np.expm1(-spec.dropout_rate_per_s * step)
    end = np.maximum.accumulate(np.where(start, time[:, None] + burst_len, -np.inf), axis=0)
    in_burst = time[:, None] < end
    return due & detected & ~in_burst & active


def truth_grid(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A truth table on its (T, N) grid: sample times (T,), each cell's row in ``df`` (-1 where
    the agent has none), ``active``, positions and velocities (T, N, 3), agents by sorted id."""
    time, ti = np.unique(df["time"].to_numpy(np.float64), return_inverse=True)
    agents, ai = np.unique(df["agent_id"].to_numpy(), return_inverse=True)
    row = np.full((len(time), len(agents)), -1, dtype=np.int64)
    row[ti, ai] = np.arange(len(df))
    pos = np.zeros(row.shape + (3,))
    vel = np.zeros(row.shape + (3,))
    pos[ti, ai] = df[["x", "y", "z"]].to_numpy(np.float64)
    vel[ti, ai] = df[["vx", "vy", "vz"]].to_numpy(np.float64)
    return time, row, row >= 0, pos, vel


def observe_trajectory(df: pd.DataFrame, spec: NoiseObservation, scenario_seed: int = 0) -> pd.DataFrame:
    """The observed table of one scenario's truth table ``df`` (same columns and dtypes).

    Deterministic in ``(spec, scenario_seed, scenario id, df)``. Rows are sorted by time, then
    agent id; the label columns are copied from the truth row of the same (time, agent).
    ``roll`` is not observed (0); ``pitch`` and ``yaw`` (clockwise from north, ``atan2(vx, vy)``)
    follow the estimated velocity.
    """
    if df.empty:
        return df.copy()
    scenario_id = str(df["scenario_id"].iloc[0])
    rng = np.random.default_rng([spec.seed, int(scenario_seed) & 0xFFFFFFFF, stable_hash(scenario_id)])
    time, row, active, pos, vel = truth_grid(df)
    n_t, n = row.shape

    report = report_schedule(time, active, spec, rng)
    sigma = np.array([spec.position_sigma_h_m, spec.position_sigma_h_m, spec.position_sigma_v_m])
    z = pos + rng.standard_normal((n_t, n, 3)) * sigma
    vel_noise = rng.standard_normal((n_t, n, 3)) * spec.velocity_sigma_mps
    if spec.velocity == "kalman":
        est_p, est_v, _ = kalman_cv(time, report, z, sigma, spec.kalman_accel_sigma_mps2)
    else:
        est_p, est_v = z, vel + vel_noise

    last = np.maximum.accumulate(np.where(report, np.arange(n_t)[:, None], -1), axis=0)
    keep = report if spec.between_reports == "mask" else active & (last >= 0)
    t_idx, a_idx = np.nonzero(keep)
    src = last[t_idx, a_idx]
    p_out = est_p[src, a_idx]
    v_out = est_v[src, a_idx]
    if spec.between_reports == "predict":
        p_out = p_out + (time[t_idx] - time[src])[:, None] * v_out
    out = df.iloc[row[t_idx, a_idx]].reset_index(drop=True)
    horiz = np.hypot(v_out[:, 0], v_out[:, 1])
    values: dict[str, Any] = {
        "x": p_out[:, 0], "y": p_out[:, 1], "z": p_out[:, 2],
        "vx": v_out[:, 0], "vy": v_out[:, 1], "vz": v_out[:, 2],
        "roll": np.zeros(len(out)), "pitch": np.arctan2(v_out[:, 2], horiz),
        "yaw": np.arctan2(v_out[:, 0], v_out[:, 1]),
    }
    for col in OBSERVED_COLUMNS:
        out[col] = values[col].astype(df[col].dtype, copy=False)
    return out
