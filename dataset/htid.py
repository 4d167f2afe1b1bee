"""Reader of the published dataset's CSVs (Heterogeneous-Team-Intent-Dataset).

Format (``/work/shared/notes/published-dataset.md``): ``scenario_XX.csv`` with header
``time,id,x,y,z,vx,vy,vz,yaw,pitch,roll,Team_id,Intent_id`` and, optionally beside it,
``scenario_XX_nodefeatures.csv`` with ``time,id,pos_x,pos_y,pos_z,vel_x,vel_y,vel_z,speed,
heading_angle,turn_rate,acceleration,Team_id,Intent_id``.

Quirks handled here:

- ids (and team/intent numbers) written as floats (``1.0``): accepted when integral;
- trailing padding rows of empty fields: dropped (a row with *some* empty fields is an error);
- velocities all zero at the first sample: kept as recorded; heading falls back to yaw there
  (:func:`mrtgn.dataset.features.speed_heading`), and the next sample's acceleration shows the
  start-up spike that the published node features also have (robust normalisation handles it);
- ``Intent_id`` 1..5 is mapped by *name* (:data:`HTID_INTENTS`) to :data:`mrtgn.labels.INTENT_NAMES`;
- all NM aircraft of a scenario share one team number in the source; mrtgn's convention is that
  every NM aircraft is its own team (docs/architecture.md section 1), so each NM aircraft gets a
  fresh team id above the scenario's largest;
- no phase or role labels: both are -1 (unknown);
- angles: SCRIMMAGE's local frame is ENU (x east, y north) and its ``yaw`` and
  ``heading_angle`` are counter-clockwise from east (``atan2(vy, vx)``; 0 at the zero-velocity
  first sample). mrtgn's heading is the compass convention (clockwise from north,
  ``atan2(vx, vy)``), so both are converted: ``heading = wrap(pi/2 - angle)`` and
  ``turn_rate = -turn_rate``; speed and acceleration are unchanged.

Where the node-feature CSV exists (beside the raw CSV, or in the published layout
``Raw/scenario_XX.csv`` + ``Node Features/scenario_XX_nodefeatures.csv``), its speed, heading,
turn rate and acceleration are used as given (converted as above, spikes included); otherwise
they are computed like for simulator data.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from mrtgn.dataset.features import wrap_angle
from mrtgn.dataset.raw import DenseScenario, check_numeric, densify
from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_INDEX

HTID_INTENTS: dict[int, str] = {1: "SSS", 2: "EPS", 3: "ASS", 4: "Recon", 5: "NM"}
"""The published ``Intent_id`` numbering, by name."""

RAW_COLUMNS: tuple[str, ...] = ("time", "id", "x", "y", "z", "vx", "vy", "vz", "yaw", "pitch", "roll", "Team_id", "Intent_id")
NODE_COLUMNS: tuple[str, ...] = ("time", "id", "speed", "heading_angle", "turn_rate", "acceleration")
NODE_SUFFIX = "_nodefeatures"


PUBLISHED_RAW_DIR = "Raw"
PUBLISHED_NODE_DIR = "Node Features"


def compass_angle(angle_ccw_from_east: np.ndarray) -> np.ndarray:
    """SCRIMMAGE angle (counter-clockwise from east) -> mrtgn heading (clockwise from north)."""
    return wrap_angle(math.pi / 2 - angle_ccw_from_east)


def node_feature_path(raw_csv: Path) -> Path:
    """The node-feature CSV of a raw CSV: beside it, else in the published ``Node Features`` folder."""
    name = raw_csv.stem + NODE_SUFFIX + ".csv"
    beside = raw_csv.with_name(name)
    published = raw_csv.parent.parent / PUBLISHED_NODE_DIR / name
    return published if not beside.exists() and published.exists() else beside


def discover_htid(raw_dir: Path) -> list[Path]:
    """Raw trajectory CSVs of a folder, or of its ``Raw`` subfolder (the published layout)."""
    if not any(raw_dir.glob("*.csv")) and (raw_dir / PUBLISHED_RAW_DIR).is_dir():
        raw_dir = raw_dir / PUBLISHED_RAW_DIR
    return sorted(p for p in raw_dir.glob("*.csv") if not p.stem.endswith(NODE_SUFFIX))


def _read_csv(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    if path.stat().st_size == 0:
        raise MrtgnError("empty file", path=path)
    try:
        df = pd.read_csv(path, skipinitialspace=True, encoding="utf-8-sig")  # tolerate a BOM
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise MrtgnError(f"not a readable CSV ({str(err).strip()})", path=path) from None
    df.columns = [str(c).strip() for c in df.columns]
    for col in columns:
        if col not in df.columns:
            raise MrtgnError("missing column", path=path, field=col)
    df = df[list(columns)]
    padding = df.isna().all(axis=1)
    df = df[~padding].reset_index(drop=True)
    if len(df) == 0:
        raise MrtgnError("empty file: no trajectory rows", path=path)
    check_numeric(df, columns, path, integer=False)
    return df


def _integral(df: pd.DataFrame, col: str, path: Path) -> np.ndarray:
    values = df[col].to_numpy(dtype=np.float64)
    rounded = np.round(values)
    bad = np.flatnonzero(rounded != values)
    if bad.size:
        raise MrtgnError(f"non-integral value {values[bad[0]]} at row {int(bad[0])}", path=path, field=col)
    return rounded.astype(np.int64)


def read_htid_csv(path: str | Path) -> DenseScenario:
    """Read one published scenario (and its node-feature CSV where present)."""
    path = Path(path)
    df = _read_csv(path, RAW_COLUMNS)
    time = df["time"].to_numpy(dtype=np.float64)
    agent = _integral(df, "id", path)
    team = _integral(df, "Team_id", path)
    intent_num = _integral(df, "Intent_id", path)
    unknown = ~np.isin(intent_num, list(HTID_INTENTS))
    if unknown.any():
        row = int(np.flatnonzero(unknown)[0])
        raise MrtgnError(f"unknown intent number {intent_num[row]} at row {row} (known 1..5)", path=path, field="Intent_id")
    intent = np.array([INTENT_INDEX[HTID_INTENTS[int(k)]] for k in intent_num], dtype=np.int64)
    columns = {
        "position": df[["x", "y", "z"]].to_numpy(dtype=np.float64),
        "velocity": df[["vx", "vy", "vz"]].to_numpy(dtype=np.float64),
        "yaw": compass_angle(df["yaw"].to_numpy(dtype=np.float64)),
        "team": team,
        "intent": intent,
    }
    grid, ids, active, (t_idx, a_idx), dense = densify(path, time, agent, columns)
    team_dense = _split_nm_team(dense["team"], dense["intent"], active)
    unknown_labels = np.full(active.shape, -1, dtype=np.int64)
    override = None
    node_path = node_feature_path(path)
    if node_path.exists():
        override = _read_node_features(node_path, grid, ids, active)
    return DenseScenario(
        scenario_id=path.stem, time=grid, agent_ids=ids, active=active,
        position=dense["position"], velocity=dense["velocity"], yaw=dense["yaw"],
        team=team_dense, intent=dense["intent"], phase=unknown_labels, role=unknown_labels.copy(),
        node_override=override,
    )


def _split_nm_team(team: np.ndarray, intent: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Give each NM agent (column) its own team id, numbered above the largest source team."""
    team = team.copy()
    nm = active & (intent == INTENT_INDEX["NM"])
    next_id = int(team[active].max()) + 1
    for col in np.flatnonzero(nm.any(axis=0)):
        team[nm[:, col], col] = next_id
        next_id += 1
    return team


def _read_node_features(path: Path, grid: np.ndarray, ids: np.ndarray, active: np.ndarray) -> np.ndarray:
    """``(T, N, 4)`` speed, heading, turn rate, acceleration from the node-feature CSV (compass angles)."""
    df = _read_csv(path, NODE_COLUMNS)
    time = df["time"].to_numpy(dtype=np.float64)
    agent = _integral(df, "id", path)
    t_idx = np.searchsorted(grid, time)
    a_idx = np.searchsorted(ids, agent)
    inside = (t_idx < grid.size) & (a_idx < ids.size)
    inside[inside] &= np.isclose(grid[t_idx[inside]], time[inside], rtol=0, atol=1e-6)
    inside[inside] &= ids[a_idx[inside]] == agent[inside]
    if not inside.all():
        row = int(np.flatnonzero(~inside)[0])
        raise MrtgnError(f"row {row} (t={time[row]}, id={agent[row]}) has no trajectory row", path=path, field="id")
    flat = t_idx * ids.size + a_idx
    uniq, counts = np.unique(flat, return_counts=True)
    if np.any(counts > 1):
        dup = int(uniq[np.argmax(counts > 1)])
        raise MrtgnError(f"duplicate row for id {ids[dup % ids.size]} at t={grid[dup // ids.size]}", path=path, field="id")
    out = np.zeros(active.shape + (4,), dtype=np.float64)
    seen = np.zeros(active.shape, dtype=bool)
    out[t_idx, a_idx] = df[list(NODE_COLUMNS[2:])].to_numpy(dtype=np.float64)
    seen[t_idx, a_idx] = True
    out[..., 1] = compass_angle(out[..., 1])
    out[..., 2] = -out[..., 2]
    missing = active & ~seen
    if missing.any():
        t, a = np.argwhere(missing)[0]
        raise MrtgnError(f"no row for id {ids[a]} at t={grid[t]}", path=path, field="id")
    return out
