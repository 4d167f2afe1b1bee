"""``mrtgn predict``: unlabelled tracks in, teams and intents out.

Inputs, one source per file (:data:`READERS`; ``--format auto`` picks by :func:`detect_format`):

- ``mrtgn``: a trajectory parquet of ``mrtgn simulate`` (:func:`mrtgn.dataset.raw.read_mrtgn_parquet`);
- ``acmi``: Tacview ACMI text or ``.zip.acmi`` (:mod:`mrtgn.dataset.acmi_reader`). ``agent_id``
  is the object's hex id, except in mrtgn's own export (recognised by its ``DataSource``,
  :data:`mrtgn.sim.acmi.MRTGN_SOURCE_PREFIX`), which writes id = agent id + 1: there 1 is subtracted;
- ``csv``: a track table (:mod:`mrtgn.dataset.track_csv`; ``units``, ``speed_units``, ``origin``);
- ``htid``: the published dataset's CSVs, recognised by their ``Team_id`` / ``Intent_id``
  columns (:mod:`mrtgn.dataset.htid`).

Labels in an input are ignored. Each source is put on the run's sample grid (:func:`resample`):
samples every ``dt`` from the source's first time, each agent linearly interpolated inside its
observed span (a track broken by a gap of more than :data:`GAP_FACTOR` source steps is two
spans; ACMI objects keep their state until removed, so an ACMI track is one span); a source at
the run's rate keeps its own sample times. Velocities come from the track (central differences
of the resampled positions) where the input has none, yaw from the velocity where absent.

The model runs through the run's streaming :class:`~mrtgn.model.predictor.Predictor` (the same
features, :class:`~mrtgn.dataset.features.OnlineFeatures`, and outputs as the batch path,
constant memory whatever the length). Team labels are kept stable from sample to sample
(:func:`stable_teams`). Each source is checked against the run's input profile
(:mod:`mrtgn.dataset.profile`) before anything is written.

Outputs in ``out``: ``predictions.parquet`` (:data:`COLUMNS`), ``summary.md``, ``predict.json``
(run, versions, warnings), and on request ``<source>.acmi`` (:mod:`mrtgn.eval.replay_acmi`) and
``<source>.png`` (:mod:`mrtgn.eval.replay_plot`), both truth-free.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np
import pandas as pd

from mrtgn.errors import MrtgnError
from mrtgn.labels import INTENT_NAMES
from mrtgn.progress import NullProgress, Progress

if TYPE_CHECKING:
    from mrtgn.sim.frames import GeoOrigin

COLUMNS: tuple[str, ...] = ("source", "time", "agent_id", "name", "team_pred", "intent_pred",
                            *(f"p_{n}" for n in INTENT_NAMES), "x", "y", "z")
"""Columns of ``predictions.parquet``."""

DEFAULT_SAMPLE_INTERVAL_S = 0.1
"""The simulator's recording step (``record_hz = 10``), at which every run is trained; a run's
input profile, where it has one, says its own."""

GAP_FACTOR = 3.0
"""A track of a CSV or parquet source whose consecutive samples lie further apart than this many
source steps leaves and comes back: it is not interpolated across the gap."""

TIME_TOLERANCE = 1e-6
"""Relative to the step: how close an input time must be to a grid time to be that sample."""


@dataclass(frozen=True)
class ReadOptions:
    units: str = "m"
    speed_units: str = "mps"
    origin: tuple[float, float] | None = None


@dataclass(frozen=True)
class Tracks:
    """One source's rows (time, agent_id, name, x, y, z[, vx, vy, vz][, yaw]) and how to resample it."""

    source: str
    path: Path
    fmt: str
    rows: pd.DataFrame
    bridge_gaps: bool  # ACMI: an object not written keeps its state
    origin: "GeoOrigin | None" = None  # the geodetic reference of x, y, where the source has one


def _long_from_dense(dense, names: dict[int, str] | None = None) -> pd.DataFrame:
    t, n = np.nonzero(dense.active)
    ids = dense.agent_ids[n]
    rows = {"time": dense.time[t], "agent_id": ids,
            "name": [names.get(int(a), "") for a in ids] if names else [""] * len(ids),
            "x": dense.position[t, n, 0], "y": dense.position[t, n, 1], "z": dense.position[t, n, 2],
            "vx": dense.velocity[t, n, 0], "vy": dense.velocity[t, n, 1], "vz": dense.velocity[t, n, 2]}
    if dense.yaw is not None:
        rows["yaw"] = dense.yaw[t, n]
    return pd.DataFrame(rows)


def _read_mrtgn(path: Path, options: ReadOptions) -> tuple[pd.DataFrame, bool, "GeoOrigin | None"]:
    import pyarrow.parquet as pq

    from mrtgn.dataset.raw import read_mrtgn_parquet
    from mrtgn.sim.frames import GeoOrigin
    from mrtgn.sim.recorder import read_metadata

    dense = read_mrtgn_parquet(path)
    frame = pq.read_table(path, columns=["agent_id", "airframe"]).to_pandas().drop_duplicates("agent_id")
    names = {int(a): f"{f} #{int(a)}" for a, f in zip(frame.agent_id, frame.airframe)}
    origin = read_metadata(path).get("scenario", {}).get("origin")
    geo = GeoOrigin(float(origin["lat_deg"]), float(origin["lon_deg"]), float(origin.get("alt_m", 0.0))) \
        if isinstance(origin, dict) else None
    return _long_from_dense(dense, names), False, geo


def _read_htid(path: Path, options: ReadOptions) -> tuple[pd.DataFrame, bool, "GeoOrigin | None"]:
    from mrtgn.dataset.htid import read_htid_csv

    return _long_from_dense(read_htid_csv(path)), False, None


def _read_csv(path: Path, options: ReadOptions) -> tuple[pd.DataFrame, bool, "GeoOrigin | None"]:
    from mrtgn.dataset.track_csv import read_track_csv

    df = read_track_csv(path, units=options.units, speed_units=options.speed_units, origin=options.origin)
    origin = df.attrs.get("origin")
    df.insert(2, "name", "")
    return df, False, origin


def _read_acmi(path: Path, options: ReadOptions) -> tuple[pd.DataFrame, bool, "GeoOrigin | None"]:
    from mrtgn.dataset.acmi_reader import read_acmi
    from mrtgn.sim.acmi import MRTGN_SOURCE_PREFIX

    df = read_acmi(path)
    if str(df.attrs.get("data_source") or "").startswith(MRTGN_SOURCE_PREFIX):
        df["agent_id"] = df["agent_id"] - 1  # mrtgn's export writes id = agent id + 1
    return df[["time", "agent_id", "name", "x", "y", "z"]].copy(), True, df.attrs["origin"]


READERS: dict[str, Callable[[Path, ReadOptions], tuple[pd.DataFrame, bool, "GeoOrigin | None"]]] = {
    "mrtgn": _read_mrtgn, "acmi": _read_acmi, "csv": _read_csv, "htid": _read_htid,
}
"""``--format`` -> reader: (rows, whether gaps are bridged, the geodetic origin or None)."""

HTID_COLUMNS = ("team_id", "intent_id")


def parse_origin(text: str | None) -> tuple[float, float] | None:
    """``--origin LAT,LON`` -> (lat, lon) degrees."""
    if text is None:
        return None
    parts = text.split(",")
    try:
        lat, lon = (float(p) for p in parts)
    except ValueError:
        raise MrtgnError(f"expected LAT,LON in degrees, got {text!r}", field="origin") from None
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise MrtgnError(f"expected LAT,LON in degrees, got {text!r}", field="origin")
    return lat, lon


def detect_format(path: Path) -> str:
    """``mrtgn`` for ``.parquet``, ``acmi`` for ``.acmi`` (``.zip.acmi`` too), for ``.csv``
    ``htid`` where the header has ``Team_id`` and ``Intent_id``, else ``csv``."""
    name = path.name.lower()
    if name.endswith(".parquet"):
        return "mrtgn"
    if name.endswith(".acmi"):
        return "acmi"
    if name.endswith(".csv"):
        try:
            with open(path, encoding="utf-8-sig") as fh:
                header = fh.readline()
        except (OSError, UnicodeDecodeError) as err:
            raise MrtgnError(f"cannot read the header ({err.__class__.__name__})", path=path) from None
        names = {c.strip().lower() for c in header.split(",")}
        return "htid" if all(c in names for c in HTID_COLUMNS) else "csv"
    raise MrtgnError("unknown input format (.parquet, .acmi, .zip.acmi or .csv); name it with --format",
                     path=path, field="format")


def source_name(path: Path) -> str:
    """The file's stem, without a double suffix such as ``.zip.acmi``."""
    name = path.name
    for suffix in (".zip.acmi", ".txt.acmi"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def read_tracks(path: str | Path, fmt: str = "auto", options: ReadOptions = ReadOptions()) -> Tracks:
    """One input file as :class:`Tracks` (``fmt``: a key of :data:`READERS` or ``auto``)."""
    path = Path(path)
    if not path.is_file():
        raise MrtgnError("input not found", path=path, field="INPUT")
    if fmt != "auto" and fmt not in READERS:
        raise MrtgnError(f"unknown format {fmt!r} (auto, {', '.join(READERS)})", field="format")
    fmt = detect_format(path) if fmt == "auto" else fmt
    rows, bridge, origin = READERS[fmt](path, options)
    if rows.empty:
        raise MrtgnError("no aircraft rows", path=path, field="time")
    return Tracks(source_name(path), path, fmt, rows.reset_index(drop=True), bridge, origin)


# --- resampling ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Resampled:
    """A source on the run's sample grid (T samples x N agents); values 0 where inactive."""

    source: str
    time: np.ndarray  # (T,)
    agent_ids: np.ndarray  # (N,) ascending
    names: tuple[str, ...]  # (N,)
    position: np.ndarray  # (T, N, 3)
    velocity: np.ndarray  # (T, N, 3)
    yaw: np.ndarray  # (T, N)
    active: np.ndarray  # (T, N)
    source_interval_s: float  # the input's own median step


def resample(tracks: Tracks, dt: float) -> Resampled:
    """Put ``tracks`` on a grid of step ``dt`` from its first time (see the module docstring)."""
    df = tracks.rows.sort_values(["agent_id", "time"], kind="stable")
    times = np.unique(df["time"].to_numpy(dtype=np.float64))
    step = round(float(np.median(np.diff(times))), 9) if times.size > 1 else dt
    t0, t1 = float(times[0]), float(times[-1])
    count = int(math.floor((t1 - t0) / dt + TIME_TOLERANCE)) + 1
    grid = t0 + np.arange(count) * dt
    ids = np.unique(df["agent_id"].to_numpy(dtype=np.int64))
    if ids.size < 2:
        raise MrtgnError(f"fewer than two aircraft ({ids.size})", path=tracks.path, field="agent_id")
    T, N = grid.size, ids.size
    pos, vel = np.zeros((T, N, 3)), np.zeros((T, N, 3))
    yaw, active = np.zeros((T, N)), np.zeros((T, N), dtype=bool)
    has_vel = {"vx", "vy", "vz"} <= set(df.columns)
    has_yaw = "yaw" in df.columns
    names = []
    for n, (agent, sub) in enumerate(df.groupby("agent_id", sort=True)):
        names.append(str(sub["name"].iloc[-1]) if "name" in sub else "")
        tt = sub["time"].to_numpy(dtype=np.float64)
        if np.any(np.diff(tt) <= 0):
            k = int(np.flatnonzero(np.diff(tt) <= 0)[0])
            raise MrtgnError(f"aircraft {agent} has two rows at time {tt[k + 1]}", path=tracks.path, field="time")
        cut = [0, tt.size] if tracks.bridge_gaps else \
            [0, *(np.flatnonzero(np.diff(tt) > GAP_FACTOR * step) + 1).tolist(), tt.size]
        xyz = sub[["x", "y", "z"]].to_numpy(dtype=np.float64)
        v_in = sub[["vx", "vy", "vz"]].to_numpy(dtype=np.float64) if has_vel else None
        y_in = np.unwrap(sub["yaw"].to_numpy(dtype=np.float64)) if has_yaw else None
        for a, b in zip(cut[:-1], cut[1:]):
            lo = int(math.ceil((tt[a] - t0) / dt - TIME_TOLERANCE))
            hi = int(math.floor((tt[b - 1] - t0) / dt + TIME_TOLERANCE))
            if hi < lo:
                continue
            k = np.arange(lo, hi + 1)
            at = np.clip(grid[k], tt[a], tt[b - 1])
            p = np.stack([np.interp(at, tt[a:b], xyz[a:b, c]) for c in range(3)], axis=-1)
            pos[k, n], active[k, n] = p, True
            if v_in is not None:
                vel[k, n] = np.stack([np.interp(at, tt[a:b], v_in[a:b, c]) for c in range(3)], axis=-1)
            elif k.size > 1:
                vel[k, n] = np.gradient(p, dt, axis=0)
            if y_in is not None:
                yaw[k, n] = np.interp(at, tt[a:b], y_in[a:b])
            else:
                yaw[k, n] = np.arctan2(vel[k, n, 0], vel[k, n, 1])
    from mrtgn.dataset.features import wrap_angle

    yaw = np.where(active, wrap_angle(yaw), 0.0)
    return Resampled(tracks.source, grid, ids, tuple(names), pos, vel, yaw, active, step)


def source_statistics(res: Resampled) -> dict[str, float]:
    """The input-profile statistics of a resampled source (:mod:`mrtgn.dataset.profile`), with
    the source's own sample interval."""
    from mrtgn.dataset.features import node_features
    from mrtgn.dataset.profile import scenario_statistics

    nodes, _ = node_features(res.time, res.position, res.velocity, res.active, res.yaw)
    return scenario_statistics(res.time, nodes, res.active, sample_interval_s=res.source_interval_s)


# --- prediction ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class SourcePrediction:
    res: Resampled
    team: np.ndarray  # (T, N) stable team label, -1 inactive / no team head
    intent: np.ndarray  # (T, N) index into INTENT_NAMES, -1 inactive
    prob: np.ndarray  # (T, N, 5), NaN inactive


def predict_resampled(run, res: Resampled) -> SourcePrediction:
    """Run ``run``'s model over a resampled source, sample by sample (the streaming Predictor)."""
    predictor = run.predictor()
    T, N = res.active.shape
    team = np.full((T, N), -1, dtype=np.int64)
    intent = np.full((T, N), -1, dtype=np.int64)
    prob = np.full((T, N, len(INTENT_NAMES)), np.nan, dtype=np.float32)
    states = np.concatenate([res.position, res.velocity, res.yaw[..., None]], axis=-1)
    for t in range(T):
        cols = np.flatnonzero(res.active[t])
        if cols.size == 0:
            continue
        out = predictor.step(float(res.time[t]), res.agent_ids[cols], states[t, cols])
        team[t, cols], intent[t, cols], prob[t, cols] = out.team, out.intent, out.intent_prob
    return SourcePrediction(res, stable_teams(team), intent, prob)


def stable_teams(team: np.ndarray) -> np.ndarray:
    """Per-sample team labels ``(T, N)`` (-1: none) renamed so that a team keeps its label over
    time: each sample's groups are matched one-to-one to the previous sample's by largest member
    overlap (Hungarian, :func:`scipy.optimize.linear_sum_assignment`); a group matched with some
    overlap takes its partner's label, every other group a fresh one (0, 1, 2, ... in order of
    appearance)."""
    from scipy.optimize import linear_sum_assignment

    out = np.full(team.shape, -1, dtype=np.int64)
    prev: np.ndarray | None = None
    fresh = 0
    for t in range(team.shape[0]):
        row = team[t]
        groups = np.unique(row[row >= 0])
        if groups.size == 0:
            prev = out[t]
            continue
        assigned: dict[int, int] = {}
        if prev is not None and (prev >= 0).any():
            old = np.unique(prev[prev >= 0])
            both = (row >= 0) & (prev >= 0)
            overlap = np.zeros((groups.size, old.size), dtype=np.int64)
            np.add.at(overlap, (np.searchsorted(groups, row[both]), np.searchsorted(old, prev[both])), 1)
            r, c = linear_sum_assignment(-overlap)
            assigned = {int(groups[i]): int(old[j]) for i, j in zip(r, c) if overlap[i, j] > 0}
        for g in groups:  # lowest member first: fresh labels in a deterministic order
            if int(g) not in assigned:
                assigned[int(g)] = fresh
                fresh += 1
        lookup = np.full(int(groups.max()) + 1, -1, dtype=np.int64)
        for g, label in assigned.items():
            lookup[g] = label
        out[t] = np.where(row >= 0, lookup[np.maximum(row, 0)], -1)
        prev = out[t]
    return out


def predictions_frame(pred: SourcePrediction) -> pd.DataFrame:
    """The rows of one source (:data:`COLUMNS`), ordered by time then agent id."""
    res = pred.res
    t, n = np.nonzero(res.active)
    frame = {"source": res.source, "time": res.time[t], "agent_id": res.agent_ids[n],
             "name": [res.names[k] for k in n], "team_pred": pred.team[t, n],
             "intent_pred": [INTENT_NAMES[k] for k in pred.intent[t, n]]}
    for k, name in enumerate(INTENT_NAMES):
        frame[f"p_{name}"] = pred.prob[t, n, k].astype(np.float64)
    frame.update(x=res.position[t, n, 0], y=res.position[t, n, 1], z=res.position[t, n, 2])
    return pd.DataFrame(frame, columns=list(COLUMNS))


def summary_lines(pred: SourcePrediction, fmt: str, warnings: Sequence[str]) -> list[str]:
    """A few lines of ``summary.md`` for one source: each team (agents whose most frequent label
    it is) and its majority intent over time."""
    res = pred.res
    lines = [f"## {res.source}", "",
             f"{fmt}, {res.agent_ids.size} aircraft, {res.time.size} samples ({res.time[0]:.1f}-{res.time[-1]:.1f} s)."]
    lines += [f"- {w}" for w in warnings]
    if (pred.team < 0).all():
        lines.append("- the model has no team head: intents per aircraft only")
    modal: dict[int, list[int]] = {}
    for n in range(res.agent_ids.size):
        labels = pred.team[res.active[:, n], n]
        labels = labels[labels >= 0]
        if labels.size:
            modal.setdefault(int(np.bincount(labels).argmax()), []).append(n)
    lines.append("")
    for label, cols in sorted(modal.items()):
        members = " ".join(f"#{res.agent_ids[n]}" for n in cols)
        runs: list[tuple[str, float, float]] = []
        for t in range(res.time.size):
            held = [pred.intent[t, n] for n in cols if pred.team[t, n] == label and pred.intent[t, n] >= 0]
            if not held:
                continue
            name = INTENT_NAMES[int(np.bincount(held, minlength=len(INTENT_NAMES)).argmax())]
            if runs and runs[-1][0] == name:
                runs[-1] = (name, runs[-1][1], float(res.time[t]))
            else:
                runs.append((name, float(res.time[t]), float(res.time[t])))
        shown = ", ".join(f"{n} {a:.1f}-{b:.1f} s" for n, a, b in runs[:6]) + (" ..." if len(runs) > 6 else "")
        lines.append(f"- team {label} ({len(cols)}: {members}): {shown}")
    return lines + [""]


# --- the command ---------------------------------------------------------------------------------


class OutOfRange(MrtgnError):
    """``--strict`` and an input outside the run's training range (the CLI exits 3)."""

    def __init__(self, warnings: Sequence[str]):
        super().__init__(f"{len(warnings)} input statistic(s) outside the training range (--strict)")
        self.warnings = list(warnings)


@dataclass(frozen=True)
class PredictResult:
    out: Path
    run: Path
    sources: tuple[str, ...]
    rows: int
    warnings: tuple[str, ...]
    files: tuple[Path, ...] = field(default_factory=tuple)


def run_sample_interval(profile) -> float:
    """The run's sample step: its profile's (the training medians' midpoint), else the default."""
    if profile is None or "sample_interval_s" not in profile.medians:
        return DEFAULT_SAMPLE_INTERVAL_S
    lo, hi = profile.medians["sample_interval_s"]
    return round((lo + hi) / 2, 9)  # float noise of the recorded times off


def predict(inputs: Sequence[str | Path], out: str | Path, run_dir: str | Path | None = None, fmt: str = "auto",
            options: ReadOptions = ReadOptions(), acmi: bool = False, plot: bool = False, strict: bool = False,
            progress: Progress = NullProgress()) -> PredictResult:
    """``mrtgn predict``: read and check every input, then predict each and write the outputs
    (see the module docstring). Nothing is written when an input is unreadable, or, with
    ``strict``, outside the run's training range (:class:`OutOfRange`)."""
    from mrtgn.dataset.profile import run_profile
    from mrtgn.io import atomic_path, atomic_write_json, atomic_write_text
    from mrtgn.model import load_run
    from mrtgn.model.runfolder import code_version, read_run_json, RunPaths

    if not inputs:
        raise MrtgnError("no input file", field="INPUT")
    if run_dir is None:
        from mrtgn.model import default_run

        run_dir = default_run()
    run_dir, out = Path(run_dir), Path(out)
    info = read_run_json(RunPaths(run_dir))
    profile, notes = run_profile(run_dir)
    dt = run_sample_interval(profile)
    seen: dict[str, Path] = {}
    sources: list[tuple[Tracks, Resampled]] = []
    ood: list[str] = []
    for path in inputs:
        tracks = read_tracks(path, fmt, options)
        if tracks.source in seen:
            raise MrtgnError(f"two inputs named {tracks.source!r} (the other: {seen[tracks.source]})",
                             path=tracks.path, field="INPUT")
        seen[tracks.source] = tracks.path
        res = resample(tracks, dt)
        if profile is not None:
            ood += profile.check(res.source, source_statistics(res))
        sources.append((tracks, res))
    if strict and ood:
        raise OutOfRange(ood)
    warnings = notes + ood
    run = load_run(run_dir)
    progress.start(sum(r.time.size for _, r in sources), "predict")
    preds, frames, summary = [], [], ["# mrtgn predict", "", f"Run: `{run_dir}` ({info['model']}, "
                                      f"code {info.get('code_version', '?')}).", ""]
    for tracks, res in sources:
        pred = predict_resampled(run, res)
        preds.append((tracks, pred))
        frames.append(predictions_frame(pred))
        summary += summary_lines(pred, tracks.fmt, [w for w in warnings if w.startswith(f"warning: {res.source}: ")])
        progress.advance(res.time.size)
    table = pd.concat(frames, ignore_index=True)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if acmi:
        from mrtgn.eval.replay_acmi import export_acmi_tracks

        for tracks, pred in preds:
            written.append(export_acmi_tracks(pred, out / f"{pred.res.source}.acmi", tracks.origin))
    if plot:
        from mrtgn.eval.replay_plot import plot_tracks

        for tracks, pred in preds:
            written.append(plot_tracks(pred, out / f"{pred.res.source}.png", run_dir.name))
    with atomic_path(out / "predictions.parquet") as tmp:
        table.to_parquet(tmp, index=False)
    atomic_write_text(out / "summary.md", "\n".join(summary))
    atomic_write_json(out / "predict.json", {
        "run": str(run_dir.resolve()), "model": info["model"], "run_code_version": info.get("code_version"),
        "version": code_version(), "sample_interval_s": dt,
        "sources": [{"source": t.source, "file": str(t.path), "format": t.fmt, "samples": int(p.res.time.size),
                     "aircraft": int(p.res.agent_ids.size), "source_interval_s": p.res.source_interval_s}
                    for t, p in preds],
        "warnings": warnings,
    })
    written += [out / "predictions.parquet", out / "summary.md", out / "predict.json"]
    return PredictResult(out, run_dir, tuple(t.source for t, _ in preds), len(table), tuple(warnings), tuple(written))
