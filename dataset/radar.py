"""The ``radar`` observation level: what ground radars and a multi-target tracker make of a
raw trajectory table (issue 23, item 1).

:meth:`RadarObservation.observe` turns one truth table (the ``mrtgn simulate`` layout,
docs/architecture.md section 1) into an observed table in the same layout plus a boolean
``track_start`` column:

1. **Sensors** (numpy, seeded): each radar scans every ``revisit_interval_s`` (its own random
   phase, on the truth's sample grid; every aircraft of a scan is measured at that sample). An
   aircraft within ``max_range_m`` is detected with ``detection_probability``; its measurement is
   elevation, bearing and slant range with Gaussian noise, or, with ``altitude_source =
   "transponder"``, bearing and horizontal range plus the altitude the aircraft reports. Each
   scan adds a Poisson number of clutter detections (mean ``clutter_rate_per_scan``), uniform in
   the surveillance box (the truth's extent, padded by ``clutter_margin_m``). Flat earth.
2. **Tracker** (Stone Soup): a constant-velocity Kalman filter (extended Kalman update of the
   polar measurement), global nearest neighbour association (Mahalanobis gate), tracks confirmed
   after ``confirm_updates`` associated detections and deleted ``track_timeout_s`` after their
   last one, so a track lost in a detection gap or a crossing comes back under a new track.
3. **Slots**: a graph's agent count must not grow with every broken track, so each track takes a
   slot (``agent_id`` = slot, 1-based); a new track takes the lowest slot whose previous track
   ended at least two samples earlier (the gap makes the features restart, ``first_sample``),
   and ``track_start`` is True on every track's first row, so a model can reset that slot's
   memory.
4. **Labels**: at each sample the live tracks are matched to the active aircraft (Hungarian on
   3-D distance, the track's estimate predicted to the sample, within ``association_gate_m``);
   a track takes the team, intent, role, phase and airframe of its aircraft, and a track matched
   to none (clutter, a false or lagging track) is its own team with intent NM.

A track has rows from the scan that confirmed it until the scan before the one that deleted it
(or the scenario's end), on the truth's sample grid: between updates the last update is held
(``between_reports = "hold"``, the ``noise`` level's convention), predicted at constant velocity
(``"predict"``), or the slot is masked (``"mask"``: rows at updates only).

Stone Soup is optional (``pip install -e '.[radar]'``); it is imported when a radar table is
observed, not when the spec is read.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from mrtgn.dataset.observation import OBSERVED_COLUMNS, check_fields, stable_hash, truth_grid
from mrtgn.errors import MrtgnError

ALTITUDE_SOURCES: tuple[str, ...] = ("elevation", "transponder")
RADAR_BETWEEN_REPORTS: tuple[str, ...] = ("hold", "predict", "mask")
EPOCH = datetime(2000, 1, 1)
"""Stone Soup works in datetimes; scenario time t (s) is ``EPOCH + t``."""
INITIAL_VELOCITY_SIGMA_MPS = 300.0
"""Prior velocity sigma of a tentative track (m/s): about the fastest aircraft."""
TENTATIVE_TIMEOUT_REVISITS = 1.5
"""A tentative track (not yet confirmed) is dropped when a revisit and a half pass without an
update, so single clutter points do not linger in the initiator."""
PREGATE_SAFETY = 1.5
"""Margin of the Cartesian pre-gate over the Mahalanobis gate (linearisation, range spread)."""
FALSE_TRACK_INTENT = "NM"
FALSE_TRACK_ROLE = "nm"
FALSE_TRACK_PHASE = 0
FALSE_TRACK_AIRFRAME = "unknown"
SLOT_GAP_SAMPLES = 2
"""A slot is free for a new track this many samples after its last track's last row (one empty
sample between them, so the features see a gap and restart)."""
INSTALL_HINT = "pip install -e '.[radar]'"


def stonesoup() -> Any:
    """The ``stonesoup`` package, or one MrtgnError line saying how to install it."""
    try:
        return importlib.import_module("stonesoup")
    except ImportError:
        raise MrtgnError(f"the radar observation level needs Stone Soup: {INSTALL_HINT}",
                         field="level") from None


@dataclass(frozen=True)
class RadarObservation:
    """One ``radar``-level observation spec; every field's unit is in its name (metres, degrees,
    seconds, m^2/s^3 for the tracker's process noise density, sigmas for the gate)."""

    radar_positions_m: tuple[tuple[float, ...], ...] = ((0.0, 0.0, 10.0),)
    altitude_source: str = "elevation"
    range_sigma_m: float = 100.0
    bearing_sigma_deg: float = 0.3
    elevation_sigma_deg: float = 0.3
    altitude_sigma_m: float = 30.0
    max_range_m: float = 150_000.0
    revisit_interval_s: float = 1.0
    detection_probability: float = 0.9
    clutter_rate_per_scan: float = 2.0
    clutter_margin_m: float = 5_000.0
    tracker_accel_density_m2ps3: float = 100.0
    gate_sigmas: float = 4.0
    confirm_updates: int = 3
    track_timeout_s: float = 3.0
    association_gate_m: float = 1_000.0
    between_reports: str = "hold"
    seed: int = 0
    level: str = "radar"

    def __post_init__(self) -> None:
        check_fields(self, {"level": ("radar",), "altitude_source": ALTITUDE_SOURCES,
                            "between_reports": RADAR_BETWEEN_REPORTS})
        radars = self.radar_positions_m
        if not isinstance(radars, tuple) or not radars:
            raise MrtgnError("expected a non-empty list of [x, y, z] positions", field="radar_positions_m")
        for i, pos in enumerate(radars):
            if (not isinstance(pos, tuple) or len(pos) != 3
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                               for v in pos)):
                raise MrtgnError(f"expected [x, y, z] in m, got {pos!r}", field=f"radar_positions_m[{i}]")
        if self.revisit_interval_s < 1.0:
            raise MrtgnError(f"must be >= 1, got {self.revisit_interval_s!r}", field="revisit_interval_s")
        if not 0 < self.detection_probability <= 1:
            raise MrtgnError(f"must be in (0, 1], got {self.detection_probability!r}", field="detection_probability")
        for name in ("range_sigma_m", "bearing_sigma_deg", "max_range_m", "tracker_accel_density_m2ps3",
                     "gate_sigmas", "track_timeout_s", "association_gate_m"):
            if getattr(self, name) <= 0:
                raise MrtgnError(f"must be > 0, got {getattr(self, name)!r}", field=name)
        sigma = "elevation_sigma_deg" if self.altitude_source == "elevation" else "altitude_sigma_m"
        if getattr(self, sigma) <= 0:
            raise MrtgnError(f"must be > 0 with altitude_source {self.altitude_source!r}", field=sigma)
        if self.confirm_updates < 1:
            raise MrtgnError(f"must be >= 1, got {self.confirm_updates!r}", field="confirm_updates")

    def observe(self, df: pd.DataFrame, scenario_seed: int = 0) -> pd.DataFrame:
        return observe_radar(df, self, scenario_seed)


# -- sensors --------------------------------------------------------------------------------------

def polar(rel: np.ndarray, altitude_source: str) -> np.ndarray:
    """Noise-free measurements ``(..., 3)`` of positions ``rel`` relative to a radar: elevation,
    bearing (``atan2(y, x)``, Stone Soup's convention) and slant range; or, for ``transponder``,
    bearing, horizontal range and the altitude offset."""
    horiz = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0])
    if altitude_source == "transponder":
        return np.stack([bearing, horiz, rel[..., 2]], axis=-1)
    slant = np.hypot(horiz, rel[..., 2])
    return np.stack([np.arcsin(rel[..., 2] / np.maximum(slant, 1e-9)), bearing, slant], axis=-1)


def cartesian(z: np.ndarray, altitude_source: str) -> np.ndarray:
    """The inverse of :func:`polar`: positions ``(..., 3)`` relative to the radar."""
    if altitude_source == "transponder":
        return np.stack([z[..., 1] * np.cos(z[..., 0]), z[..., 1] * np.sin(z[..., 0]), z[..., 2]], axis=-1)
    horiz = z[..., 2] * np.cos(z[..., 0])
    return np.stack([horiz * np.cos(z[..., 1]), horiz * np.sin(z[..., 1]), z[..., 2] * np.sin(z[..., 0])], axis=-1)


def measurement_sigma(spec: RadarObservation) -> np.ndarray:
    """Per-component measurement sigma, in the order of :func:`polar` (rad, m)."""
    if spec.altitude_source == "transponder":
        return np.array([math.radians(spec.bearing_sigma_deg), spec.range_sigma_m, spec.altitude_sigma_m])
    return np.array([math.radians(spec.elevation_sigma_deg), math.radians(spec.bearing_sigma_deg),
                     spec.range_sigma_m])


def scan_samples(time: np.ndarray, interval_s: float, phase: float) -> np.ndarray:
    """Sample indices at which a radar of revisit ``interval_s`` and phase in [0, 1) scans: the
    first sample of each interval (the ``noise`` level's schedule)."""
    step = time[1] - time[0] if len(time) > 1 else 1.0
    rel = np.concatenate([[-step], time - time[0]])
    slot = np.floor(rel / interval_s + phase + 1e-9)
    return np.flatnonzero(slot[1:] != slot[:-1])


@dataclass(frozen=True)
class Scan:
    """One radar's detections at one sample: measurements ``(k, 3)`` and the truth column of each
    (-1 for clutter)."""

    sample: int
    radar: int
    z: np.ndarray
    source: np.ndarray


def draw_scans(time: np.ndarray, pos: np.ndarray, active: np.ndarray, spec: RadarObservation,
               rng: np.random.Generator) -> list[Scan]:
    """Every radar's scans of the scenario, in time order (then radar order)."""
    radars = np.asarray(spec.radar_positions_m, dtype=np.float64)
    sigma = measurement_sigma(spec)
    seen = pos[active]
    lo = seen.min(axis=0) - spec.clutter_margin_m
    hi = seen.max(axis=0) + spec.clutter_margin_m
    lo[2] = max(lo[2], 0.0)
    scans = []
    for r, radar in enumerate(radars):
        for t in scan_samples(time, spec.revisit_interval_s, float(rng.random())):
            rel = pos[t] - radar
            in_range = active[t] & (np.linalg.norm(rel, axis=1) <= spec.max_range_m)
            hit = np.flatnonzero(in_range & (rng.random(len(rel)) < spec.detection_probability))
            z = polar(rel[hit], spec.altitude_source) + rng.standard_normal((len(hit), 3)) * sigma
            n_clutter = int(rng.poisson(spec.clutter_rate_per_scan))
            clutter = lo + rng.random((n_clutter, 3)) * (hi - lo) - radar
            clutter = clutter[np.linalg.norm(clutter, axis=1) <= spec.max_range_m]
            scans.append(Scan(int(t), r, np.concatenate([z, polar(clutter, spec.altitude_source)]),
                              np.concatenate([hit, np.full(len(clutter), -1)])))
    scans.sort(key=lambda s: (s.sample, s.radar))
    return scans


# -- tracker --------------------------------------------------------------------------------------

@dataclass
class TrackRecord:
    """One confirmed track: its update times and states (the tracker's), the samples at which it
    was live, and its slot."""

    update_sample: list[int]
    update_state: list[np.ndarray]  # (6,) x, vx, y, vy, z, vz (Stone Soup's order)
    first_live: int
    last_live: int
    slot: int = -1


def _fast_models() -> tuple[type, type, type]:
    """Stone Soup's constant-velocity transition and polar measurement models with the same
    maths and cheaper evaluation: transition matrices cached per time interval (they are
    rebuilt with ``block_diag`` on every prediction otherwise) and analytic measurement
    Jacobians (numerical differences otherwise, seven model evaluations each)."""
    from stonesoup.models.measurement.nonlinear import CartesianToBearingRange, CartesianToElevationBearingRange
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel

    class CachedCombinedTransition(CombinedLinearGaussianTransitionModel):
        def matrix(self, **kwargs):
            key = ("F", id(self), kwargs.get("time_interval"))
            if key not in _CACHE:
                _CACHE[key] = super().matrix(**kwargs)
            return _CACHE[key].copy()

        def covar(self, **kwargs):
            key = ("Q", id(self), kwargs.get("time_interval"))
            if key not in _CACHE:
                _CACHE[key] = super().covar(**kwargs)
            return _CACHE[key].copy()

    def relative(model: Any, state: Any) -> np.ndarray:
        x = np.asarray(state.state_vector, dtype=np.float64)[list(model.mapping), 0]
        return x - np.asarray(model.translation_offset, dtype=np.float64).ravel()

    class ElevationBearingRange(CartesianToElevationBearingRange):
        def jacobian(self, state, **kwargs):
            dx, dy, dz = relative(self, state)
            rh2 = dx * dx + dy * dy
            rh, r2 = math.sqrt(rh2), rh2 + dz * dz
            r = math.sqrt(r2)
            out = np.zeros((3, self.ndim_state))
            out[0, list(self.mapping)] = (-dx * dz / (r2 * rh), -dy * dz / (r2 * rh), rh / r2)
            out[1, list(self.mapping)] = (-dy / rh2, dx / rh2, 0.0)
            out[2, list(self.mapping)] = (dx / r, dy / r, dz / r)
            return out

    class BearingRange(CartesianToBearingRange):
        def jacobian(self, state, **kwargs):
            dx, dy = relative(self, state)
            rh2 = dx * dx + dy * dy
            rh = math.sqrt(rh2)
            out = np.zeros((2, self.ndim_state))
            out[0, list(self.mapping)] = (-dy / rh2, dx / rh2)
            out[1, list(self.mapping)] = (dx / rh, dy / rh)
            return out

    return CachedCombinedTransition, ElevationBearingRange, BearingRange


_CACHE: dict[tuple, np.ndarray] = {}


def _measurement_models(spec: RadarObservation) -> list[Any]:
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.measurement.nonlinear import CombinedReversibleGaussianMeasurementModel
    _, CartesianToElevationBearingRange, CartesianToBearingRange = _fast_models()
    var = measurement_sigma(spec) ** 2
    models = []
    for radar in spec.radar_positions_m:
        if spec.altitude_source == "transponder":
            horizontal = CartesianToBearingRange(ndim_state=6, mapping=(0, 2), noise_covar=np.diag(var[:2]),
                                                 translation_offset=np.array([[radar[0]], [radar[1]]]))
            altitude = LinearGaussian(ndim_state=6, mapping=(4,), noise_covar=np.array([[var[2]]]))
            models.append(CombinedReversibleGaussianMeasurementModel([horizontal, altitude]))
        else:
            models.append(CartesianToElevationBearingRange(
                ndim_state=6, mapping=(0, 2, 4), noise_covar=np.diag(var),
                translation_offset=np.array([[radar[0]], [radar[1]], [radar[2]]])))
    return models


def _detection_vector(z: np.ndarray, altitude_source: str, radar: tuple[float, ...]) -> Any:
    from stonesoup.types.angle import Bearing, Elevation
    from stonesoup.types.array import StateVector
    if altitude_source == "transponder":
        return StateVector([Bearing(z[0]), z[1], z[2] + radar[2]])
    return StateVector([Elevation(z[0]), Bearing(z[1]), z[2]])


def gated_hypothesiser(spec: RadarObservation, predictor: Any, updater: Any, positions: dict[int, np.ndarray],
                       ) -> Any:
    """Stone Soup's :class:`DistanceHypothesiser` (Mahalanobis) behind a cheap Cartesian pre-gate.

    A detection can pass the Mahalanobis gate ``g`` only if its Cartesian position lies within
    ``g * sqrt(lambda_max(P_pos) + sigma_max^2)`` of the track's predicted position (``P_pos``
    the predicted position covariance, ``sigma_max`` the largest Cartesian measurement sigma at
    the detection's range; ``PREGATE_SAFETY`` on top covers the linearisation). Only those
    detections go to the exact hypothesiser, so the hypotheses are the same without a
    measurement prediction for every track-detection pair. ``positions`` maps ``id(detection)``
    to its x, y, z and its range to its radar.
    """
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.measures import Mahalanobis
    angle_rad = math.radians(max(spec.bearing_sigma_deg, spec.elevation_sigma_deg
                                 if spec.altitude_source == "elevation" else 0.0))
    floor_m = max(spec.range_sigma_m, spec.altitude_sigma_m if spec.altitude_source == "transponder" else 0.0)

    class PreGatedDistanceHypothesiser(DistanceHypothesiser):
        def hypothesise(self, track, detections, timestamp, **kwargs):
            if not detections:
                return super().hypothesise(track, detections, timestamp, **kwargs)
            prediction = self.predictor.predict(track, timestamp=timestamp, **kwargs)
            mean = np.asarray(prediction.state_vector, dtype=np.float64).ravel()[[0, 2, 4]]
            cov = np.asarray(prediction.covar, dtype=np.float64)[np.ix_([0, 2, 4], [0, 2, 4])]
            dets = list(detections)
            where = np.stack([positions[id(d)] for d in dets])  # x, y, z, range to its radar
            dist = np.linalg.norm(where[:, :3] - mean, axis=1)
            sigma_m = np.maximum(floor_m, where[:, 3] * angle_rad)
            radius = PREGATE_SAFETY * self.missed_distance * np.sqrt(np.linalg.eigvalsh(cov)[-1] + sigma_m ** 2)
            near = {d for d, ok in zip(dets, dist <= radius) if ok}
            return super().hypothesise(track, near, timestamp, **kwargs)

    return PreGatedDistanceHypothesiser(predictor, updater, measure=Mahalanobis(), missed_distance=spec.gate_sigmas)


def run_tracker(scans: list[Scan], time: np.ndarray, spec: RadarObservation) -> list[TrackRecord]:
    """Stone Soup's multi-target tracker over the scans; the confirmed tracks in a stable order
    (confirmation sample, then first position), each live from its confirming scan to the scan
    before the one that deleted it (or the last sample)."""
    stonesoup()
    from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
    from stonesoup.deleter.time import UpdateTimeDeleter
    from stonesoup.initiator.simple import MultiMeasurementInitiator
    from stonesoup.models.transition.linear import ConstantVelocity
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.tracker.simple import MultiTargetTracker
    from stonesoup.types.detection import Clutter, Detection
    from stonesoup.types.state import GaussianState
    from stonesoup.types.update import Update
    from stonesoup.updater.kalman import ExtendedKalmanUpdater

    q = spec.tracker_accel_density_m2ps3
    _CACHE.clear()
    transition = _fast_models()[0]([ConstantVelocity(q)] * 3)
    predictor = KalmanPredictor(transition)
    updater = ExtendedKalmanUpdater(measurement_model=None)
    positions: dict[int, np.ndarray] = {}
    hypothesiser = gated_hypothesiser(spec, predictor, updater, positions)
    deleter = UpdateTimeDeleter(timedelta(seconds=spec.track_timeout_s))
    v0 = INITIAL_VELOCITY_SIGMA_MPS ** 2
    prior = GaussianState(np.zeros((6, 1)), np.diag([0.0, v0, 0.0, v0, 0.0, v0]))
    initiator = MultiMeasurementInitiator(
        prior_state=prior, deleter=UpdateTimeDeleter(timedelta(seconds=TENTATIVE_TIMEOUT_REVISITS
                                                             * spec.revisit_interval_s)),
        data_associator=GNNWith2DAssignment(hypothesiser), updater=updater, min_points=spec.confirm_updates)
    models = _measurement_models(spec)

    steps: list[tuple[int, datetime, set]] = []
    for scan in scans:
        stamp = EPOCH + timedelta(seconds=float(time[scan.sample]))
        steps.append((scan.sample, stamp, set()))  # one step per scan: one detection per aircraft
        radar = spec.radar_positions_m[scan.radar]
        where = np.concatenate([cartesian(scan.z, spec.altitude_source) + np.asarray(radar),
                                scan.z[:, 2 if spec.altitude_source == "elevation" else 1, None]], axis=1)
        for z, src, at in zip(scan.z, scan.source, where):
            kind = Detection if src >= 0 else Clutter
            detection = kind(_detection_vector(z, spec.altitude_source, radar), timestamp=stamp,
                             measurement_model=models[scan.radar])
            positions[id(detection)] = at
            steps[-1][2].add(detection)
    tracker = MultiTargetTracker(initiator=initiator, deleter=deleter, detector=[(s, d) for _, s, d in steps],
                                 data_associator=GNNWith2DAssignment(hypothesiser), updater=updater)
    sample_of = {stamp: sample for sample, stamp, _ in steps}
    records: dict[int, TrackRecord] = {}
    tracks: dict[int, Any] = {}
    previous: set[int] = set()
    for (sample, _, _), (_, live) in zip(steps, tracker):
        now = {id(track) for track in live}
        for key in previous - now:
            records[key].last_live = sample - 1
        for track in live:
            if id(track) not in records:
                records[id(track)] = TrackRecord([], [], sample, len(time) - 1)
                tracks[id(track)] = track
        previous = now
    out = []
    for key, record in records.items():
        for state in tracks[key].states:
            if isinstance(state, Update) and state.hypothesis:
                record.update_sample.append(sample_of[state.timestamp])
                record.update_state.append(np.asarray(state.state_vector, dtype=np.float64).ravel())
        out.append(record)
    out.sort(key=lambda r: (r.first_live, *r.update_state[-1][[0, 2, 4]]))
    return out


# -- slots, rows and labels -----------------------------------------------------------------------

def assign_slots(records: list[TrackRecord]) -> int:
    """Give each track (in order) the lowest slot free at its first row; returns the slot count."""
    free_from: list[int] = []
    for record in sorted(records, key=lambda r: r.first_live):
        slot = next((s for s, f in enumerate(free_from) if f <= record.first_live), len(free_from))
        if slot == len(free_from):
            free_from.append(0)
        free_from[slot] = record.last_live + SLOT_GAP_SAMPLES
        record.slot = slot
    return len(free_from)


def track_rows(record: TrackRecord, time: np.ndarray, mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples ``(k,)`` of one track's rows, its output state ``(k, 6)`` and its state predicted
    to each sample ``(k, 6)`` (for the association), in Stone Soup's order (x, vx, y, vy, z, vz)."""
    upd = np.asarray(record.update_sample)
    states = np.stack(record.update_state)
    samples = np.arange(record.first_live, record.last_live + 1)
    last = np.searchsorted(upd, samples, side="right") - 1
    ok = last >= 0
    if mode == "mask":
        ok &= np.isin(samples, upd)
    samples, last = samples[ok], last[ok]
    held = states[last]
    dt = (time[samples] - time[upd[last]])[:, None]
    predicted = held.copy()
    predicted[:, [0, 2, 4]] += dt * held[:, [1, 3, 5]]
    return samples, (predicted if mode == "predict" else held), predicted


def observe_radar(df: pd.DataFrame, spec: RadarObservation, scenario_seed: int = 0) -> pd.DataFrame:
    """The observed table of one scenario's truth table ``df``: the truth's columns and dtypes
    plus ``track_start`` (bool), one row per live track slot per sample, sorted by time, then
    slot. Deterministic in ``(spec, scenario_seed, scenario id, df)``."""
    stonesoup()
    if df.empty:
        return df.copy().assign(track_start=pd.Series(dtype=bool))
    scenario_id = str(df["scenario_id"].iloc[0])
    rng = np.random.default_rng([spec.seed, int(scenario_seed) & 0xFFFFFFFF, stable_hash(scenario_id), 0x7ADA])
    time, row, active, pos, _ = truth_grid(df)

    records = run_tracker(draw_scans(time, pos, active, spec, rng), time, spec)
    assign_slots(records)
    parts = [(i, *track_rows(r, time, spec.between_reports)) for i, r in enumerate(records)]
    parts = [p for p in parts if len(p[1])]
    if not parts:
        return df.iloc[:0].copy().assign(track_start=pd.Series(dtype=bool))
    track = np.concatenate([np.full(len(p[1]), p[0]) for p in parts])
    sample = np.concatenate([p[1] for p in parts])
    state = np.concatenate([p[2] for p in parts])
    predicted = np.concatenate([p[3] for p in parts])
    slot = np.array([records[i].slot for i in track])
    start = np.concatenate([np.arange(len(p[1])) == 0 for p in parts])
    order = np.lexsort((slot, sample))
    track, sample, state, predicted, slot, start = (a[order] for a in (track, sample, state, predicted, slot, start))

    truth_row = associate(sample, predicted[:, [0, 2, 4]], pos, active, row, spec.association_gate_m)
    assigned = truth_row >= 0
    out = df.iloc[np.where(assigned, truth_row, 0)].reset_index(drop=True)
    labels = {"team_id": out["team_id"].to_numpy().copy(), "intent": out["intent"].to_numpy().copy(),
              "role": out["role"].to_numpy().copy(), "phase": out["phase"].to_numpy().copy(),
              "airframe": out["airframe"].to_numpy().copy()}
    false_team = int(df["team_id"].max()) + 1 + track
    for col, value in (("team_id", false_team), ("intent", FALSE_TRACK_INTENT), ("role", FALSE_TRACK_ROLE),
                       ("phase", FALSE_TRACK_PHASE), ("airframe", FALSE_TRACK_AIRFRAME)):
        labels[col] = np.where(assigned, labels[col], value)
    p, v = state[:, [0, 2, 4]], state[:, [1, 3, 5]]
    horiz = np.hypot(v[:, 0], v[:, 1])
    values: dict[str, Any] = {
        "time": time[sample], "agent_id": slot + 1,
        "x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "vx": v[:, 0], "vy": v[:, 1], "vz": v[:, 2],
        "roll": np.zeros(len(out)), "pitch": np.arctan2(v[:, 2], horiz), "yaw": np.arctan2(v[:, 0], v[:, 1]),
        **labels,
    }
    for col in ("time", "agent_id", *OBSERVED_COLUMNS, *labels):
        out[col] = pd.Series(values[col]).astype(df[col].dtype)
    out["scenario_id"] = df["scenario_id"].iloc[0]
    out["track_start"] = start
    return out[[*df.columns, "track_start"]]


def associate(sample: np.ndarray, track_pos: np.ndarray, pos: np.ndarray, active: np.ndarray, row: np.ndarray,
              gate_m: float) -> np.ndarray:
    """For each track row (``sample``, position), the truth table row of the aircraft it is
    assigned to at that sample (Hungarian on 3-D distance, pairs beyond ``gate_m`` unassigned),
    or -1."""
    out = np.full(len(sample), -1, dtype=np.int64)
    bounds = np.flatnonzero(np.diff(sample, prepend=-1, append=-1))
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        t = sample[lo]
        cols = np.flatnonzero(active[t])
        if not len(cols):
            continue
        dist = np.linalg.norm(track_pos[lo:hi, None, :] - pos[t, cols][None, :, :], axis=2)
        r, c = linear_sum_assignment(np.where(dist <= gate_m, dist, 1e12))
        ok = dist[r, c] <= gate_m
        out[lo + r[ok]] = row[t, cols[c[ok]]]
    return out
