"""Tacview ACMI 2.2 text export of a recorded scenario.

Format (Tacview's "ACMI flight recordings 2.2" text flavour): a header
``FileType=text/acmi/tacview`` / ``FileVersion=2.2``, global properties on object ``0``
(reference time, reference longitude/latitude, title), then frames ``#<seconds>`` each followed
by ``<hex id>,T=<lon>|<lat>|<alt>|<roll>|<pitch>|<yaw>`` lines. Longitude and latitude are offsets
in degrees from the reference point, altitude metres MSL, attitude degrees (yaw = true heading).
An object's static properties (Type, Name, Coalition, Color, Group) come with its first line; a
line ``-<hex id>`` removes it when it leaves.

Aircraft are ``Air+FixedWing`` named ``<airframe> <role> #<agent>``; each team is a coalition
(``Team <id> <intent>``) with its own colour (NM aircraft grey); targets are ground or sea objects.

:func:`acmi_text` takes an optional overlay of per-frame aircraft properties (what ``mrtgn
export-acmi --predictions`` uses, :mod:`mrtgn.eval.replay`); without one the text is exactly the
plain export.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Mapping

import pandas as pd

from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_text
from mrtgn.sim.frames import EnuProjector, GeoOrigin
from mrtgn.sim.missions import TargetTrack
from mrtgn.sim.scenario import Scenario, scenario_from_dict

REFERENCE_TIME = "2026-01-01T00:00:00Z"
"""Fixed, so an export is a pure function of the recording."""

DATA_SOURCE = "mrtgn simulate (JSBSim)"
"""The export's ``DataSource`` global property."""
MRTGN_SOURCE_PREFIX = "mrtgn "
"""How every ``DataSource`` mrtgn writes starts: a reader knows the file is mrtgn's own, whose
aircraft ids are agent id + 1."""

TEAM_COLOURS = ("Red", "Blue", "Green", "Orange", "Violet", "Cyan", "Yellow")
NM_COLOUR = "Grey"
TARGET_TYPES = {"ground": "Ground+Static+Building", "ship": "Sea+Watercraft", "moving": "Ground+Vehicle"}
TARGET_ID_BASE = 0x10000
"""Targets get ids above every aircraft id (aircraft: agent_id + 1, ACMI ids must be non-zero)."""


AircraftOverlay = Callable[[int, int], Mapping[str, str]]
"""``(frame index, agent id) -> properties`` for that aircraft's line of that frame: what
:func:`acmi_text` adds to (or replaces in) the aircraft's own properties (Name, Color, ...).
Frame k is the k-th distinct time of the recording. A property is written when it first
appears and again only when its value changes (Tacview keeps the last value), values escaped."""


def read_recording(trajectory_file: str | Path) -> tuple[pd.DataFrame, Scenario]:
    """The trajectory table and the resolved scenario of a file written by ``mrtgn simulate``."""
    from mrtgn.sim.recorder import read_trajectory

    path = Path(trajectory_file)
    df, meta = _read(path, read_trajectory)
    if "scenario" not in meta:
        raise MrtgnError("no mrtgn metadata: not a trajectory file written by `mrtgn simulate`", path=path)
    return df, scenario_from_dict(meta["scenario"], path)


def export_acmi(trajectory_file: str | Path, out_file: str | Path) -> int:
    """Write the ACMI text of ``trajectory_file``; returns the number of aircraft objects."""
    df, scenario = read_recording(trajectory_file)
    text, n = acmi_text(df, scenario)
    atomic_write_text(out_file, text)
    return n


def acmi_text(df: pd.DataFrame, scenario: Scenario, overlay: AircraftOverlay | None = None,
              comments: str | None = None) -> tuple[str, int]:
    """(ACMI text, number of aircraft objects) of a recording; ``overlay`` adds per-frame
    aircraft properties (see :data:`AircraftOverlay`), ``comments`` a global ``Comments``."""
    o = scenario.origin
    projector = EnuProjector(GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m))
    mission_teams = [t.id for t in scenario.teams if t.mission != "NM"]
    colour = {tid: TEAM_COLOURS[k % len(TEAM_COLOURS)] for k, tid in enumerate(mission_teams)}
    tracks = [TargetTrack(t) for t in scenario.targets]
    first_time = df.time.iloc[0]

    def static(row) -> dict[str, str]:
        team = int(row.team_id)
        return {"Type": "Air+FixedWing", "Name": f"{row.airframe} {row.role} #{int(row.agent_id)}",
                "Coalition": f"Team {team} {row.intent}", "Color": colour.get(team, NM_COLOUR),
                "Group": f"{row.intent} {row.role}"}

    def targets(time_s: float) -> list[str]:
        lines = []
        for k, track in enumerate(tracks):
            x, y = track.position(float(time_s))
            lat, lon, alt = projector.to_geodetic(x, y, 0.0)
            line = f"{TARGET_ID_BASE + k:x},T={lon - o.lon_deg:.7f}|{lat - o.lat_deg:.7f}|{alt:.1f}"
            if time_s == first_time:
                line += f",Type={TARGET_TYPES[track.spec.kind]},Name=target {track.spec.id},Color=Grey"
            lines.append(line)
        return lines

    return tracks_acmi_text(df, GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m), f"mrtgn scenario {scenario.id}",
                            DATA_SOURCE, static, overlay=overlay, comments=comments, objects=targets)


def tracks_acmi_text(df: pd.DataFrame, origin: GeoOrigin, title: str, data_source: str,
                     static: Callable[[object], Mapping[str, str]], overlay: AircraftOverlay | None = None,
                     comments: str | None = None, objects: Callable[[float], list[str]] | None = None
                     ) -> tuple[str, int]:
    """(ACMI text, number of aircraft objects) of aircraft tracks: ``df`` with ``time,
    agent_id, x, y, z, roll, pitch, yaw`` (project frame around ``origin``; m, rad), one row per
    aircraft and sample, sorted by time. ``static(row)`` gives an aircraft's properties on its
    first line (Type, Name, Color, ...), ``overlay`` per-frame ones (:data:`AircraftOverlay`),
    ``objects(time_s)`` the lines of other objects in each frame (the targets of a scenario).
    Aircraft ids are agent id + 1 (ACMI ids are non-zero); an aircraft absent from a frame is
    removed (``-id``); coming back, it gets its overlay properties again, not its static ones."""
    projector = EnuProjector(origin)
    lines = [
        "FileType=text/acmi/tacview",
        "FileVersion=2.2",
        f"0,ReferenceTime={REFERENCE_TIME}",
        f"0,ReferenceLongitude={origin.lon_deg:.6f}",
        f"0,ReferenceLatitude={origin.lat_deg:.6f}",
        f"0,Title={title}",
        f"0,DataSource={data_source}",
    ]
    if comments is not None:
        lines.append(f"0,Comments={escape(comments)}")
    seen: set[int] = set()
    previous: set[int] = set()
    written: dict[int, dict[str, str]] = {}  # overlay properties last written, per aircraft
    for k_frame, (time_s, frame) in enumerate(df.groupby("time", sort=True)):
        lines.append(f"#{time_s:.2f}")
        now = set(int(a) for a in frame.agent_id)
        for gone in sorted(previous - now):
            lines.append(f"-{gone + 1:x}")
            written.pop(gone, None)  # a removed object comes back without its properties
        for row in frame.itertuples(index=False):
            agent = int(row.agent_id)
            lat, lon, alt = projector.to_geodetic(row.x, row.y, row.z)
            line = (
                f"{agent + 1:x},T={lon - origin.lon_deg:.7f}|{lat - origin.lat_deg:.7f}|{alt:.1f}|"
                f"{math.degrees(row.roll):.1f}|{math.degrees(row.pitch):.1f}|{math.degrees(row.yaw) % 360.0:.1f}"
            )
            extra = {} if overlay is None else {key: escape(str(v)) for key, v in overlay(k_frame, agent).items()}
            if agent not in seen:
                seen.add(agent)
                own = static(row)
                line += "".join(f",{key}={extra.get(key, v)}" for key, v in own.items())
                line += "".join(f",{key}={v}" for key, v in extra.items() if key not in own)
                written[agent] = extra
            elif extra:
                last = written.setdefault(agent, {})
                line += "".join(f",{key}={v}" for key, v in extra.items() if last.get(key) != v)
                last.update(extra)
            lines.append(line)
        if objects is not None:
            lines += objects(time_s)
        previous = now
    return "\n".join(lines) + "\n", len(seen)


def escape(value: str) -> str:
    """An ACMI property value: backslashes and commas (the property separator) escaped, and each
    line break preceded by a backslash (Tacview's continuation), so a multi-line value stays one
    record instead of starting a new line of the file."""
    value = value.replace("\r\n", "\n").replace("\r", "\n")
    return value.replace("\\", "\\\\").replace(",", "\\,").replace("\n", "\\\n")


def _read(path: Path, reader):
    if not path.exists():
        raise MrtgnError("file not found", path=path)
    try:
        return reader(path)
    except (OSError, ValueError) as err:
        raise MrtgnError(f"not a readable trajectory parquet file: {err}", path=path) from None
