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
"""

from __future__ import annotations

import math
from pathlib import Path

from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_text
from mrtgn.sim.frames import EnuProjector, GeoOrigin
from mrtgn.sim.missions import TargetTrack
from mrtgn.sim.scenario import scenario_from_dict

REFERENCE_TIME = "2026-01-01T00:00:00Z"
"""Fixed, so an export is a pure function of the recording."""

TEAM_COLOURS = ("Red", "Blue", "Green", "Orange", "Violet", "Cyan", "Yellow")
NM_COLOUR = "Grey"
TARGET_TYPES = {"ground": "Ground+Static+Building", "ship": "Sea+Watercraft", "moving": "Ground+Vehicle"}
TARGET_ID_BASE = 0x10000
"""Targets get ids above every aircraft id (aircraft: agent_id + 1, ACMI ids must be non-zero)."""


def export_acmi(trajectory_file: str | Path, out_file: str | Path) -> int:
    """Write the ACMI text of ``trajectory_file``; returns the number of aircraft objects."""
    from mrtgn.sim.recorder import read_trajectory

    path = Path(trajectory_file)
    df, meta = _read(path, read_trajectory)
    if "scenario" not in meta:
        raise MrtgnError("no mrtgn metadata: not a trajectory file written by `mrtgn simulate`", path=path)
    scenario = scenario_from_dict(meta["scenario"], path)
    o = scenario.origin
    projector = EnuProjector(GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m))
    mission_teams = [t.id for t in scenario.teams if t.mission != "NM"]
    colour = {tid: TEAM_COLOURS[k % len(TEAM_COLOURS)] for k, tid in enumerate(mission_teams)}
    tracks = [TargetTrack(t) for t in scenario.targets]

    lines = [
        "FileType=text/acmi/tacview",
        "FileVersion=2.2",
        f"0,ReferenceTime={REFERENCE_TIME}",
        f"0,ReferenceLongitude={o.lon_deg:.6f}",
        f"0,ReferenceLatitude={o.lat_deg:.6f}",
        f"0,Title=mrtgn scenario {scenario.id}",
        "0,DataSource=mrtgn simulate (JSBSim)",
    ]
    seen: set[int] = set()
    previous: set[int] = set()
    for time_s, frame in df.groupby("time", sort=True):
        lines.append(f"#{time_s:.2f}")
        now = set(int(a) for a in frame.agent_id)
        for gone in sorted(previous - now):
            lines.append(f"-{gone + 1:x}")
        for row in frame.itertuples(index=False):
            agent = int(row.agent_id)
            lat, lon, alt = projector.to_geodetic(row.x, row.y, row.z)
            line = (
                f"{agent + 1:x},T={lon - o.lon_deg:.7f}|{lat - o.lat_deg:.7f}|{alt:.1f}|"
                f"{math.degrees(row.roll):.1f}|{math.degrees(row.pitch):.1f}|{math.degrees(row.yaw) % 360.0:.1f}"
            )
            if agent not in seen:
                seen.add(agent)
                team = int(row.team_id)
                line += (
                    f",Type=Air+FixedWing,Name={row.airframe} {row.role} #{agent}"
                    f",Coalition=Team {team} {row.intent},Color={colour.get(team, NM_COLOUR)}"
                    f",Group={row.intent} {row.role}"
                )
            lines.append(line)
        for k, track in enumerate(tracks):
            x, y = track.position(float(time_s))
            lat, lon, alt = projector.to_geodetic(x, y, 0.0)
            line = f"{TARGET_ID_BASE + k:x},T={lon - o.lon_deg:.7f}|{lat - o.lat_deg:.7f}|{alt:.1f}"
            if time_s == df.time.iloc[0]:
                line += f",Type={TARGET_TYPES[track.spec.kind]},Name=target {track.spec.id},Color=Grey"
            lines.append(line)
        previous = now
    atomic_write_text(out_file, "\n".join(lines) + "\n")
    return len(seen)


def _read(path: Path, reader):
    if not path.exists():
        raise MrtgnError("file not found", path=path)
    try:
        return reader(path)
    except (OSError, ValueError) as err:
        raise MrtgnError(f"not a readable trajectory parquet file: {err}", path=path) from None
