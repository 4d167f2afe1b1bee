"""Toy raw trajectories in the exact simulator parquet schema (no JSBSim), for tests and toy runs.

Kinematic point-mass teams whose members fly coherently, with intent-dependent motion so that a
model has something to learn:

=======  =========================================================================================
intent   motion of the team (members keep a formation around the team centre)
=======  =========================================================================================
SSS      fast (250 m/s), straight at 5 km; phase >= 2: flankers spread left/right, decoy climbs
EPS      200 m/s at 6 km, gentle weave (sinusoidal turn); escorts keep wide fixed slots
ASS      220 m/s; phase >= 2 the attacker descends towards 300 m, flankers spread, decoy climbs
Recon    150 m/s at 4 km, constant left turn (search loop); phase >= 2 members converge
NM       a single aircraft, 120..250 m/s, random-walk heading, random altitude
=======  =========================================================================================

Phases advance 1 -> 2 -> 3 at about 1/3 and 2/3 of the samples (a few samples of jitter per
team); NM aircraft have phase 0. The last aircraft of every scenario enters late (at a quarter of
the samples), to exercise topology changes. Velocities are exact derivatives of the positions
(positions integrate the velocities); ``yaw = atan2(vx, vy)``, ``pitch`` the flight-path angle,
``roll`` proportional to the turn rate.

:func:`write_toy_dataset` writes such scenarios as parquet files and builds the graph folder
(graphs, manifest, splits, normalisation) so that :func:`mrtgn.dataset.load_graphs` works on it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mrtgn.io import atomic_path
from mrtgn.labels import MISSION_INTENTS, MISSION_ROLES

G_MPS2 = 9.81
MIN_ALT_M = 300.0


@dataclass(frozen=True)
class IntentMotion:
    speed_mps: float
    alt_m: float
    turn_rate_rps: float  # constant part of the team's turn rate
    weave_rps: float  # amplitude of a sinusoidal turn-rate component
    members: tuple[str, ...]  # roles of the team members


INTENT_MOTION: dict[str, IntentMotion] = {
    "SSS": IntentMotion(250.0, 5000.0, 0.0, 0.0, MISSION_ROLES["SSS"]),
    "EPS": IntentMotion(200.0, 6000.0, 0.0, 0.04, ("penetrator", "escort", "escort", "escort")),
    "ASS": IntentMotion(220.0, 3000.0, 0.0, 0.0, MISSION_ROLES["ASS"]),
    "Recon": IntentMotion(150.0, 4000.0, -0.06, 0.0, ("recon", "recon", "recon")),
}

ROLE_SPREAD_MPS: dict[str, tuple[float, float]] = {
    # role: (lateral spread rate to the right, climb rate) once the team is in phase >= 2, m/s
    "left_flanker": (-40.0, 0.0),
    "right_flanker": (40.0, 0.0),
    "decoy": (0.0, 15.0),
    "attacker": (0.0, -60.0),
}

RAW_COLUMNS: tuple[str, ...] = (
    "scenario_id", "time", "agent_id", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw",
    "team_id", "intent", "role", "phase", "airframe",
)


def _team_track(rng, motion_speed, alt_m, turn_rps, weave_rps, n, dt):
    """Centre heading (n,), horizontal speed (n,) and start position (3,) of one team."""
    t = np.arange(n) * dt
    psi0 = rng.uniform(-np.pi, np.pi)
    turn = turn_rps + weave_rps * np.sin(2 * np.pi * t / 20.0 + rng.uniform(0, 2 * np.pi))
    psi = psi0 + np.concatenate([[0.0], np.cumsum(turn[:-1] * dt)])
    start = np.array([rng.uniform(-20e3, 20e3), rng.uniform(-20e3, 20e3), alt_m])
    return psi, np.full(n, motion_speed), start, turn


def _members(intent, rng, n, dt, p2, p3):
    """Per member: (role, velocity (n, 3), position (n, 3), turn rate (n,), phase (n,))."""
    if intent == "NM":
        speed = rng.uniform(120.0, 250.0)
        psi, spd, start, _ = _team_track(rng, speed, rng.uniform(1000.0, 8000.0), 0.0, 0.0, n, dt)
        turn = np.cumsum(rng.normal(0.0, 0.01, n))  # random-walk turn rate
        psi = psi[0] + np.concatenate([[0.0], np.cumsum(turn[:-1] * dt)])
        vel = np.stack([spd * np.sin(psi), spd * np.cos(psi), np.zeros(n)], axis=-1)
        return [("nm", vel, start + _integrate(vel, dt), turn, np.zeros(n, dtype=np.int64))]
    m = INTENT_MOTION[intent]
    psi, spd, start, turn = _team_track(rng, m.speed_mps, m.alt_m, m.turn_rate_rps, m.weave_rps, n, dt)
    k = np.arange(n)
    phase = np.where(k >= p3, 3, np.where(k >= p2, 2, 1)).astype(np.int64)
    fwd = np.stack([np.sin(psi), np.cos(psi), np.zeros(n)], axis=-1)  # (n, 3)
    right = np.stack([np.cos(psi), -np.sin(psi), np.zeros(n)], axis=-1)
    up = np.array([0.0, 0.0, 1.0])
    centre_vel = spd[:, None] * fwd
    out = []
    for j, role in enumerate(m.members):
        slot = (j - (len(m.members) - 1) / 2) * (1500.0 if role == "escort" else 600.0)
        lat_rate, climb = ROLE_SPREAD_MPS.get(role, (0.0, 0.0))
        if intent == "Recon":  # phase 2: converge on the centre
            lat_rate = -np.sign(slot) * 10.0
        offset = start + slot * right[0] + np.array([0.0, 0.0, 100.0 * j])
        late = (k >= p2).astype(float)
        climbing = late.copy()
        if climb < 0:  # descend no lower than MIN_ALT_M
            climbing *= k < p2 + int((offset[2] - MIN_ALT_M) / (-climb * dt))
        vel = centre_vel + (late * lat_rate)[:, None] * right + (climbing * climb)[:, None] * up
        vel = vel + rng.normal(0.0, 0.2, (n, 3))  # small individual jitter
        out.append((role, vel, offset + _integrate(vel, dt), turn, phase))
    return out


def _integrate(vel, dt):
    """Positions relative to the first sample: x_k = sum_{i<k} v_i dt."""
    return np.concatenate([np.zeros((1, 3)), np.cumsum(vel[:-1] * dt, axis=0)])


def toy_raw_scenario(
    scenario_id: str,
    seed: int,
    teams: tuple[str, ...] = ("SSS", "EPS", "Recon", "NM", "NM"),
    samples: int = 60,
    record_hz: float = 10.0,
) -> pd.DataFrame:
    """A raw trajectory table (schema of docs/architecture.md section 1) of kinematic toy teams.

    ``teams`` lists one intent per team (``NM`` = one aircraft). Deterministic in ``seed``.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / record_hz
    time = np.arange(samples) * dt
    frames, agent_id = [], 1
    for team_id, intent in enumerate(teams, start=1):
        p2 = samples // 3 + int(rng.integers(-3, 4))
        p3 = 2 * samples // 3 + int(rng.integers(-3, 4))
        for role, vel, pos, turn, phase in _members(intent, rng, samples, dt, p2, p3):
            horiz = np.hypot(vel[:, 0], vel[:, 1])
            frames.append(pd.DataFrame({
                "time": time, "agent_id": agent_id,
                "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
                "vx": vel[:, 0], "vy": vel[:, 1], "vz": vel[:, 2],
                "roll": np.arctan(horiz * turn / G_MPS2), "pitch": np.arctan2(vel[:, 2], horiz),
                "yaw": np.arctan2(vel[:, 0], vel[:, 1]),
                "team_id": team_id, "intent": intent, "role": role, "phase": phase,
            }))
            agent_id += 1
    frames[-1] = frames[-1].iloc[samples // 4:]  # the last aircraft enters late
    df = pd.concat(frames, ignore_index=True)
    df.insert(0, "scenario_id", scenario_id)
    df["airframe"] = "f16"
    df = df.sort_values(["time", "agent_id"], kind="stable").reset_index(drop=True)
    df = df.astype({"agent_id": "int64", "team_id": "int64", "phase": "int64"})
    return df[list(RAW_COLUMNS)]


def write_raw_parquet(df: pd.DataFrame, path: str | Path, metadata: dict) -> None:
    """Write a raw table with the ``mrtgn`` JSON key-value metadata, atomically."""
    table = pa.Table.from_pandas(df, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), b"mrtgn": json.dumps(metadata).encode()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def toy_teams(rng: np.random.Generator) -> tuple[str, ...]:
    """2-3 distinct mission intents and 1-2 NM aircraft."""
    k = int(rng.integers(2, 4))
    missions = tuple(str(x) for x in rng.choice(MISSION_INTENTS, size=k, replace=False))
    return missions + ("NM",) * int(rng.integers(1, 3))


def write_toy_dataset(raw_dir: str | Path, graph_dir: str | Path, scenarios: int = 8, seed: int = 0,
                      samples: int = 60):
    """Write ``scenarios`` toy parquet files to ``raw_dir`` and build ``graph_dir`` from them.

    Returns the loaded :class:`mrtgn.dataset.GraphDataset`. Deterministic in ``seed``.
    """
    from mrtgn.dataset.build import BuildConfig, build_graphs
    from mrtgn.dataset.folder import load_graphs
    from mrtgn.dataset.splits import SplitConfig

    raw_dir = Path(raw_dir)
    rng = np.random.default_rng(seed)
    for i in range(scenarios):
        sid = f"toy_{i:03d}"
        teams = toy_teams(rng)
        sc_seed = int(rng.integers(2**31))
        df = toy_raw_scenario(sid, sc_seed, teams=teams, samples=samples)
        write_raw_parquet(df, raw_dir / f"{sid}.parquet",
                          {"generator": "mrtgn.dataset.synthetic", "seed": sc_seed, "teams": list(teams), "record_hz": 10.0})
    build_graphs(raw_dir, graph_dir, BuildConfig(splits=SplitConfig(seed=seed)))
    return load_graphs(graph_dir)
