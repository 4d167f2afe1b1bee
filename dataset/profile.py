"""Input profile: the kinematic character of a set of scenarios, and the out-of-distribution check.

A model only answers for inputs like those it was trained on. Each run stores, at train time,
``input_profile.json``: for each statistic of :data:`STATISTICS`, the range of the *per-scenario
medians* over its training split, widened by :data:`PROFILE_MARGIN`. ``mrtgn predict`` (and
``mrtgn evaluate``) compare each source's median of each statistic against that range and warn
for every statistic outside it. Medians per scenario, not per sample: a single sample of a
clean recording may be anywhere, while the median of a whole recording moves only when its
character does (the published samples, whose aircraft barely move, say).

Statistics, from a dense scenario's unnormalised node features (``dataset.features``; graph
files store them as they are):

=====================  ====================================================================
``speed_mps``          median speed over active agent-samples
``altitude_m``         median altitude z
``turn_rate_rps``      median |heading change| per second over :data:`TURN_HORIZON_S`, over
                       agents active at both ends
``nn_distance_m``      median distance of an agent to its nearest other active agent
``agent_count``        median number of active agents per sample
``sample_interval_s``  median time step of the recording (before any resampling)
=====================  ====================================================================

Kinematics only: observation noise barely moves these medians, so a model trained on observed
data still accepts clean input. Torch-free.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_json

PROFILE_FILE = "input_profile.json"
PROFILE_FORMAT = "mrtgn-input-profile/2"
OLD_PROFILE_FORMATS = ("mrtgn-input-profile/1",)
"""Formats of runs trained before a statistic changed: not comparable, so not checked (one
warning says so) rather than refused."""

STATISTICS: tuple[str, ...] = ("speed_mps", "altitude_m", "turn_rate_rps", "nn_distance_m", "agent_count",
                               "sample_interval_s")

TURN_HORIZON_S = 5.0
"""The time over which the turn-rate statistic takes each heading change. A tracker that holds
its estimate between reports (1-4 s apart) turns in steps: the per-sample turn rate is then 0
at most samples, and its median says nothing about the flight; the heading change over a few
seconds is the same for held and clean tracks."""

PROFILE_MARGIN = 1.0
"""How far the accepted range reaches past the training medians, as a factor: ``[min / (1 +
margin), max * (1 + margin)]`` of the per-scenario medians (all statistics are >= 0). At 1.0 a
source may be half the smallest or twice the largest training median: wide enough that held-out
scenarios of the training recipe pass, narrow enough that near-static aircraft (speeds under a
metre per second, against hundreds) fail."""


def scenario_statistics(time_s: np.ndarray, nodes: np.ndarray, active: np.ndarray,
                        sample_interval_s: float | None = None) -> dict[str, float]:
    """The :data:`STATISTICS` of one dense scenario.

    ``time_s (T,)``, ``nodes (T, N, 10)`` unnormalised node features
    (:data:`mrtgn.dataset.features.NODE_FEATURE_NAMES`), ``active (T, N)``.
    ``sample_interval_s``: the recording's own step, where ``time_s`` is a resampled grid
    (default: the median step of ``time_s``). NaN where a statistic has no data (no active
    pair for the nearest-neighbour distance, say).
    """
    active = np.asarray(active, dtype=bool)
    nodes = np.asarray(nodes)

    def median(values: np.ndarray) -> float:
        return float(np.median(values)) if values.size else math.nan

    speed = median(nodes[..., 6][active].astype(np.float64))
    altitude = median(nodes[..., 2][active].astype(np.float64))
    if sample_interval_s is None:
        steps = np.diff(np.asarray(time_s, dtype=np.float64))
        sample_interval_s = median(steps)
    turn = median(_turn_rates(np.asarray(time_s, dtype=np.float64), nodes[..., 7].astype(np.float64), active))
    pos = nodes[..., 0:3].astype(np.float64)
    nearest = []
    for t in range(active.shape[0]):  # per sample: (n, n) distances of the agents present
        p = pos[t, active[t]]
        if p.shape[0] < 2:
            continue
        d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(-1))
        np.fill_diagonal(d, np.inf)
        nearest.append(d.min(axis=1))
    nn = median(np.concatenate(nearest)) if nearest else math.nan
    count = median(active.sum(axis=1).astype(np.float64))
    return {"speed_mps": speed, "altitude_m": altitude, "turn_rate_rps": turn, "nn_distance_m": nn,
            "agent_count": count, "sample_interval_s": float(sample_interval_s)}


def _turn_rates(time_s: np.ndarray, heading: np.ndarray, active: np.ndarray) -> np.ndarray:
    """|heading change| / elapsed time (rad/s) from each sample to the one :data:`TURN_HORIZON_S`
    later (the last sample, in a shorter recording), for agents active at both."""
    if time_s.size < 2:
        return np.empty(0)
    dt = float(np.median(np.diff(time_s)))
    lag = int(min(max(1, round(TURN_HORIZON_S / dt)), time_s.size - 1))
    both = active[lag:] & active[:-lag]
    change = np.angle(np.exp(1j * (heading[lag:] - heading[:-lag])))  # wrapped to (-pi, pi]
    elapsed = (time_s[lag:] - time_s[:-lag])[:, None]
    return np.abs(change / elapsed)[both]


def graph_statistics(graph) -> dict[str, float]:
    """:func:`scenario_statistics` of a :class:`~mrtgn.dataset.graphs.ScenarioGraph`."""
    return scenario_statistics(graph.time, graph.node_features, graph.active)


@dataclass(frozen=True)
class InputProfile:
    """The accepted range of each statistic (``ranges[name] = (lo, hi)``) and what it came from."""

    ranges: dict[str, tuple[float, float]]
    medians: dict[str, tuple[float, float]]  # the per-scenario medians' (min, max)
    scenarios: int
    margin: float = PROFILE_MARGIN

    def to_json(self) -> dict:
        return {"format": PROFILE_FORMAT, "margin": self.margin, "scenarios": self.scenarios,
                "statistics": {name: {"lo": self.ranges[name][0], "hi": self.ranges[name][1],
                                      "min_median": self.medians[name][0], "max_median": self.medians[name][1]}
                               for name in self.ranges}}

    @classmethod
    def from_json(cls, obj: dict) -> "InputProfile":
        stats = obj["statistics"]
        return cls({k: (float(v["lo"]), float(v["hi"])) for k, v in stats.items()},
                   {k: (float(v["min_median"]), float(v["max_median"])) for k, v in stats.items()},
                   int(obj["scenarios"]), float(obj["margin"]))

    def check(self, source: str, stats: dict[str, float]) -> list[str]:
        """One warning line per statistic of ``stats`` outside its range (see :func:`warning`)."""
        out = []
        for name in STATISTICS:
            if name not in self.ranges or name not in stats or not math.isfinite(stats[name]):
                continue
            lo, hi = self.ranges[name]
            if not lo <= stats[name] <= hi:
                out.append(warning(source, name, stats[name], lo, hi))
        return out


def _fmt(value: float) -> str:
    return f"{value:.3g}"


def warning(source: str, name: str, value: float, lo: float, hi: float) -> str:
    """``warning: SOURCE: <statistic> <value> outside the training range <lo>-<hi>; predictions
    are unreliable`` (values to 3 significant digits)."""
    return (f"warning: {source}: {name} {_fmt(value)} outside the training range {_fmt(lo)}-{_fmt(hi)}; "
            "predictions are unreliable")


def fit_profile(per_scenario: Sequence[dict[str, float]], margin: float = PROFILE_MARGIN) -> InputProfile:
    """The profile of per-scenario statistics (e.g. a training split's)."""
    if not per_scenario:
        raise MrtgnError("no scenario to profile", field="train")
    ranges, medians = {}, {}
    for name in STATISTICS:
        values = np.array([s[name] for s in per_scenario], dtype=np.float64)
        values = values[np.isfinite(values)]
        if not values.size:
            continue
        lo, hi = float(values.min()), float(values.max())
        medians[name] = (lo, hi)
        ranges[name] = (lo / (1.0 + margin), hi * (1.0 + margin))
    return InputProfile(ranges, medians, len(per_scenario), margin)


def profile_graphs(graphs: Iterable, margin: float = PROFILE_MARGIN) -> InputProfile:
    """The profile of a list of ScenarioGraphs (a run's training split)."""
    return fit_profile([graph_statistics(g) for g in graphs], margin)


def write_profile(path: str | Path, profile: InputProfile) -> None:
    atomic_write_json(path, profile.to_json())


def read_profile(path: str | Path) -> InputProfile:
    path = Path(path)
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
        if obj.get("format") != PROFILE_FORMAT:
            raise ValueError(f"format {obj.get('format')!r}")
        return InputProfile.from_json(obj)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise MrtgnError(f"not a readable input profile ({err})", path=path) from None


def run_profile(run_dir: str | Path) -> tuple[InputProfile | None, list[str]]:
    """The input profile of a run folder, or None with the one warning line saying why it is not
    checked (a run trained before runs stored a profile, or with an older statistic)."""
    path = Path(run_dir) / PROFILE_FILE
    name = Path(run_dir).name
    if not path.is_file():
        return None, [f"warning: {name}: the run has no {PROFILE_FILE}; inputs are not checked against its "
                      "training range"]
    try:
        fmt = json.loads(path.read_text(encoding="utf-8")).get("format")
    except (OSError, ValueError, AttributeError):
        fmt = None
    if fmt in OLD_PROFILE_FORMATS:
        return None, [f"warning: {name}: the run's {PROFILE_FILE} is of an older format ({fmt}); inputs are not "
                      "checked against its training range"]
    return read_profile(path), []
