"""CSV track tables (one row per time and aircraft, a header, names case-insensitive) -> tracks.

Columns: ``time, id`` and either ``x, y, z`` (the project frame, :mod:`mrtgn.sim.frames`) or
``lat, lon, alt`` (degrees, geodetic; the origin is ``origin=(lat, lon)`` or else the first
row's). Optional: ``vx, vy, vz`` and ``yaw`` (radians, clockwise from north, as in the raw
tables). ``units`` (``m``/``ft``) scales positions and altitude, ``speed_units`` (``mps``/``kt``)
the velocities. Output: ``time, agent_id, x, y, z`` (m) plus whichever optional columns were
given (m/s, rad) and, for lat/lon input, ``lat, lon, alt_m``; sorted by time, agent_id. No
resampling here (``predict`` does that); aircraft may appear and leave.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from mrtgn.errors import MrtgnError
from mrtgn.sim.frames import EnuProjector, GeoOrigin

FT_M = 0.3048
KT_MPS = 1852.0 / 3600.0
UNITS = {"m": 1.0, "ft": FT_M}
SPEED_UNITS = {"mps": 1.0, "kt": KT_MPS}
OPTIONAL = ("vx", "vy", "vz", "yaw")


def read_track_csv(path: str | Path, *, units: str = "m", speed_units: str = "mps",
                   origin: tuple[float, float] | None = None) -> pd.DataFrame:
    """The tracks of a CSV file (see the module docstring); ``df.attrs['origin']`` holds the
    :class:`GeoOrigin` used for lat/lon input (None for x/y/z input)."""
    path = Path(path)
    if units not in UNITS:
        raise MrtgnError(f"unknown units {units!r} (m or ft)", path=path, field="units")
    if speed_units not in SPEED_UNITS:
        raise MrtgnError(f"unknown speed units {speed_units!r} (mps or kt)", path=path, field="speed_units")
    if not path.exists():
        raise MrtgnError("file not found", path=path)
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as err:
        raise MrtgnError(f"not a readable CSV file: {str(err).splitlines()[0] if str(err) else err}",
                         path=path) from None
    cols: dict[str, str] = {}
    for c in raw.columns:
        key = str(c).strip().lower()
        if key in cols:
            raise MrtgnError(f"column {key!r} given twice (names are case-insensitive)", path=path, field=key)
        cols[key] = c
    geo = not {"x", "y", "z"} <= cols.keys() and {"lat", "lon", "alt"} <= cols.keys()
    need = ["time", "id"] + (["lat", "lon", "alt"] if geo else ["x", "y", "z"])
    missing = [c for c in need if c not in cols]
    if missing:
        raise MrtgnError(f"missing column {missing[0]!r} (needs time, id and x, y, z or lat, lon, alt)",
                         path=path, field=missing[0])

    def column(name: str) -> np.ndarray:
        text = raw[cols[name]].astype(str).str.strip()
        values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=np.float64)
        bad = ~np.isfinite(values)
        if bad.any():
            k = int(np.argmax(bad))
            raise MrtgnError(f"bad number {text.iloc[k]!r} on line {k + 2}", path=path, field=name)
        return values

    time = column("time")
    ids = column("id")
    frac = ids != np.round(ids)
    if frac.any():
        k = int(np.argmax(frac))
        raise MrtgnError(f"id {raw[cols['id']].iloc[k]!r} on line {k + 2} is not an integer", path=path, field="id")
    out = {"time": time, "agent_id": ids.astype(np.int64)}
    scale = UNITS[units]
    geo_origin = None
    if geo:
        lat, lon, alt = column("lat"), column("lon"), column("alt") * scale
        if len(lat):
            o_lat, o_lon = origin if origin is not None else (float(lat[0]), float(lon[0]))
            try:
                geo_origin = GeoOrigin(float(o_lat), float(o_lon))
            except ValueError as err:
                raise MrtgnError(str(err), path=path, field="origin") from None
            projector = EnuProjector(geo_origin)
            en = np.array([projector.to_en(a, b) for a, b in zip(lat, lon)], dtype=np.float64).reshape(-1, 2)
        else:
            en = np.zeros((0, 2))
        out.update(x=en[:, 0], y=en[:, 1], z=alt)
    else:
        out.update(x=column("x") * scale, y=column("y") * scale, z=column("z") * scale)
    for name in OPTIONAL:
        if name in cols:
            out[name] = column(name) * (SPEED_UNITS[speed_units] if name != "yaw" else 1.0)
    if geo:
        out.update(lat=lat, lon=lon, alt_m=alt)
    df = pd.DataFrame(out)
    dup = df.duplicated(["time", "agent_id"])
    if dup.any():
        k = int(np.argmax(dup.to_numpy()))
        raise MrtgnError(f"id {df.agent_id.iloc[k]} appears twice at time {df.time.iloc[k]} (line {k + 2})",
                         path=path, field="id")
    df = df.sort_values(["time", "agent_id"], kind="stable").reset_index(drop=True)
    df.attrs["origin"] = geo_origin
    return df
