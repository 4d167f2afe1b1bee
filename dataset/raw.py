"""Read and validate raw trajectory tables, and turn them into dense (T, N) arrays.

:func:`read_mrtgn_parquet` reads the simulator's parquet (docs/architecture.md section 1);
:func:`densify` is shared with the published-dataset reader (:mod:`mrtgn.dataset.htid`): it
checks a long table (one row per active agent per sample) and scatters it onto the sample grid.

Every problem raises :class:`MrtgnError` naming the file and the column. The one documented
repair: an agent without a row at some sample is *inactive* there (``active = False``; its
features restart at its next sample, see :mod:`mrtgn.dataset.features`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_INDEX, ROLE_INDEX

MRTGN_FLOAT_COLUMNS: tuple[str, ...] = ("time", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw")
MRTGN_INT_COLUMNS: tuple[str, ...] = ("agent_id", "team_id", "phase")
MRTGN_STR_COLUMNS: tuple[str, ...] = ("scenario_id", "intent", "role", "airframe")
TRACK_START_COLUMN = "track_start"
"""Optional bool column of an observed table (the ``radar`` observation level): True on the first
row of a new track in its slot, whose recurrent memory a model resets there."""

SAMPLING_RTOL = 1e-3
"""Allowed relative deviation of a time step from the scenario's step (float round-off)."""


@dataclass(frozen=True)
class DenseScenario:
    """A scenario on its sample grid, before feature computation (values 0 where inactive)."""

    scenario_id: str
    time: np.ndarray  # (T,) float64, s
    agent_ids: np.ndarray  # (N,) int64, ascending
    position: np.ndarray  # (T, N, 3) float64, m
    velocity: np.ndarray  # (T, N, 3) float64, m/s
    yaw: np.ndarray | None  # (T, N) float64, rad, or None
    active: np.ndarray  # (T, N) bool
    team: np.ndarray  # (T, N) int64, -1 inactive
    intent: np.ndarray  # (T, N) int64, -1 inactive
    phase: np.ndarray  # (T, N) int64, -1 inactive / unknown
    role: np.ndarray  # (T, N) int64, -1 inactive / unknown
    node_override: np.ndarray | None = None  # (T, N, 4) speed, heading, turn rate, accel or None
    track_start: np.ndarray | None = None  # (T, N) bool: a new track starts in this slot, or None


def check_numeric(df: pd.DataFrame, columns: tuple[str, ...], path: Path, *, integer: bool) -> None:
    """Columns exist, have a numeric (integer) dtype and only finite values."""
    for col in columns:
        if col not in df.columns:
            raise MrtgnError("missing column", path=path, field=col)
        dtype = df[col].dtype
        ok = pd.api.types.is_integer_dtype(dtype) if integer else pd.api.types.is_numeric_dtype(dtype)
        if not ok or pd.api.types.is_bool_dtype(dtype):
            kind = "integer" if integer else "numeric"
            raise MrtgnError(f"expected {kind} values, got dtype {dtype}", path=path, field=col)
        if not integer:
            values = df[col].to_numpy(dtype=np.float64)
            bad = ~np.isfinite(values)
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise MrtgnError(f"non-finite value {values[row]} at row {row}", path=path, field=col)


def check_sampling(grid: np.ndarray, path: Path) -> None:
    """A sorted sample grid has one constant step (within :data:`SAMPLING_RTOL`)."""
    if grid.size >= 2:
        steps = np.diff(grid)
        dt = float(np.median(steps))
        bad = np.flatnonzero(np.abs(steps - dt) > SAMPLING_RTOL * dt)
        if bad.size:
            k = int(bad[0])
            raise MrtgnError(
                f"irregular sampling: step {steps[k]:.6g} s at t={grid[k]:.6g} s, expected {dt:.6g} s",
                path=path, field="time",
            )


def densify(
    path: Path,
    time: np.ndarray,
    agent_id: np.ndarray,
    columns: dict[str, np.ndarray],
    grid: np.ndarray | None = None,
    ids: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray], dict[str, np.ndarray]]:
    """Validate a long table and scatter ``columns`` (row-aligned) onto the (T, N) grid.

    Checks: non-empty, time never decreasing, one constant sampling step, no duplicate
    (time, agent) row, at least two agents. Returns ``time (T,)``, ``agent_ids (N,)``,
    ``active (T, N)``, the ``(t_index, agent_index)`` of every row, and each column densified
    to ``(T, N, ...)`` (zeros where inactive).

    ``grid`` and ``ids``: the sample grid and agents of the truth table an *observed* table was
    drawn from (:mod:`mrtgn.dataset.observation`), already checked; the observed table may miss
    whole samples (reports are sparse), so its rows are only checked to lie on that grid.
    """
    if time.shape[0] == 0:
        raise MrtgnError("empty file: no trajectory rows", path=path)
    back = np.flatnonzero(np.diff(time) < 0)
    if back.size:
        row = int(back[0]) + 1
        raise MrtgnError(f"time goes backwards at row {row} ({time[row - 1]} -> {time[row]})", path=path, field="time")
    if grid is None:
        grid = np.unique(time)
        check_sampling(grid, path)
    else:
        on_grid = np.isin(time, grid)
        if not on_grid.all():
            row = int(np.flatnonzero(~on_grid)[0])
            raise MrtgnError(f"time {time[row]} at row {row} is not a sample of the truth", path=path, field="time")
    ids = np.unique(agent_id) if ids is None else ids
    if ids.size < 2:
        raise MrtgnError(f"fewer than two agents ({ids.size})", path=path, field="agent_id")
    t_idx = np.searchsorted(grid, time)
    a_idx = np.searchsorted(ids, agent_id)
    flat = t_idx * ids.size + a_idx
    uniq, counts = np.unique(flat, return_counts=True)
    if np.any(counts > 1):
        dup = int(uniq[np.argmax(counts > 1)])
        raise MrtgnError(
            f"duplicate row for agent {ids[dup % ids.size]} at t={grid[dup // ids.size]}", path=path, field="agent_id"
        )
    shape = (grid.size, ids.size)
    active = np.zeros(shape, dtype=bool)
    active[t_idx, a_idx] = True
    dense = {}
    for name, values in columns.items():
        fill = 0 if values.dtype.kind == "f" else -1
        out = np.full(shape + values.shape[1:], fill, dtype=values.dtype)
        out[t_idx, a_idx] = values
        dense[name] = out
    return grid, ids, active, (t_idx, a_idx), dense


def encode_names(values: np.ndarray, vocab: dict[str, int], path: Path, column: str) -> np.ndarray:
    """Map label names to ids; an unknown name is an error naming it."""
    uniq, inv = np.unique(values.astype(str), return_inverse=True)
    unknown = [str(u) for u in uniq if u not in vocab]
    if unknown:
        raise MrtgnError(f"unknown {column} {unknown[0]!r} (known: {', '.join(vocab)})", path=path, field=column)
    return np.array([vocab[u] for u in uniq], dtype=np.int64)[inv]


def _read_parquet(path: Path) -> pd.DataFrame:
    if path.stat().st_size == 0:
        raise MrtgnError("empty file", path=path)
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as err:
        # the file is named once, by the error's path: pyarrow's own text repeats it in full
        raise MrtgnError(f"not a readable parquet file ({str(err).replace(str(path), path.name)})", path=path) from None
    return table.to_pandas()


def read_mrtgn_parquet(path: str | Path, observation: Any = None, scenario_seed: int = 0) -> DenseScenario:
    """Read and validate one simulator parquet file (docs/architecture.md section 1).

    ``observation``: an observation spec of any level (:mod:`mrtgn.dataset.observation`); the
    validated truth table is replaced by what that sensor observes of it (drawn with
    ``scenario_seed``) on the truth's sample grid and agents, the labels staying the truth's.
    """
    path = Path(path)
    df = _read_parquet(path)
    check_numeric(df, MRTGN_FLOAT_COLUMNS, path, integer=False)
    check_numeric(df, MRTGN_INT_COLUMNS, path, integer=True)
    for col in MRTGN_STR_COLUMNS:
        if col not in df.columns:
            raise MrtgnError("missing column", path=path, field=col)
        if not (pd.api.types.is_string_dtype(df[col].dtype) or df[col].dtype == object):
            raise MrtgnError(f"expected strings, got dtype {df[col].dtype}", path=path, field=col)
        if df[col].isna().any():
            raise MrtgnError(f"missing value at row {int(np.flatnonzero(df[col].isna())[0])}", path=path, field=col)
    if len(df) == 0:
        raise MrtgnError("empty file: no trajectory rows", path=path)
    ids_in_file = df["scenario_id"].unique()
    if len(ids_in_file) != 1:
        raise MrtgnError(f"{len(ids_in_file)} scenario ids in one file", path=path, field="scenario_id")
    scenario_id = str(ids_in_file[0])
    grid, ids, active, rows, dense = densify(path, *_mrtgn_columns(df, path))
    track_start = _track_start(df, path, active.shape, rows)
    if observation is not None:
        from mrtgn.dataset.observation import observe

        df = observe(df, observation, scenario_seed)
        # a tracker's slots need not be the truth's agent ids: the union holds both
        ids = np.union1d(ids, df["agent_id"].to_numpy(dtype=np.int64))
        grid, ids, active, rows, dense = densify(path, *_mrtgn_columns(df, path), grid=grid, ids=ids)
        track_start = _track_start(df, path, active.shape, rows)
    return DenseScenario(
        scenario_id=scenario_id, time=grid, agent_ids=ids, active=active,
        position=dense["position"], velocity=dense["velocity"], yaw=dense["yaw"],
        team=dense["team"], intent=dense["intent"], phase=dense["phase"], role=dense["role"],
        track_start=track_start,
    )


def _mrtgn_columns(df: pd.DataFrame, path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Time, agent ids and the encoded, checked columns of a simulator table (row-aligned)."""
    time = df["time"].to_numpy(dtype=np.float64)
    agent = df["agent_id"].to_numpy(dtype=np.int64)
    columns = {
        "position": df[["x", "y", "z"]].to_numpy(dtype=np.float64),
        "velocity": df[["vx", "vy", "vz"]].to_numpy(dtype=np.float64),
        "yaw": df["yaw"].to_numpy(dtype=np.float64),
        "team": df["team_id"].to_numpy(dtype=np.int64),
        "intent": encode_names(df["intent"].to_numpy(), INTENT_INDEX, path, "intent"),
        "role": encode_names(df["role"].to_numpy(), ROLE_INDEX, path, "role"),
        "phase": df["phase"].to_numpy(dtype=np.int64),
    }
    bad_phase = ~np.isin(columns["phase"], (0, 1, 2, 3))
    if bad_phase.any():
        row = int(np.flatnonzero(bad_phase)[0])
        raise MrtgnError(f"phase {columns['phase'][row]} at row {row} not in 0..3", path=path, field="phase")
    return time, agent, columns


def _track_start(df: pd.DataFrame, path: Path, shape: tuple[int, int], rows: tuple[np.ndarray, np.ndarray],
                 ) -> np.ndarray | None:
    """``(T, N)`` the optional ``track_start`` column (a new track in a reused slot), or None."""
    if TRACK_START_COLUMN not in df.columns:
        return None
    if not pd.api.types.is_bool_dtype(df[TRACK_START_COLUMN].dtype):
        raise MrtgnError(f"expected bool, got dtype {df[TRACK_START_COLUMN].dtype}", path=path,
                         field=TRACK_START_COLUMN)
    track_start = np.zeros(shape, dtype=bool)
    track_start[rows] = df[TRACK_START_COLUMN].to_numpy(dtype=bool)
    return track_start
