"""Tacview ACMI 2.1/2.2 text recordings (plain or ``.zip.acmi``) -> aircraft tracks.

Reads the header (``FileType=text/acmi/tacview``, ``FileVersion=2.1|2.2``), the global object
``0`` (``ReferenceLongitude``, ``ReferenceLatitude``, ``ReferenceTime``), ``#<seconds>`` frames,
object lines ``<hex id>,T=...,Key=Value,...`` and ``-<hex id>`` removals. ``T`` comes in the
spec's four shapes (an empty field keeps the previous value; lon/lat are degree offsets from the
reference point, alt metres MSL):

- 3 fields ``lon|lat|alt``;  5 ``lon|lat|alt|u|v``;  6 ``lon|lat|alt|roll|pitch|yaw``;
- 9 ``lon|lat|alt|roll|pitch|yaw|u|v|heading``.

Property values may hold escaped commas (``\\,``), escaped backslashes and line breaks (a ``\\``
at line end continues the record). Only objects whose ``Type`` has the ``Air`` tag are kept.

One row per frame and aircraft *updated in that frame* (an ACMI object that is not written keeps
its state; no resampling here, that is ``predict``'s job): ``time`` (s from the first frame),
``agent_id`` (the hex id as an int), ``name``, ``lat``, ``lon``, ``alt_m`` and ``x, y, z`` in the
project frame (:mod:`mrtgn.sim.frames`, not a tangent-plane ENU) around the reference point.
mrtgn's own export (:mod:`mrtgn.sim.acmi`) writes id = agent id + 1; this reader does not undo
that (the caller that knows the source does).
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import pandas as pd

from mrtgn.errors import MrtgnError
from mrtgn.sim.frames import EnuProjector, GeoOrigin

VERSIONS = ("2.1", "2.2")
FILE_TYPE = "text/acmi/tacview"
COLUMNS = ["time", "agent_id", "name", "lat", "lon", "alt_m", "x", "y", "z"]
_T_SLOTS = {3: (0, 1, 2), 5: (0, 1, 2, 6, 7), 6: (0, 1, 2, 3, 4, 5), 9: tuple(range(9))}
"""Which of the nine state slots (lon lat alt roll pitch yaw u v heading) each T shape fills."""


def read_acmi(path: str | Path) -> pd.DataFrame:
    """The aircraft tracks of an ACMI file (columns :data:`COLUMNS`, sorted by time, agent_id).

    ``df.attrs`` holds ``origin`` (:class:`GeoOrigin` of the reference point) and
    ``reference_time`` (the ``ReferenceTime`` string or None), ``time_offset_s`` (the first
    frame's time, relative to ``ReferenceTime``) and ``data_source`` (the ``DataSource`` global
    property or None: mrtgn's own export names itself there)."""
    path = Path(path)
    return _parse(path, _text(path))


def _text(path: Path) -> str:
    if not path.exists():
        raise MrtgnError("file not found", path=path)
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as zf:
                names = [n for n in zf.namelist() if not n.endswith("/")]
                if not names:
                    raise MrtgnError("empty zip archive", path=path, field="zip")
                data = zf.read(names[0])
        else:
            data = path.read_bytes()
    except (OSError, zipfile.BadZipFile) as err:
        raise MrtgnError(f"cannot read: {err}", path=path) from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise MrtgnError(f"not UTF-8 text (byte {err.start}); binary ACMI is not supported",
                         path=path, field="encoding") from None


def _records(text: str):
    """(1-based line number, record) with continuation lines (odd trailing ``\\``) joined."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    k = 0
    while k < len(lines):
        start, rec = k + 1, lines[k]
        while _continues(rec) and k + 1 < len(lines):
            k += 1
            rec = rec[:-1] + "\n" + lines[k]
        k += 1
        yield start, rec


def _continues(rec: str) -> bool:
    n = len(rec) - len(rec.rstrip("\\"))
    return n % 2 == 1


def _split(rec: str) -> list[str]:
    """A record split on unescaped commas, each part unescaped (``\\,`` ``\\\\`` ``\\<newline>``)."""
    if "\\" not in rec:
        return rec.split(",")
    parts, cur, k = [], [], 0
    while k < len(rec):
        c = rec[k]
        if c == "\\" and k + 1 < len(rec):
            cur.append(rec[k + 1])
            k += 2
            continue
        if c == ",":
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(c)
        k += 1
    parts.append("".join(cur))
    return parts


def _number(text: str, path: Path, line: int | None, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise MrtgnError(f"bad number {text!r}", path=path, field=field if line is None else f"line {line}: {field}")
    return value


def _object_id(text: str, path: Path, line: int) -> int:
    try:
        return int(text, 16)
    except ValueError:
        raise MrtgnError(f"bad object id {text!r} (hex expected)", path=path, field=f"line {line}: id") from None


def _parse(path: Path, text: str) -> pd.DataFrame:
    records = _records(text)
    header: dict[str, str] = {}
    for key in ("FileType", "FileVersion"):
        for line, rec in records:
            if rec.strip() and not rec.lstrip().startswith("//"):
                break
        else:
            raise MrtgnError(f"missing {key} header", path=path, field=key)
        name, _, value = rec.strip().partition("=")
        if name != key:
            raise MrtgnError(f"line {line}: expected the {key} header, found {rec.strip()[:40]!r}",
                             path=path, field=key)
        header[key] = value.strip()
    if header["FileType"] != FILE_TYPE:
        raise MrtgnError(f"unknown file type {header['FileType']!r} (expected {FILE_TYPE})", path=path,
                         field="FileType")
    if header["FileVersion"] not in VERSIONS:
        raise MrtgnError(f"unknown ACMI version {header['FileVersion']!r} (reads {', '.join(VERSIONS)})",
                         path=path, field="FileVersion")

    glob: dict[str, str] = {}
    state: dict[int, list[float | None]] = {}  # live object -> 9 T slots
    props: dict[int, dict[str, str]] = {}  # live object -> properties (the dict is the instance)
    rows: list[tuple] = []  # (frame time, id, props instance, lon off, lat off, alt)
    updated: dict[int, None] = {}
    now: float | None = None
    first: float | None = None

    def emit(oid: int) -> None:
        s = state.get(oid)
        if s is not None and None not in s[:3]:  # an object with no position yet is not a sample
            rows.append((0.0 if now is None else now, oid, props[oid], s[0], s[1], s[2]))

    def flush() -> None:
        for oid in updated:
            emit(oid)
        updated.clear()

    for line, rec in records:
        stripped = rec.strip()
        if not stripped or stripped.startswith("//"):
            continue
        if stripped[0] == "#":
            flush()
            now = _number(stripped[1:], path, line, "frame time")
            first = now if first is None else first
            continue
        if stripped[0] == "-":
            oid = _object_id(stripped[1:], path, line)
            if updated.pop(oid, 0) is None:  # updated in this frame, then removed: keep that sample
                emit(oid)
            state.pop(oid, None)
            props.pop(oid, None)
            continue
        parts = _split(rec)
        oid = _object_id(parts[0].strip(), path, line)
        if oid == 0:
            for part in parts[1:]:
                key, _, value = part.partition("=")
                glob[key.strip()] = value
            continue
        s = state.setdefault(oid, [None] * 9)
        p = props.setdefault(oid, {})
        for part in parts[1:]:
            key, _, value = part.partition("=")
            key = key.strip()
            if key != "T":
                p[key] = value
                continue
            fields = value.split("|")
            slots = _T_SLOTS.get(len(fields))
            if slots is None:
                raise MrtgnError(f"T has {len(fields)} fields (expected 3, 5, 6 or 9)", path=path,
                                 field=f"line {line}: T")
            for slot, f in zip(slots, fields):
                if f.strip():
                    s[slot] = _number(f, path, line, "T")
            updated[oid] = None
    flush()

    ref_lon = _number(glob.get("ReferenceLongitude", "0"), path, None, "ReferenceLongitude")
    ref_lat = _number(glob.get("ReferenceLatitude", "0"), path, None, "ReferenceLatitude")
    try:
        origin = GeoOrigin(ref_lat, ref_lon)
    except ValueError as err:
        raise MrtgnError(str(err), path=path, field="ReferenceLatitude") from None
    projector = EnuProjector(origin)
    air = [r for r in rows if "Air" in (t.strip() for t in r[2].get("Type", "").split("+"))]
    t0 = min(0.0 if first is None else first, min((r[0] for r in rows), default=0.0))
    out = []
    for t, oid, p, lon_off, lat_off, alt in air:
        lat, lon = ref_lat + lat_off, ref_lon + lon_off
        x, y = projector.to_en(lat, lon)
        out.append((t - t0, oid, p.get("Name", ""), lat, lon, alt, x, y, alt))
    df = pd.DataFrame(out, columns=COLUMNS)
    df = df.astype({"time": "float64", "agent_id": "int64", "name": "object"})
    df = df.sort_values(["time", "agent_id"], kind="stable").reset_index(drop=True)
    df.attrs.update(origin=origin, reference_time=glob.get("ReferenceTime"), time_offset_s=t0,
                    data_source=glob.get("DataSource"))
    return df
