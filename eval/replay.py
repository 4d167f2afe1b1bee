"""Replay one scenario with a model's predictions beside the truth: the data behind
``mrtgn export-acmi --predictions`` and ``mrtgn plot-predictions`` (drawn by
:mod:`mrtgn.eval.replay_plot`).

Everything here works from an evaluation's ``predictions.parquet`` alone (written by
``mrtgn evaluate``; columns in :func:`mrtgn.eval.evaluate.predictions_table`), no model or
torch needed. Where the predictions come from (:func:`resolve_predictions`):

- a ``predictions.parquet`` file (any name ending in ``.parquet``), used as is;
- an evaluation folder holding ``predictions.parquet``;
- a run folder: ``RUN_DIR/eval/<eval>/predictions.parquet``, ``<eval>`` = ``test-full`` unless
  told otherwise (what ``mrtgn evaluate RUN_DIR --data G`` writes; ``--split all --observe
  from-phase-2`` writes ``all-from-phase-2``).

The ACMI export lives in :mod:`mrtgn.eval.replay_acmi`. The predictions are checked against what they are drawn on (the graph folder's scenario, or the
recorded trajectory): the same sample times, the same aircraft active at each sample, and the
same true team, intent and phase on every row. A file from another graph folder, recording or
scenario fails with one line naming the file and the field.

Teams: a predicted partition's labels are arbitrary (numbered per sample), so to colour
aircraft by *predicted* team each sample's predicted groups are matched one-to-one to the true
teams by largest overlap (Hungarian matching on member counts). A group matched to a true team
is shown as that team; an unmatched group (a team split in two, say) is shown as a group of its
own, named after its lowest agent id. An aircraft is on the *wrong team* when its group is not
matched to its true team. ECS and TTSS@k are :mod:`mrtgn.eval.early`'s, computed on the same
rows as ``mrtgn evaluate``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np
import pandas as pd

from mrtgn.errors import MrtgnError
from mrtgn.eval import early
from mrtgn.eval.metrics import ScenarioResult
from mrtgn.labels import INTENT_INDEX, INTENT_NAMES, ROLE_INDEX

if TYPE_CHECKING:
    from mrtgn.dataset.graphs import ScenarioGraph

PREDICTIONS_FILE = "predictions.parquet"
DEFAULT_EVAL = "test-full"
PRED_COLUMNS: tuple[str, ...] = ("scenario_id", "t", "time", "agent_id", "observed", "team", "intent", "phase",
                                 "team_pred", "intent_pred", *(f"p_{n}" for n in INTENT_NAMES))
"""Columns of ``predictions.parquet`` a replay reads."""

NO_TEAM = -1
LABEL_RADIUS_M = 6000.0
EXTRA_GROUP_BASE = 1_000_000
"""Shown-team id of an unmatched predicted group: this plus the group's lowest agent id."""


# --- where the predictions are ----------------------------------------------------------------


def resolve_predictions(source: str | Path, eval_name: str = DEFAULT_EVAL) -> Path:
    """The ``predictions.parquet`` that ``source`` (a file, an evaluation folder or a run folder)
    names; see the module docstring."""
    source = Path(source)
    if not source.exists():
        raise MrtgnError("not found", path=source)
    if source.is_file():
        if source.suffix != ".parquet":
            raise MrtgnError("expected a predictions.parquet, an evaluation folder or a run folder", path=source)
        return source
    if (source / PREDICTIONS_FILE).is_file():
        return source / PREDICTIONS_FILE
    if (source / "run.json").is_file() or (source / "eval").is_dir():
        wanted = source / "eval" / eval_name / PREDICTIONS_FILE
        if wanted.is_file():
            return wanted
        have = sorted(p.parent.name for p in (source / "eval").glob(f"*/{PREDICTIONS_FILE}"))
        hint = f"the run has: {', '.join(have)}; pick one with --eval" if have else "the run has no evaluation yet"
        raise MrtgnError(f"no eval/{eval_name}/{PREDICTIONS_FILE} ({hint}; `mrtgn evaluate` writes them)",
                         path=source, field=f"eval/{eval_name}")
    raise MrtgnError(f"no {PREDICTIONS_FILE} here, and not a run folder (no run.json)", path=source)


def read_predictions(path: str | Path, scenario_id: str) -> pd.DataFrame:
    """The rows of ``scenario_id`` in a ``predictions.parquet`` (columns :data:`PRED_COLUMNS`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        names = pq.read_schema(path).names
    except (OSError, pa.ArrowException) as err:
        raise MrtgnError(f"not a readable parquet file ({err.__class__.__name__})", path=path) from None
    missing = [c for c in PRED_COLUMNS if c not in names]
    if missing:
        raise MrtgnError(f"missing column(s) {', '.join(missing)}: not a {PREDICTIONS_FILE} written by "
                         "`mrtgn evaluate`", path=path, field=missing[0])
    try:
        table = pq.read_table(path, columns=list(PRED_COLUMNS), filters=[("scenario_id", "==", scenario_id)])
    except (OSError, pa.ArrowException) as err:
        raise MrtgnError(f"not a readable parquet file ({err})", path=path) from None
    rows = table.to_pandas()
    if rows.empty:
        ids = sorted(pq.read_table(path, columns=["scenario_id"]).column(0).unique().to_pylist())
        shown = ", ".join(ids[:6]) + (f", ... ({len(ids)} in all)" if len(ids) > 6 else "")
        raise MrtgnError(f"no predictions for scenario {scenario_id!r} (the file has: {shown or 'none'}); "
                         "evaluate the split that holds it (e.g. --split all)", path=path, field="scenario_id")
    return rows.sort_values(["t", "agent_id"], kind="stable").reset_index(drop=True)


# --- truth: what the predictions are drawn on ---------------------------------------------------


@dataclass(frozen=True)
class Truth:
    """One scenario's samples, aircraft and true labels over its (T, N) grid, plus positions."""

    scenario_id: str
    time: np.ndarray  # (T,) s
    agent_ids: np.ndarray  # (N,) ascending
    active: np.ndarray  # (T, N) bool
    team: np.ndarray  # (T, N) int, -1 inactive
    intent: np.ndarray  # (T, N) int index into INTENT_NAMES, -1 inactive
    phase: np.ndarray  # (T, N) int
    role: np.ndarray  # (T, N) int index into ROLE_NAMES, -1 unknown
    position: np.ndarray  # (T, N, 3) m, ENU (0 where inactive)
    where: str  # what it was read from, for error messages


def truth_from_graph(graph: "ScenarioGraph") -> Truth:
    return Truth(graph.scenario_id, np.asarray(graph.time), np.asarray(graph.agent_ids), np.asarray(graph.active),
                 np.asarray(graph.team), np.asarray(graph.intent), np.asarray(graph.phase), np.asarray(graph.role),
                 np.asarray(graph.node_features[:, :, 0:3], dtype=np.float64),
                 f"graph file {graph.path}" if graph.path is not None else f"graph {graph.scenario_id}")


def truth_from_trajectory(df: pd.DataFrame, path: str | Path) -> Truth:
    """The grid of a raw trajectory table read from ``path`` (docs/architecture.md section 1),
    built and checked by :func:`mrtgn.dataset.raw.densify` (one sampling step, no duplicate
    row, at least two agents; label names known), each error one line naming file and field."""
    from mrtgn.dataset.raw import densify, encode_names

    path = Path(path)
    columns = {
        "team": df["team_id"].to_numpy(dtype=np.int64),
        "intent": encode_names(df["intent"].to_numpy(), INTENT_INDEX, path, "intent"),
        "phase": df["phase"].to_numpy(dtype=np.int64),
        "role": encode_names(df["role"].to_numpy(), ROLE_INDEX, path, "role"),
        "position": df[["x", "y", "z"]].to_numpy(dtype=np.float64),
    }
    time, agents, active, _, dense = densify(path, df["time"].to_numpy(dtype=np.float64),
                                             df["agent_id"].to_numpy(dtype=np.int64), columns)
    sid = str(df["scenario_id"].iloc[0])
    return Truth(sid, time, agents, active, dense["team"], dense["intent"], dense["phase"], dense["role"],
                 dense["position"], f"trajectory file {path}")


# --- the replay ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Replay:
    """Predictions of one scenario on its (T, N) grid, checked against its truth.

    ``shown_team`` is the predicted team as drawn: the true team id a predicted group is matched
    to, ``EXTRA_GROUP_BASE + lowest agent id`` for an unmatched group, -1 where not observed (for
    a model without a team head: the true team). ``team_ok`` / ``intent_ok`` are False only where
    observed and wrong. ``ecs`` / ``ttss`` give, per agent column, the *sample index* t of the
    agent's ECS / TTSS@k (``mrtgn.eval.early`` on its observed samples), -1 for never and for
    agents never scored.
    """

    truth: Truth
    source: Path
    observed: np.ndarray  # (T, N) bool (and active)
    team_pred: np.ndarray  # (T, N) raw partition labels, -1 unobserved / no team head
    intent_pred: np.ndarray  # (T, N) int, -1 unobserved
    intent_prob: np.ndarray  # (T, N, 5), NaN unobserved
    has_team_head: bool
    shown_team: np.ndarray  # (T, N)
    team_ok: np.ndarray  # (T, N) bool
    intent_ok: np.ndarray  # (T, N) bool
    k: int
    ecs: np.ndarray  # (N,) sample index or -1
    ttss: np.ndarray  # (N,) sample index or -1
    ecs_index: dict[int, int | None] = field(default_factory=dict)  # column -> observed-sample index
    ttss_index: dict[int, int | None] = field(default_factory=dict)
    has_truth: bool = True
    """False for tracks without labels (:func:`replay_without_truth`): the truth's team is the
    predicted one, its intents unknown (-1), nothing is wrong and nothing is scored."""

    @property
    def scenario_id(self) -> str:
        return self.truth.scenario_id

    @functools.cached_property
    def pred_prob(self) -> np.ndarray:
        """(T, N) probability of the predicted intent (NaN unobserved); computed once, read per
        frame."""
        idx = np.maximum(self.intent_pred, 0)[..., None]
        p = np.take_along_axis(self.intent_prob, idx, axis=-1)[..., 0]
        return np.where(self.intent_pred >= 0, p, np.nan)


def _mismatch(path: Path, field_name: str, message: str) -> MrtgnError:
    return MrtgnError(f"{message}: the predictions come from another graph folder, recording or scenario",
                      path=path, field=field_name)


def _match(values: np.ndarray, reference: np.ndarray, tolerance: float) -> np.ndarray:
    """Index of each value in the sorted ``reference``; -1 where it is not there."""
    if reference.size == 0:
        return np.full(values.shape, -1)
    idx = np.clip(np.searchsorted(reference, values), 0, reference.size - 1)
    # the nearest of the two neighbours
    left = np.clip(idx - 1, 0, reference.size - 1)
    idx = np.where(np.abs(reference[left] - values) < np.abs(reference[idx] - values), left, idx)
    return np.where(np.abs(reference[idx] - values) <= tolerance, idx, -1)


def build_replay(truth: Truth, rows: pd.DataFrame, source: str | Path, k: int = early.DEFAULT_K) -> Replay:
    """Put one scenario's prediction rows on the truth's grid, checking that they belong to it."""
    source = Path(source)
    sid = truth.scenario_id
    T, N = truth.active.shape
    times = rows["time"].to_numpy(dtype=np.float64)
    t = _match(times, truth.time, 1e-6 * max(1.0, float(np.abs(truth.time).max(initial=0.0))))
    if (t < 0).any():
        bad = times[np.flatnonzero(t < 0)[0]]
        raise _mismatch(source, "time", f"time {bad:.3f} s of scenario {sid!r} is not a sample of the {truth.where}")
    ids = rows["agent_id"].to_numpy(dtype=np.int64)
    n = _match(ids.astype(np.float64), truth.agent_ids.astype(np.float64), 0.0)
    if (n < 0).any():
        bad = ids[np.flatnonzero(n < 0)[0]]
        raise _mismatch(source, "agent_id", f"agent {bad} of scenario {sid!r} is not in the {truth.where}")
    has_row = np.zeros((T, N), dtype=bool)
    has_row[t, n] = True
    if len(rows) != int(has_row.sum()):
        raise MrtgnError(f"scenario {sid!r} has duplicate (time, agent_id) rows", path=source, field="agent_id")
    if not np.array_equal(has_row, truth.active):
        tt, nn = np.nonzero(has_row != truth.active)
        raise _mismatch(source, "agent_id", f"{tt.size} agent-sample(s) of scenario {sid!r} differ from the aircraft "
                        f"active in the {truth.where} (first: agent {truth.agent_ids[nn[0]]} at "
                        f"{truth.time[tt[0]]:.2f} s)")
    intent_true = rows["intent"].map(INTENT_INDEX).fillna(-2).to_numpy(dtype=np.int64)
    for name, values, want in (("team", rows["team"].to_numpy(dtype=np.int64), truth.team[t, n]),
                               ("intent", intent_true, truth.intent[t, n]),
                               ("phase", rows["phase"].to_numpy(dtype=np.int64), truth.phase[t, n])):
        differ = values != want
        if differ.any():
            i = int(np.flatnonzero(differ)[0])
            raise _mismatch(source, name, f"true {name} of agent {ids[i]} at {times[i]:.2f} s is "
                            f"{rows[name].iloc[i]} here but {_label(name, want[i])} in the {truth.where}")

    observed = np.zeros((T, N), dtype=bool)
    observed[t, n] = rows["observed"].to_numpy(dtype=bool)
    names = rows["intent_pred"].fillna("").astype(str)
    unknown = ~names.isin(list(INTENT_NAMES) + [""])
    if unknown.any():
        raise MrtgnError(f"unknown intent {names[unknown].iloc[0]!r}", path=source, field="intent_pred")
    intent_pred = np.full((T, N), -1, dtype=np.int64)
    intent_pred[t, n] = names.map(INTENT_INDEX).fillna(-1).to_numpy(dtype=np.int64)
    intent_pred = np.where(observed, intent_pred, -1)
    if ((intent_pred < 0) & observed).any():
        raise MrtgnError("an observed row has no predicted intent", path=source, field="intent_pred")
    team_pred = np.full((T, N), -1, dtype=np.int64)
    team_pred[t, n] = rows["team_pred"].to_numpy(dtype=np.int64)
    team_pred = np.where(observed, team_pred, -1)
    prob = np.full((T, N, len(INTENT_NAMES)), np.nan, dtype=np.float64)
    prob[t, n] = rows[[f"p_{name}" for name in INTENT_NAMES]].to_numpy(dtype=np.float64)
    prob[~observed] = np.nan

    head = bool((team_pred[observed] >= 0).any())
    shown = align_teams(truth.team, team_pred, observed, truth.agent_ids) if head else np.where(observed, truth.team, -1)
    team_ok = ~observed | (shown == truth.team)
    intent_ok = ~observed | (truth.intent < 0) | (intent_pred == truth.intent)

    result = ScenarioResult(scenario_id=sid, time=truth.time, agent_ids=truth.agent_ids, observed=observed,
                            team=truth.team, intent=truth.intent, phase=truth.phase, role=truth.role,
                            intent_pred=intent_pred, team_pred=team_pred if head else None, intent_prob=prob)
    ecs_t, ttss_t = np.full(N, -1, dtype=np.int64), np.full(N, -1, dtype=np.int64)
    ecs_i: dict[int, int | None] = {}
    ttss_i: dict[int, int | None] = {}
    column = {int(a): i for i, a in enumerate(truth.agent_ids)}
    for series in early.agent_series([result]):
        col = column[series.agent_id]
        e, s = early.ecs(series.correct), early.ttss(series.correct, k)
        ecs_i[col], ttss_i[col] = e, s
        if e is not None:
            ecs_t[col] = series.t[e]
        if s is not None:
            ttss_t[col] = series.t[s]
    return Replay(truth, source, observed, team_pred, intent_pred, prob, head, shown, team_ok, intent_ok, k,
                  ecs_t, ttss_t, ecs_i, ttss_i)


def replay_without_truth(source_id: str, time: np.ndarray, agent_ids: np.ndarray, active: np.ndarray,
                         position: np.ndarray, team_pred: np.ndarray, intent_pred: np.ndarray,
                         intent_prob: np.ndarray, source: str | Path) -> Replay:
    """A :class:`Replay` of predicted tracks that have no labels (``mrtgn predict --plot``): every
    active aircraft observed, shown in its predicted team (``team_pred``: labels kept stable over
    time, -1 for a model without team head, where each aircraft is shown alone); the truth it
    carries holds the predicted teams and unknown intents, phases and roles, so the drawing code
    needs no second path for what it positions and colours."""
    T, N = active.shape
    unknown = np.full((T, N), -1, dtype=np.int64)
    head = bool((team_pred[active] >= 0).any())
    shown = team_pred if head else np.where(active, EXTRA_GROUP_BASE + np.asarray(agent_ids)[None, :], -1)
    shown = np.where(active, shown, -1).astype(np.int64)
    truth = Truth(source_id, np.asarray(time, dtype=np.float64), np.asarray(agent_ids), active, shown, unknown,
                  unknown, unknown, np.where(active[..., None], position, 0.0), f"tracks {source_id}")
    ok = np.ones((T, N), dtype=bool)
    prob = np.where(active[..., None], intent_prob, np.nan)
    never = np.full(N, -1, dtype=np.int64)
    return Replay(truth, Path(source), active.copy(), np.where(active, team_pred, -1), np.where(active, intent_pred, -1),
                  prob, head, shown, ok, ok.copy(), early.DEFAULT_K, never, never.copy(), has_truth=False)


def _label(name: str, value: int) -> str:
    if name == "intent":
        return INTENT_NAMES[value] if 0 <= value < len(INTENT_NAMES) else str(value)
    return str(value)


def align_teams(team: np.ndarray, team_pred: np.ndarray, observed: np.ndarray, agent_ids: np.ndarray) -> np.ndarray:
    """(T, N) predicted team as shown: each sample's predicted groups matched one-to-one to the
    true teams by largest overlap (ties: lowest ids first); a matched group takes its true team's
    id, an unmatched one ``EXTRA_GROUP_BASE + its lowest agent id``; -1 where not observed."""
    from scipy.optimize import linear_sum_assignment

    shown = np.full(team.shape, NO_TEAM, dtype=np.int64)
    for t in range(team.shape[0]):
        idx = np.flatnonzero(observed[t] & (team_pred[t] >= 0))
        if idx.size == 0:
            continue
        groups, g_of = np.unique(team_pred[t, idx], return_inverse=True)
        teams, k_of = np.unique(team[t, idx], return_inverse=True)
        overlap = np.zeros((groups.size, teams.size))
        np.add.at(overlap, (g_of, k_of), 1.0)
        rows, cols = linear_sum_assignment(overlap, maximize=True)
        label = {int(g): int(teams[c]) for g, c in zip(rows, cols) if overlap[g, c] > 0 and teams[c] >= 0}
        for g in range(groups.size):
            members = idx[g_of == g]
            shown[t, members] = label.get(g, EXTRA_GROUP_BASE + int(agent_ids[members].min()))
    return shown


# --- events (phase changes, engagements) --------------------------------------------------------


@dataclass(frozen=True)
class ReplayEvent:
    """A phase change of a team (first member's event) or an engagement by one aircraft."""

    time_s: float
    sample: int
    kind: str  # "phase" | "engage"
    team: int
    agent_id: int
    text: str  # e.g. "P2", "engage T1"


def events_from_table(events: pd.DataFrame, truth: Truth) -> list[ReplayEvent]:
    """Phase changes (one per team and change) and engagements of an events table."""
    team_of = {int(a): int(truth.team[truth.active[:, i], i][0]) for i, a in enumerate(truth.agent_ids)
               if truth.active[:, i].any()}
    out, seen = [], set()
    for row in events.sort_values(["time", "agent_id"], kind="stable").itertuples(index=False):
        if row.kind not in ("phase", "engage") or int(row.agent_id) not in team_of:
            continue
        team = team_of[int(row.agent_id)]
        sample = int(np.clip(np.searchsorted(truth.time, float(row.time) - 1e-9), 0, truth.time.size - 1))
        if row.kind == "phase":
            new = str(row.detail).split("->")[-1]
            if (team, new) in seen:
                continue
            seen.add((team, new))
            out.append(ReplayEvent(float(row.time), sample, "phase", team, int(row.agent_id), f"P{new}"))
        else:
            out.append(ReplayEvent(float(row.time), sample, "engage", team, int(row.agent_id),
                                   f"engage {row.target}".strip()))
    return out


def events_from_labels(truth: Truth) -> list[ReplayEvent]:
    """Phase changes from the phase labels (no events table): the first sample at which a team's
    phase exceeds its previous one."""
    out = []
    for team in np.unique(truth.team[truth.active]):
        cols = np.flatnonzero((truth.team == team).any(axis=0))
        phase = np.where(truth.active[:, cols] & (truth.team[:, cols] == team), truth.phase[:, cols], -1).max(axis=1)
        best = int(phase[phase >= 0][0]) if (phase >= 0).any() else -1
        for t in range(truth.time.size):
            if phase[t] > best and best >= 1:
                lead = cols[np.flatnonzero(truth.active[t, cols])[0]]
                out.append(ReplayEvent(float(truth.time[t]), t, "phase", int(team), int(truth.agent_ids[lead]),
                                       f"P{phase[t]}"))
            best = max(best, int(phase[t]))
    return sorted(out, key=lambda e: (e.sample, e.team))


# --- frame data: what one picture of the replay shows ------------------------------------------------


@dataclass(frozen=True)
class AircraftMark:
    agent_id: int
    x_m: float
    y_m: float
    z_m: float
    true_team: int
    true_intent: str
    observed: bool
    shown_team: int  # see Replay.shown_team
    intent_pred: str | None  # None where not observed
    prob: float | None
    intent_ok: bool
    team_ok: bool

    @property
    def wrong(self) -> bool:
        return self.observed and not (self.intent_ok and self.team_ok)


@dataclass(frozen=True)
class GroupLabel:
    """The label of a shown predicted team: its predicted intent(s) and mean probability; one per
    place where its members fly (members within ``LABEL_RADIUS_M`` of each other)."""

    shown_team: int
    text: str
    members: tuple[int, ...]  # agent ids of the whole group
    x_m: float  # anchor: the northernmost member of this place
    y_m: float


@dataclass(frozen=True)
class FrameData:
    """What a picture of sample ``sample`` shows (the plots draw exactly this)."""

    sample: int
    time_s: float
    aircraft: tuple[AircraftMark, ...]  # active aircraft, agent id order
    groups: tuple[GroupLabel, ...]
    events: tuple[ReplayEvent, ...]  # every event up to and including this sample
    phases: tuple[tuple[int, int], ...] = ()  # (true team, its phase now) of the mission teams present

    @property
    def wrong(self) -> tuple[AircraftMark, ...]:
        return tuple(a for a in self.aircraft if a.wrong)

    def mark(self, agent_id: int) -> AircraftMark:
        return next(a for a in self.aircraft if a.agent_id == agent_id)


def frame_data(replay: Replay, sample: int, events: Sequence[ReplayEvent] = ()) -> FrameData:
    tr = replay.truth
    prob = replay.pred_prob
    marks = []
    for n in np.flatnonzero(tr.active[sample]):
        obs = bool(replay.observed[sample, n])
        ip = int(replay.intent_pred[sample, n])
        marks.append(AircraftMark(
            agent_id=int(tr.agent_ids[n]), x_m=float(tr.position[sample, n, 0]), y_m=float(tr.position[sample, n, 1]),
            z_m=float(tr.position[sample, n, 2]), true_team=int(tr.team[sample, n]),
            true_intent=INTENT_NAMES[tr.intent[sample, n]] if tr.intent[sample, n] >= 0 else "?", observed=obs,
            shown_team=int(replay.shown_team[sample, n]), intent_pred=INTENT_NAMES[ip] if obs and ip >= 0 else None,
            prob=float(prob[sample, n]) if obs and not math.isnan(prob[sample, n]) else None,
            intent_ok=bool(replay.intent_ok[sample, n]), team_ok=bool(replay.team_ok[sample, n])))
    groups = []
    for team in sorted({m.shown_team for m in marks if m.observed}):
        members = [m for m in marks if m.observed and m.shown_team == team]
        counts: dict[str, int] = {}
        for m in members:
            counts[m.intent_pred or "?"] = counts.get(m.intent_pred or "?", 0) + 1
        ranked = sorted(counts.items(), key=lambda kv: (-kv[1], INTENT_NAMES.index(kv[0]) if kv[0] in INTENT_NAMES else 9))
        top = ranked[0][0]
        p = np.mean([m.prob for m in members if m.intent_pred == top and m.prob is not None])
        text = f"{top} {100 * p:.0f}%" if len(ranked) == 1 else " ".join(f"{name}x{c}" for name, c in ranked)
        for chunk in _near(members, LABEL_RADIUS_M):  # a group flying apart gets a label per place
            north = max(chunk, key=lambda m: (m.y_m, -m.agent_id))
            groups.append(GroupLabel(team, text, tuple(m.agent_id for m in members), north.x_m, north.y_m))
    phases = sorted({(m.true_team, int(tr.phase[sample, replay_col])) for m, replay_col in
                     zip(marks, np.flatnonzero(tr.active[sample])) if tr.phase[sample, replay_col] >= 1})
    by_team: dict[int, int] = {}
    for team, phase in phases:
        by_team[team] = max(by_team.get(team, 0), phase)
    return FrameData(int(sample), float(tr.time[sample]), tuple(marks), tuple(groups),
                     tuple(e for e in events if e.sample <= sample), tuple(sorted(by_team.items())))


def _near(marks: Sequence[AircraftMark], radius_m: float) -> list[list[AircraftMark]]:
    """``marks`` split into places: connected components of "within ``radius_m`` horizontally"."""
    left = list(marks)
    out = []
    while left:
        chunk, frontier = [left.pop(0)], 0
        while frontier < len(chunk):
            c = chunk[frontier]
            close = [m for m in left if math.hypot(m.x_m - c.x_m, m.y_m - c.y_m) <= radius_m]
            chunk += close
            left = [m for m in left if m not in close]
            frontier += 1
        out.append(sorted(chunk, key=lambda m: m.agent_id))
    return out


def frame_samples(time: np.ndarray, fps: float) -> np.ndarray:
    """Sample indices of an animation at ``fps`` frames per second of scenario time: the samples
    nearest to t0, t0 + 1/fps, ... up to the last sample."""
    if not (fps > 0 and math.isfinite(fps)):
        raise MrtgnError(f"must be a positive number of frames per second of scenario time, got {fps}", field="fps")
    if time.size < 2:
        return np.zeros(time.size, dtype=np.int64)
    step = float(np.median(np.diff(time)))
    rate = 1.0 / step
    if fps > rate * (1 + 1e-6):
        raise MrtgnError(f"{fps:g} frames per second exceeds the scenario's sample rate of {rate:g} Hz", field="fps")
    count = int(math.floor((time[-1] - time[0]) * fps + 1e-6)) + 1
    wanted = time[0] + np.arange(count) / fps
    return _match(wanted, time, step / 2 + 1e-9)


def snapshot_samples(num_samples: int, count: int) -> np.ndarray:
    """``count`` samples spread evenly from the first to the last (both included)."""
    if count < 1:
        raise MrtgnError(f"must be at least 1, got {count}", field="snapshots")
    if num_samples == 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, num_samples - 1, min(count, num_samples))).astype(np.int64))


# --- plot-predictions ---------------------------------------------------------------------------------


def load_replay(scenario_id: str, predictions: str | Path, graph_dir: str | Path, eval_name: str = DEFAULT_EVAL,
                raw_dir: str | Path | None = None) -> tuple[Replay, list[ReplayEvent], list[dict]]:
    """(replay, events, targets) of ``scenario_id`` for plotting: the graph folder's scenario,
    the predictions checked against it, phase changes and engagements from ``raw_dir``'s events
    table (else phase changes from the phase labels, no engagements) and, from ``raw_dir``'s
    trajectory metadata, the targets as ``{"id", "kind", "x_m", "y_m", "vx_mps", "vy_mps"}``."""
    from mrtgn.dataset.folder import built_entries
    from mrtgn.dataset.graphs import load_scenario

    entries = built_entries(graph_dir)  # only the one scenario is read
    entry = next((e for e in entries if e["scenario_id"] == scenario_id), None)
    if entry is None:
        ids = [e["scenario_id"] for e in entries]
        shown = ", ".join(ids[:6]) + (f", ... ({len(ids)} in all)" if len(ids) > 6 else "")
        raise MrtgnError(f"no scenario {scenario_id!r} in this graph folder (it has: {shown})", path=graph_dir,
                         field="SCENARIO_ID")
    graph = load_scenario(Path(graph_dir) / entry["file"])
    pred_path = resolve_predictions(predictions, eval_name)
    truth = truth_from_graph(graph)
    replay = build_replay(truth, read_predictions(pred_path, scenario_id), pred_path)
    if raw_dir is None:
        return replay, events_from_labels(truth), []
    from mrtgn.sim.recorder import events_path, read_events, read_metadata, trajectory_path

    ev_file, traj_file = events_path(raw_dir, scenario_id), trajectory_path(raw_dir, scenario_id)
    for f in (ev_file, traj_file):
        if not f.is_file():
            raise MrtgnError(f"not found: --raw must be the folder `mrtgn simulate` wrote {scenario_id!r} into",
                             path=f)
    try:
        events = read_events(ev_file)
        meta = read_metadata(traj_file)
    except (OSError, ValueError) as err:
        raise MrtgnError(f"not a readable parquet file ({err})", path=ev_file) from None
    targets = []
    for tg in meta.get("scenario", {}).get("targets", []):
        h = math.radians(float(tg.get("heading_deg", 0.0)))
        v = float(tg.get("speed_mps", 0.0))
        targets.append({"id": str(tg["id"]), "kind": str(tg.get("kind", "")), "x_m": float(tg["x_m"]),
                        "y_m": float(tg["y_m"]), "vx_mps": v * math.sin(h), "vy_mps": v * math.cos(h)})
    return replay, events_from_table(events, truth), targets
