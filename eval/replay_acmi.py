"""Tacview exports with a model's predictions: ``mrtgn export-acmi FILE --predictions P`` (a
recording, predicted team and intent beside the true ones, drawn from :mod:`mrtgn.eval.replay`'s
replay of the recorded trajectory) and ``mrtgn predict --acmi`` (tracks without truth,
:func:`export_acmi_tracks`). Both write through :func:`mrtgn.sim.acmi.tracks_acmi_text` with an
overlay whose names share :func:`intent_name`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from mrtgn.labels import INTENT_NAMES
from mrtgn.sim.frames import GeoOrigin
from mrtgn.eval.replay import (DEFAULT_EVAL, EXTRA_GROUP_BASE, Replay, build_replay, read_predictions,
                               resolve_predictions, truth_from_trajectory)

if TYPE_CHECKING:
    from mrtgn.eval.predict import SourcePrediction
    from mrtgn.sim.scenario import Scenario


DEFAULT_ORIGIN = GeoOrigin(0.0, 0.0)
"""The reference point of an ACMI written for tracks without one (x, y, z input)."""


@dataclass(frozen=True)
class AcmiExport:
    out: Path
    aircraft: int
    predictions: Path
    wrong_samples: int  # observed agent-samples with a wrong intent or team


def export_acmi_predictions(trajectory_file: str | Path, out_file: str | Path, predictions: str | Path,
                            eval_name: str = DEFAULT_EVAL) -> AcmiExport:
    """``mrtgn export-acmi FILE --predictions P``: the Tacview export with, for every aircraft and
    sample, the predicted team and intent beside the true ones.

    Per aircraft line (properties written when they change): ``Name`` gains ``| <intent> <p>%``
    and ``| WRONG intent (true X)`` / ``| WRONG team`` / ``| WRONG team+intent``, or ``| not
    observed``; ``Color`` is the predicted team's colour (a group matched to a true team takes
    that team's colour, unmatched groups a colour no mission team uses); the true team stays in
    ``Coalition`` and ``Group``. Custom properties (Tacview's raw telemetry window):
    ``PredTeam``, ``PredIntent``, ``PredProb``, ``PredCorrect`` (1 / 0).
    """
    from mrtgn.io import atomic_write_text
    from mrtgn.sim.acmi import acmi_text, read_recording

    df, scenario = read_recording(trajectory_file)
    pred_path = resolve_predictions(predictions, eval_name)
    truth = truth_from_trajectory(df, trajectory_file)
    rows = read_predictions(pred_path, truth.scenario_id)
    replay = build_replay(truth, rows, pred_path)
    overlay = _AcmiOverlay(replay, df, scenario)
    text, count = acmi_text(df, scenario, overlay=overlay,
                            comments=f"mrtgn predictions from {pred_path}. Color = predicted team; "
                                     "Name = predicted intent and probability; WRONG = wrong team or intent")
    atomic_write_text(out_file, text)
    wrong = int((replay.observed & ~(replay.team_ok & replay.intent_ok)).sum())
    return AcmiExport(Path(out_file), count, pred_path, wrong)


def intent_name(base: str, intent: str, prob: float) -> str:
    """An aircraft's ACMI name with its predicted intent: ``<base> | <intent> <p>%``."""
    return f"{base} | {intent} {100 * prob:.0f}%"


def export_acmi_tracks(pred: "SourcePrediction", out_file: str | Path, origin: GeoOrigin | None = None) -> Path:
    """``mrtgn predict --acmi``: one predicted source as ACMI, no truth. Each aircraft's colour
    is its predicted team's (stable labels, :func:`mrtgn.eval.predict.stable_teams`; colours
    cycle through :data:`mrtgn.sim.acmi.TEAM_COLOURS`), its name ``<name or #id> | <intent>
    <p>%``; custom properties ``PredTeam``, ``PredIntent``, ``PredProb``. Positions are the
    resampled ones, around ``origin`` (the source's own reference point where it has one, else
    :data:`DEFAULT_ORIGIN`); roll and pitch 0, yaw the track's."""
    from mrtgn.io import atomic_write_text
    from mrtgn.sim.acmi import MRTGN_SOURCE_PREFIX, TEAM_COLOURS, tracks_acmi_text

    res = pred.res
    t, n = np.nonzero(res.active)
    df = pd.DataFrame({"time": res.time[t], "agent_id": res.agent_ids[n], "x": res.position[t, n, 0],
                       "y": res.position[t, n, 1], "z": res.position[t, n, 2], "roll": 0.0, "pitch": 0.0,
                       "yaw": res.yaw[t, n]})
    column = {int(a): k for k, a in enumerate(res.agent_ids)}
    base = {int(a): (name or f"#{int(a)}") for a, name in zip(res.agent_ids, res.names)}
    frames = np.unique(t)  # the grid samples that have an aircraft: ACMI frame k is sample frames[k]
    prob = np.take_along_axis(pred.prob, np.maximum(pred.intent, 0)[..., None], axis=-1)[..., 0]

    def colour(label: int) -> str:
        return TEAM_COLOURS[label % len(TEAM_COLOURS)] if label >= 0 else "Grey"

    def overlay(frame: int, agent: int) -> dict[str, str]:
        s, c = int(frames[frame]), column[agent]
        intent, label = INTENT_NAMES[int(pred.intent[s, c])], int(pred.team[s, c])
        props = {"Name": intent_name(base[agent], intent, float(prob[s, c]))}
        if label >= 0:
            props.update(Color=colour(label), PredTeam=f"Team {label}")
        props.update(PredIntent=intent, PredProb=f"{prob[s, c]:.2f}")
        return props

    def static(row) -> dict[str, str]:
        return {"Type": "Air+FixedWing", "Name": base[int(row.agent_id)], "Color": "Grey"}

    text, _ = tracks_acmi_text(df, origin or DEFAULT_ORIGIN, f"mrtgn predictions of {res.source}",
                               f"{MRTGN_SOURCE_PREFIX}predict", static, overlay=overlay,
                               comments="mrtgn predictions without truth. Color = predicted team; "
                                        "Name = predicted intent and probability")
    atomic_write_text(out_file, text)
    return Path(out_file)


class _AcmiOverlay:
    """The per-frame properties of :func:`export_acmi_predictions`."""

    def __init__(self, replay: Replay, df: pd.DataFrame, scenario: "Scenario"):
        from mrtgn.sim.acmi import NM_COLOUR, TEAM_COLOURS

        self.replay = replay
        self.prob = replay.pred_prob
        self.column = {int(a): i for i, a in enumerate(replay.truth.agent_ids)}
        first = df.drop_duplicates("agent_id")
        self.base = {int(r.agent_id): f"{r.airframe} {r.role} #{int(r.agent_id)}" for r in first.itertuples(index=False)}
        mission = [t.id for t in scenario.teams if t.mission != "NM"]
        self.colour = {tid: TEAM_COLOURS[k % len(TEAM_COLOURS)] for k, tid in enumerate(mission)}
        self.nm_colour = NM_COLOUR
        spare = [c for c in TEAM_COLOURS if c not in self.colour.values()] or list(TEAM_COLOURS)
        extras = sorted({int(v) for v in np.unique(replay.shown_team) if v >= EXTRA_GROUP_BASE})
        self.extra_colour = {v: spare[k % len(spare)] for k, v in enumerate(extras)}

    def team_name(self, shown: int) -> str:
        return f"group of #{shown - EXTRA_GROUP_BASE}" if shown >= EXTRA_GROUP_BASE else f"Team {shown}"

    def team_colour(self, shown: int) -> str:
        if shown >= EXTRA_GROUP_BASE:
            return self.extra_colour[shown]
        return self.colour.get(shown, self.nm_colour)

    def __call__(self, frame: int, agent_id: int) -> dict[str, str]:
        r, n = self.replay, self.column[agent_id]
        base = self.base[agent_id]
        if not r.observed[frame, n]:
            return {"Name": f"{base} | not observed", "PredIntent": "", "PredProb": "", "PredCorrect": ""}
        intent = INTENT_NAMES[int(r.intent_pred[frame, n])]
        intent_ok, team_ok = bool(r.intent_ok[frame, n]), bool(r.team_ok[frame, n])
        name = intent_name(base, intent, float(self.prob[frame, n]))
        if not intent_ok and not team_ok:
            name += " | WRONG team+intent"
        elif not intent_ok:
            name += f" | WRONG intent (true {INTENT_NAMES[int(r.truth.intent[frame, n])]})"
        elif not team_ok:
            name += " | WRONG team"
        props = {"Name": name}
        if r.has_team_head:
            shown = int(r.shown_team[frame, n])
            props.update(Color=self.team_colour(shown), PredTeam=self.team_name(shown))
        props.update(PredIntent=intent, PredProb=f"{self.prob[frame, n]:.2f}",
                     PredCorrect="1" if intent_ok and team_ok else "0")
        return props
