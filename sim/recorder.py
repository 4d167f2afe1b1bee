"""Recording a scenario: trajectory and event tables in the raw parquet contract.

Layout and dtypes follow ``docs/architecture.md`` section 1: ``<scenario_id>.parquet`` (one row
per active aircraft per recorded sample, sorted by (time, agent_id)) with key-value metadata key
``mrtgn`` (JSON: resolved scenario, seed, rates, package versions) and
``<scenario_id>.events.parquet``. A recorded row is kept as one small tuple (time, agent id, the
aircraft's state, its labels, its phase): one list append per aircraft per sample, the cheapest
thing Python offers; the columns are built once at the end.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from mrtgn.io import atomic_path
from mrtgn.sim.frames import wrap_pi

TRAJECTORY_SCHEMA = pa.schema(
    [
        ("scenario_id", pa.string()),
        ("time", pa.float64()),
        ("agent_id", pa.int64()),
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("z", pa.float64()),
        ("vx", pa.float64()),
        ("vy", pa.float64()),
        ("vz", pa.float64()),
        ("roll", pa.float64()),
        ("pitch", pa.float64()),
        ("yaw", pa.float64()),
        ("team_id", pa.int64()),
        ("intent", pa.string()),
        ("role", pa.string()),
        ("phase", pa.int64()),
        ("airframe", pa.string()),
    ]
)

EVENT_SCHEMA = pa.schema(
    [
        ("scenario_id", pa.string()),
        ("time", pa.float64()),
        ("agent_id", pa.int64()),
        ("kind", pa.string()),
        ("target", pa.string()),
        ("detail", pa.string()),
    ]
)

EVENT_KINDS: tuple[str, ...] = ("spawn", "exit", "phase", "detect", "engage")

METADATA_KEY = b"mrtgn"


def package_versions() -> dict[str, str]:
    """Versions written into every trajectory file's metadata."""
    import jsbsim
    import numpy

    from mrtgn import __version__

    return {
        "mrtgn": __version__,
        "jsbsim": jsbsim.__version__,
        "numpy": numpy.__version__,
        "pyarrow": pa.__version__,
        "python": platform.python_version(),
    }


class Recorder:
    """Collects the rows of one scenario run.

    ``sample`` must be called in (time, agent_id) order: the world loop walks samples in time
    and active aircraft in sorted id order, so the table needs no sort.
    """

    def __init__(self, scenario_id: str):
        self.scenario_id = scenario_id
        self._rows: list[tuple[float, int, Any, tuple[int, str, str, str], int]] = []
        self._events: list[tuple] = []

    def sample_labelled(self, time_s: float, agent_id: int, state: Any, labels: tuple[int, str, str, str],
                        phase: int) -> None:
        """One row: ``state`` is an AircraftState in the scenario's ENU frame, ``labels`` the
        labels that never change for an aircraft, in one tuple: (team_id, intent, role, airframe)."""
        self._rows.append((time_s, agent_id, state, labels, phase))

    def event(self, time_s: float, agent_id: int, kind: str, target: str = "", detail: str = "") -> None:
        if kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind {kind!r}")
        self._events.append((self.scenario_id, time_s, agent_id, kind, target, detail))

    @property
    def num_rows(self) -> int:
        return len(self._rows)

    @property
    def events(self) -> list[tuple]:
        return list(self._events)

    def trajectory_table(self, metadata: dict[str, Any]) -> pa.Table:
        rows = self._rows
        states = [r[2] for r in rows]
        labels = [r[3] for r in rows]
        columns = [
            [self.scenario_id] * len(rows),
            [r[0] for r in rows],
            [r[1] for r in rows],
            [s.x_m for s in states], [s.y_m for s in states], [s.z_m for s in states],
            [s.vx_mps for s in states], [s.vy_mps for s in states], [s.vz_mps for s in states],
            [s.roll_rad for s in states], [s.pitch_rad for s in states], [wrap_pi(s.yaw_rad) for s in states],
            [lab[0] for lab in labels], [lab[1] for lab in labels], [lab[2] for lab in labels],
            [r[4] for r in rows],
            [lab[3] for lab in labels],
        ]
        table = pa.Table.from_arrays([pa.array(col, type=f.type) for col, f in zip(columns, TRAJECTORY_SCHEMA)],
                                     schema=TRAJECTORY_SCHEMA)
        return table.replace_schema_metadata({METADATA_KEY: json.dumps(metadata, sort_keys=True).encode()})

    def events_table(self) -> pa.Table:
        return _table(self._events, EVENT_SCHEMA)


def _table(rows: list[tuple], schema: pa.Schema) -> pa.Table:
    columns = list(zip(*rows)) if rows else [[] for _ in schema]
    return pa.Table.from_arrays([pa.array(col, type=f.type) for col, f in zip(columns, schema)], schema=schema)


def trajectory_path(out_dir: str | Path, scenario_id: str) -> Path:
    return Path(out_dir) / f"{scenario_id}.parquet"


def events_path(out_dir: str | Path, scenario_id: str) -> Path:
    return Path(out_dir) / f"{scenario_id}.events.parquet"


def write_tables(out_dir: str | Path, scenario_id: str, trajectory: pa.Table, events: pa.Table) -> Path:
    """Write events first, then the trajectory, each atomically.

    The trajectory file is the marker of a finished scenario (resume looks for it), so it is
    moved into place last.
    """
    with atomic_path(events_path(out_dir, scenario_id)) as tmp:
        pq.write_table(events, tmp)
    path = trajectory_path(out_dir, scenario_id)
    with atomic_path(path) as tmp:
        pq.write_table(trajectory, tmp)
    return path


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The ``mrtgn`` metadata JSON of a trajectory file."""
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta[METADATA_KEY]) if METADATA_KEY in meta else {}


def read_trajectory(path: str | Path):
    """(pandas DataFrame, metadata dict) of a trajectory file."""
    table = pq.read_table(path)
    meta = table.schema.metadata or {}
    return table.to_pandas(), (json.loads(meta[METADATA_KEY]) if METADATA_KEY in meta else {})


def read_events(path: str | Path):
    return pq.read_table(path).to_pandas()
