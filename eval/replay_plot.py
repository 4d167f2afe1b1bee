"""``mrtgn plot-predictions``: one scenario replayed with a model's predictions (data from
:mod:`mrtgn.eval.replay`), drawn with matplotlib's Agg backend.

Layout, animation (``.gif`` through matplotlib's Pillow writer, ``.mp4`` through its ffmpeg
writer when ffmpeg is installed):

- top view (x east, y north, km): every active aircraft as a marker whose *shape* is its true
  team and whose *fill colour* is its predicted team (a predicted group matched to a true team
  has that team's colour, see :func:`mrtgn.eval.replay.align_teams`; hollow = not observed),
  a red ring where the predicted team or intent is wrong, one label per predicted group with its
  predicted intent and mean probability, the last seconds of each track, targets, team phase
  changes ("T1 P2") and weapon engagements (red stars) so far;
- beside it the clock, the share of aircraft with a correct intent and team, the aircraft that
  are wrong now, and the legend;
- an altitude strip over the whole scenario, each track coloured by its predicted team;
- a timeline per aircraft: true intent (upper band) against predicted intent (lower band), a
  thin red band where its team is wrong, its ECS (triangle) and TTSS@k (diamond) sample, and
  (right) their values in samples since the aircraft was first seen.

``.png`` gives a row of snapshots (top views at evenly spread samples, lettered) above the same
altitude strip and timeline, where the snapshot samples are marked. :func:`plot_tracks` draws
the same snapshots for tracks without truth (``mrtgn predict --plot``; a replay with
``has_truth = False``: shape and fill are the predicted team, nothing is marked wrong). Frames are drawn from
:class:`mrtgn.eval.replay.FrameData`, which :func:`plot_predictions` returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from PIL import Image  # noqa: E402  (matplotlib's own dependency)

from mrtgn.errors import MrtgnError  # noqa: E402
from mrtgn.eval.replay import (  # noqa: E402
    DEFAULT_EVAL, EXTRA_GROUP_BASE, FrameData, Replay, ReplayEvent, frame_data, frame_samples, load_replay,
    snapshot_samples)
from mrtgn.io import atomic_path  # noqa: E402
from mrtgn.labels import INTENT_NAMES, ROLE_NAMES  # noqa: E402
from mrtgn.progress import NullProgress, Progress  # noqa: E402

FORMATS = (".gif", ".mp4", ".png")
DEFAULT_DPI = {".gif": 64, ".mp4": 100, ".png": 100}
TRAIL_S = 10.0
WRONG = "#d62728"
UNOBSERVED = "#c8c8c8"
INTENT_COLOURS = {"SSS": "#66c2a5", "EPS": "#fc8d62", "ASS": "#8da0cb", "Recon": "#e78ac3", "NM": "#b3b3b3"}
TEAM_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf", "#bcbd22", "#e377c2")
"""Mission teams (red is kept for "wrong", grey for NM aircraft)."""
EXTRA_PALETTE = ("#000000", "#6b3d9a", "#b15928", "#1b9e77", "#e7298a")
TEAM_MARKERS = ("o", "s", "^", "D", "p", "h", "<", ">")
NM_MARKER = "X"
TARGET_MARKER = "v"
SUBROWS, TRUE_BAND, PRED_BAND, TEAM_BAND = 12, (0, 4), (4, 8), (8, 10)
"""Timeline image rows per aircraft: true intent, predicted intent, wrong team, then a gap."""


@dataclass(frozen=True)
class ReplayPlot:
    """What :func:`plot_predictions` wrote and the frame data it drew (one per frame or snapshot)."""

    path: Path
    kind: str  # "animation" or "snapshots"
    frames: tuple[FrameData, ...]
    predictions: Path
    size_px: tuple[int, int]  # width, height of the picture (of each frame)


class _Style:
    """Colours (predicted team), marker shapes (true team) and names of one scenario's teams."""

    def __init__(self, replay: Replay):
        tr = replay.truth
        intent_of: dict[int, int] = {}
        intents = tr.intent if replay.has_truth else replay.intent_pred  # without truth: the predicted team's
        for team in np.unique(tr.team[tr.active]):
            intent_of[int(team)] = int(np.bincount(intents[tr.active & (tr.team == team)].clip(0)).argmax())
        nm = INTENT_NAMES.index("NM")
        self.mission = [t for t in sorted(intent_of) if intent_of[t] != nm]
        self.nm = [t for t in sorted(intent_of) if intent_of[t] == nm]
        self.intent_of = intent_of
        self.colours = {t: TEAM_PALETTE[k % len(TEAM_PALETTE)] for k, t in enumerate(self.mission)}
        self.colours.update({t: str(round(0.35 + 0.35 * k / max(1, len(self.nm) - 1), 3)) for k, t in enumerate(self.nm)})
        extras = sorted({int(v) for v in np.unique(replay.shown_team) if v >= EXTRA_GROUP_BASE})
        self.colours.update({v: EXTRA_PALETTE[k % len(EXTRA_PALETTE)] for k, v in enumerate(extras)})
        self.extras = extras
        self.markers = {t: TEAM_MARKERS[k % len(TEAM_MARKERS)] for k, t in enumerate(self.mission)}
        self.markers.update({t: NM_MARKER for t in self.nm})
        self.order = {t: k for k, t in enumerate(self.mission + self.nm)}

    def colour(self, shown: int) -> str:
        return self.colours.get(shown, UNOBSERVED)

    def team_name(self, team: int) -> str:
        return f"T{team}"


# --- public entry point -----------------------------------------------------------------------


def plot_predictions(
    scenario_id: str,
    predictions: str | Path,
    graph_dir: str | Path,
    out: str | Path,
    eval_name: str = DEFAULT_EVAL,
    raw_dir: str | Path | None = None,
    fps: float = 2.0,
    playback_fps: float = 10.0,
    snapshots: int = 4,
    dpi: int | None = None,
    progress: Progress = NullProgress(),
) -> ReplayPlot:
    """Draw ``scenario_id`` of ``graph_dir`` with the predictions ``predictions`` names (a run
    folder, an evaluation folder or a ``predictions.parquet``; see
    :func:`mrtgn.eval.replay.resolve_predictions`) into ``out``: ``.gif`` / ``.mp4`` animate at
    ``fps`` frames per second of scenario time, played at ``playback_fps``; ``.png`` is a grid
    of ``snapshots`` snapshots. Every input is checked before anything is written."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise MrtgnError(f"unknown output format {out.suffix!r} (known: {', '.join(FORMATS)})", path=out, field="out")
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise MrtgnError("writing .mp4 needs ffmpeg on PATH, which is not installed: write a .gif instead",
                         path=out, field="out")
    if not (playback_fps > 0 and math.isfinite(playback_fps)):
        raise MrtgnError(f"must be a positive number, got {playback_fps}", field="playback_fps")
    dpi = DEFAULT_DPI[suffix] if dpi is None else dpi
    if dpi < 20:
        raise MrtgnError(f"must be at least 20, got {dpi}", field="dpi")
    replay, events, targets = load_replay(scenario_id, predictions, graph_dir, eval_name, raw_dir)
    if suffix == ".png":
        samples = snapshot_samples(replay.truth.time.size, snapshots)
    else:
        samples = frame_samples(replay.truth.time, fps)
    frames = tuple(frame_data(replay, int(s), events) for s in samples)
    style = _Style(replay)
    if suffix == ".png":
        size = _write_snapshots(replay, frames, events, targets, style, out, dpi, progress)
        return ReplayPlot(out, "snapshots", frames, replay.source, size)
    size = _animate(replay, frames, events, targets, style, out, suffix, dpi, playback_fps, progress)
    return ReplayPlot(out, "animation", frames, replay.source, size)


def plot_tracks(pred, out: str | Path, run_name: str, snapshots: int = 4, dpi: int | None = None,
                progress: Progress = NullProgress()) -> Path:
    """``mrtgn predict --plot``: the snapshot grid (``.png``) of one predicted source without
    truth (``pred``: :class:`mrtgn.eval.predict.SourcePrediction`), drawn by the same code as
    :func:`plot_predictions`: shape and fill are the predicted team, labels its intent, the
    timeline the predicted intent only; nothing is marked wrong and no earliness is scored."""
    from mrtgn.eval.replay import replay_without_truth

    out = Path(out)
    res = pred.res
    replay = replay_without_truth(res.source, res.time, res.agent_ids, res.active, res.position, pred.team,
                                  pred.intent, pred.prob, run_name)
    frames = tuple(frame_data(replay, int(s)) for s in snapshot_samples(res.time.size, snapshots))
    _write_snapshots(replay, frames, [], [], _Style(replay), out, DEFAULT_DPI[".png"] if dpi is None else dpi,
                     progress)
    return out


def _write_snapshots(replay, frames, events, targets, style, out: Path, dpi: int, progress: Progress) -> tuple[int, int]:
    """Draw the snapshot grid into ``out`` (PNG, atomically); its size in pixels."""
    progress.start(1, f"snapshots of {replay.scenario_id}")
    fig = _snapshot_figure(replay, frames, events, targets, style)
    with atomic_path(out, suffix=".tmp.png") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    progress.advance(1)
    with Image.open(out) as im:
        return im.size


# --- the figure parts ------------------------------------------------------------------------------


class _TopView:
    """The top view of one axes; ``draw(frame)`` replaces the previous frame's artists."""

    def __init__(self, ax, replay: Replay, style: _Style, targets: Sequence[dict], fontsize: float = 8.0,
                 trail_s: float = TRAIL_S):
        self.ax, self.replay, self.style, self.targets, self.fontsize = ax, replay, style, targets, fontsize
        tr = replay.truth
        self.xy = tr.position[:, :, :2] / 1000.0  # km
        pts = self.xy[tr.active]
        extra = [(t["x_m"] / 1000.0 + t["vx_mps"] * s / 1000.0, t["y_m"] / 1000.0 + t["vy_mps"] * s / 1000.0)
                 for t in targets for s in (float(tr.time[0]), float(tr.time[-1]))]
        if extra:
            pts = np.vstack([pts, np.array(extra)])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = max(float((hi - lo).max()), 1.0)
        centre = (lo + hi) / 2
        half = span / 2 * 1.08 + 0.5
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.25, lw=0.5)
        ax.tick_params(labelsize=fontsize - 1)
        ax.set_xlabel("x east (km)", fontsize=fontsize)
        ax.set_ylabel("y north (km)", fontsize=fontsize)
        step = float(np.median(np.diff(tr.time))) if tr.time.size > 1 else 1.0
        self.trail = max(1, int(round(trail_s / step)))
        self.column = {int(a): i for i, a in enumerate(tr.agent_ids)}
        seg_ok = np.zeros(tr.active.shape, dtype=bool)
        seg_ok[1:] = tr.active[1:] & tr.active[:-1]
        self.seg_ok = seg_ok
        self.seg_colour = np.array([[style.colour(int(s)) if o else UNOBSERVED for s, o in zip(row_s, row_o)]
                                    for row_s, row_o in zip(replay.shown_team, replay.observed)], dtype=object)
        self.artists: list = []

    def draw(self, frame: FrameData, animated: bool = False) -> None:
        """Replace the previous frame's artists by this frame's (``animated``: for blitting)."""
        for a in self.artists:
            a.remove()
        self.artists = []
        self._draw(frame)
        for a in self.artists:
            a.set_animated(animated)

    def _draw(self, frame: FrameData) -> None:
        ax, style, fs, s = self.ax, self.style, self.fontsize, frame.sample
        lo = max(1, s - self.trail + 1)
        segs, cols = [], []
        for t in range(lo, s + 1):
            for n in np.flatnonzero(self.seg_ok[t]):
                segs.append(self.xy[t - 1:t + 1, n])
                cols.append(self.seg_colour[t, n])
        if segs:
            self.artists.append(ax.add_collection(LineCollection(segs, colors=cols, linewidths=1.0, alpha=0.7,
                                                                 zorder=2)))
        for tg in self.targets:
            x = (tg["x_m"] + tg["vx_mps"] * frame.time_s) / 1000.0
            y = (tg["y_m"] + tg["vy_mps"] * frame.time_s) / 1000.0
            self.artists.append(ax.scatter([x], [y], marker=TARGET_MARKER, s=60, c="black", zorder=3))
            self.artists.append(ax.annotate(tg["id"], (x, y), xytext=(5, -9), textcoords="offset points",
                                            fontsize=fs - 1, zorder=3))
        pos = self.replay.truth.position
        for e in frame.events:
            if e.kind == "phase" and s - e.sample >= self.trail:
                continue  # a phase change is labelled while it is recent (the strips below keep them all)
            n = self.column[e.agent_id]
            x, y = pos[e.sample, n, 0] / 1000.0, pos[e.sample, n, 1] / 1000.0
            if e.kind == "engage":
                self.artists.append(ax.scatter([x], [y], marker="*", s=150, c=WRONG, edgecolors="black",
                                               linewidths=0.4, zorder=6))
            else:
                self.artists.append(ax.annotate(f"{style.team_name(e.team)} {e.text}", (x, y), fontsize=fs - 2,
                                                color="#444444", ha="center", va="center", zorder=2,
                                                bbox={"boxstyle": "round,pad=0.15", "fc": "#f4f4f4",
                                                      "ec": "#999999", "lw": 0.5}))
        wrong = [a for a in frame.aircraft if a.wrong]
        if wrong:
            self.artists.append(ax.scatter([a.x_m / 1000 for a in wrong], [a.y_m / 1000 for a in wrong], marker="o",
                                           s=230, facecolors="none", edgecolors=WRONG, linewidths=1.6, zorder=4))
        by_shape: dict[str, list] = {}
        for a in frame.aircraft:
            by_shape.setdefault(style.markers.get(a.true_team, "o"), []).append(a)
        for marker, marks in by_shape.items():
            face = [style.colour(a.shown_team) if a.observed else "white" for a in marks]
            edge = ["black" if a.observed else "#888888" for a in marks]
            self.artists.append(ax.scatter([a.x_m / 1000 for a in marks], [a.y_m / 1000 for a in marks], marker=marker,
                                           s=55, c=face, edgecolors=edge, linewidths=0.7, zorder=5))
        self._labels(frame)

    def _labels(self, frame: FrameData) -> None:
        """One label per predicted group, placed beside its northernmost member where it does not
        cover another label (first free of a few offsets, else the first)."""
        ax, fs = self.ax, self.fontsize
        fig = ax.figure
        px = fig.dpi / 72.0
        placed: list[tuple[float, float, float, float]] = []
        for g in sorted(frame.groups, key=lambda g: (-g.y_m, g.x_m)):
            ax_xy = ax.transData.transform((g.x_m / 1000.0, g.y_m / 1000.0))
            w, h = (0.62 * fs * len(g.text) + 6) * px, (1.5 * fs + 4) * px
            options = [(7, 5), (7, -5 - h / px), (-7 - w / px, 5), (-7 - w / px, -5 - h / px),
                       (7, 5 + h / px), (7, -5 - 2 * h / px), (-7 - w / px, 5 + h / px), (-7 - w / px, -5 - 2 * h / px)]
            choice = options[0]
            for dx, dy in options:
                box = (ax_xy[0] + dx * px, ax_xy[1] + dy * px, w, h)
                if not any(_overlap(box, other) for other in placed):
                    choice = (dx, dy)
                    break
            placed.append((ax_xy[0] + choice[0] * px, ax_xy[1] + choice[1] * px, w, h))
            colour = self.style.colour(g.shown_team)
            self.artists.append(ax.annotate(
                g.text, (g.x_m / 1000.0, g.y_m / 1000.0), xytext=(choice[0] + 3, choice[1] + 2),
                textcoords="offset points", fontsize=fs, ha="left", va="bottom", zorder=7, annotation_clip=False,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": colour, "lw": 1.2, "alpha": 0.9}))


def _overlap(a, b) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def _agent_rows(replay: Replay, style: _Style) -> list[int]:
    """Agent columns in timeline order: by true team (missions, then NM), then agent id."""
    tr = replay.truth
    cols = [n for n in range(tr.agent_ids.size) if tr.active[:, n].any()]
    team = {n: int(tr.team[tr.active[:, n], n][0]) for n in cols}
    return sorted(cols, key=lambda n: (style.order.get(team[n], 99), int(tr.agent_ids[n])))


def _draw_altitude(ax, replay: Replay, style: _Style, events: Sequence[ReplayEvent], fontsize: float) -> None:
    tr = replay.truth
    z = tr.position[:, :, 2]
    segs, cols = [], []
    for n in range(tr.agent_ids.size):
        ok = np.flatnonzero(tr.active[1:, n] & tr.active[:-1, n]) + 1
        for t in ok:
            segs.append([(tr.time[t - 1], z[t - 1, n]), (tr.time[t], z[t, n])])
            cols.append(style.colour(int(replay.shown_team[t, n])) if replay.observed[t, n] else UNOBSERVED)
    if segs:
        ax.add_collection(LineCollection(segs, colors=cols, linewidths=1.0))
    zs = z[tr.active]
    lo, hi = (float(zs.min()), float(zs.max())) if zs.size else (0.0, 1.0)
    pad = max(50.0, 0.08 * (hi - lo))
    ax.set_ylim(lo - pad, hi + pad * 4.5)  # room above for the phase-change labels
    duration = max(float(tr.time[-1] - tr.time[0]), 1e-9) if tr.time.size else 1.0
    last_at: list[float] = []  # per label row, the time of its last label
    for e in events:
        col = int(np.flatnonzero(tr.agent_ids == e.agent_id)[0])
        if e.kind == "engage":
            ax.scatter([e.time_s], [z[e.sample, col]], marker="*", s=90, c=WRONG, edgecolors="black",
                       linewidths=0.4, zorder=5)
        else:
            ax.axvline(e.time_s, color="#777777", ls="--", lw=0.7, zorder=1)
            level = next((k for k, t in enumerate(last_at) if e.time_s - t > 0.045 * duration), len(last_at))
            if level == len(last_at):
                last_at.append(e.time_s)
            last_at[level] = e.time_s
            ax.annotate(f"{style.team_name(e.team)} {e.text}", (e.time_s, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(2, -2 - 9 * (level % 4)), textcoords="offset points", fontsize=fontsize - 2,
                        va="top", color="#444444")
    ax.set_ylabel("altitude (m)", fontsize=fontsize)
    ax.tick_params(labelsize=fontsize - 1)
    ax.grid(alpha=0.25, lw=0.5)
    ax.set_title("altitude, coloured by predicted team (grey: not observed); dashed: team phase changes",
                 fontsize=fontsize, loc="left")


def _draw_timeline(ax, replay: Replay, style: _Style, fontsize: float) -> None:
    tr = replay.truth
    rows = _agent_rows(replay, style)
    T = tr.time.size
    img = np.ones((SUBROWS * len(rows), T, 3))
    rgb = {name: matplotlib.colors.to_rgb(c) for name, c in INTENT_COLOURS.items()}
    wrong = matplotlib.colors.to_rgb(WRONG)
    for r, n in enumerate(rows):
        base = SUBROWS * r
        for t in np.flatnonzero(tr.active[:, n]):
            if replay.has_truth and tr.intent[t, n] >= 0:
                img[base + TRUE_BAND[0]:base + TRUE_BAND[1], t] = rgb[INTENT_NAMES[tr.intent[t, n]]]
            if replay.observed[t, n]:
                img[base + PRED_BAND[0]:base + PRED_BAND[1], t] = rgb[INTENT_NAMES[replay.intent_pred[t, n]]]
                if not replay.team_ok[t, n]:
                    img[base + TEAM_BAND[0]:base + TEAM_BAND[1], t] = wrong
    step = float(np.median(np.diff(tr.time))) if T > 1 else 1.0
    x0, x1 = float(tr.time[0]) - step / 2, float(tr.time[-1]) + step / 2
    ax.imshow(img, aspect="auto", interpolation="nearest", extent=(x0, x1, len(rows), 0))
    ax.set_xlim(x0, x1)
    labels = []
    for r, n in enumerate(rows):
        team = int(tr.team[tr.active[:, n], n][0])
        role = int(tr.role[tr.active[:, n], n][0])
        labels.append(f"#{tr.agent_ids[n]} {style.team_name(team)} {ROLE_NAMES[role] if role >= 0 else ''}".strip())
        if not replay.has_truth:
            continue  # nothing to score
        if replay.ecs[n] >= 0:
            ax.scatter([tr.time[replay.ecs[n]]], [r + TRUE_BAND[1] / SUBROWS], marker="v", s=26, c="black", edgecolors="white",
                       linewidths=0.5, zorder=3)
        if replay.ttss[n] >= 0:
            ax.scatter([tr.time[replay.ttss[n]]], [r + sum(PRED_BAND) / 2 / SUBROWS], marker="D", s=18, c="black", edgecolors="white",
                       linewidths=0.5, zorder=3)
        e, s = replay.ecs_index.get(n), replay.ttss_index.get(n)
        text = "not scored" if n not in replay.ecs_index else f"{'never' if e is None else e} / {'never' if s is None else s}"
        ax.text(1.005, 1 - (r + 0.35) / len(rows), text, transform=ax.transAxes, fontsize=fontsize - 2, va="center")
    if replay.has_truth:
        ax.text(1.005, 1.0, f"ECS / TTSS@{replay.k}\n(samples)", transform=ax.transAxes, fontsize=fontsize - 2,
                va="bottom")
    ax.set_yticks([r + TRUE_BAND[1] / SUBROWS for r in range(len(rows))], labels, fontsize=fontsize - 2)
    ax.tick_params(axis="y", length=0)
    ax.tick_params(axis="x", labelsize=fontsize - 1)
    ax.set_xlabel("time (s)", fontsize=fontsize)
    if replay.has_truth:
        ax.set_title("intent per aircraft: upper band true, lower band predicted (white: not observed), "
                     f"red: wrong team;  \u25bc ECS, \u25c6 TTSS@{replay.k}", fontsize=fontsize, loc="left")
    else:
        ax.set_title("predicted intent per aircraft (no truth: white where absent)", fontsize=fontsize, loc="left")


def _legend(ax, replay: Replay, style: _Style, fontsize: float, has_targets: bool, has_engage: bool,
            ncol: int = 1) -> None:
    ax.axis("off")
    tr = replay.truth

    def size(team):
        return int(tr.active.any(axis=0)[(tr.team == team).any(axis=0)].sum())

    handles, labels = [], []
    for t in style.mission:
        handles.append(Line2D([], [], ls="", marker=style.markers[t], mfc=style.colour(t), mec="black", ms=7))
        labels.append(f"{style.team_name(t)} {INTENT_NAMES[style.intent_of[t]]} ({size(t)} aircraft)")
    if style.nm:
        handles.append(Line2D([], [], ls="", marker=NM_MARKER, mfc=style.colour(style.nm[0]), mec="black", ms=7))
        labels.append(f"NM aircraft ({len(style.nm)}, each its own team)" if replay.has_truth
                      else f"predicted NM ({len(style.nm)} group(s))")
    if style.extras:
        handles.append(Line2D([], [], ls="", marker="o", mfc=EXTRA_PALETTE[0], mec="black", ms=7))
        labels.append("predicted group matching no true team")
    if replay.has_truth:
        handles += [Line2D([], [], ls="", marker="o", mfc="white", mec="#888888", ms=7),
                    Line2D([], [], ls="", marker="o", mfc="none", mec=WRONG, mew=1.6, ms=12)]
        labels += ["not observed (yet)", "wrong predicted team or intent"]
    if has_engage:
        handles.append(Line2D([], [], ls="", marker="*", mfc=WRONG, mec="black", ms=10))
        labels.append("weapon engagement")
    if has_targets:
        handles.append(Line2D([], [], ls="", marker=TARGET_MARKER, mfc="black", mec="black", ms=7))
        labels.append("target")
    first = ax.legend(handles, labels, loc="upper left", fontsize=fontsize - 1, frameon=False, ncol=ncol,
                      title=_legend_title(replay), title_fontsize=fontsize - 1,
                      alignment="left", borderaxespad=0.0)
    ax.add_artist(first)
    intents = [Patch(fc=INTENT_COLOURS[n], ec="none") for n in INTENT_NAMES]
    ax.legend(intents, list(INTENT_NAMES), loc="lower left", fontsize=fontsize - 1, frameon=False,
              ncol=len(INTENT_NAMES), title="intent colours (timeline)", title_fontsize=fontsize - 1,
              alignment="left", borderaxespad=0.0, handlelength=1.2, columnspacing=0.8)


def _legend_title(replay: Replay) -> str:
    if not replay.has_truth:
        return "shape and fill: predicted team (no truth)"
    return "shape: true team, fill: predicted team" if replay.has_team_head \
        else "shape and fill: true team (the model has no team head)"


def _summary(frame: FrameData, truth: bool = True) -> str:
    seen = [a for a in frame.aircraft if a.observed]
    if not seen:
        return "no aircraft observed yet"
    if not truth:
        return f"{len(seen)} aircraft in {len({a.shown_team for a in seen})} predicted team(s)"
    ok_i = sum(a.intent_ok for a in seen)
    ok_t = sum(a.team_ok for a in seen)
    return f"intent right {ok_i}/{len(seen)} \u00b7 team right {ok_t}/{len(seen)}"


def _phases(frame: FrameData, style: _Style) -> str:
    return " \u00b7 ".join(f"{style.team_name(t)} P{p}" for t, p in frame.phases)


def _wrong_ids(frame: FrameData, limit: int) -> str:
    ids = [f"#{a.agent_id}" for a in frame.wrong]
    if not ids:
        return ""
    more = f" +{len(ids) - limit}" if len(ids) > limit else ""
    return f"wrong now ({len(ids)}): " + " ".join(ids[:limit]) + more


def _wrong_lines(frame: FrameData, limit: int) -> list[str]:
    lines = []
    for a in frame.wrong:
        parts = []
        if not a.intent_ok:
            parts.append(f"{a.intent_pred} (true {a.true_intent})")
        if not a.team_ok:
            parts.append("team")
        lines.append(f"#{a.agent_id}: " + ", ".join(parts))
    if len(lines) > limit:
        lines = lines[:limit - 1] + [f"... and {len(lines) - limit + 1} more"]
    return lines


def _grid_heights(replay: Replay) -> float:
    return 0.24 * max(1, int(replay.truth.active.any(axis=0).sum())) + 0.9


def _bottom(fig, gs_alt, gs_tl, replay, style, events, fontsize):
    ax_alt = fig.add_subplot(gs_alt)
    ax_tl = fig.add_subplot(gs_tl, sharex=ax_alt)
    _draw_timeline(ax_tl, replay, style, fontsize)
    _draw_altitude(ax_alt, replay, style, events, fontsize)
    ax_alt.tick_params(labelbottom=False)
    return ax_alt, ax_tl


def _header(replay: Replay) -> str:
    tr = replay.truth
    name = replay.source.parent.name if replay.source.name == "predictions.parquet" else replay.source.name
    run = replay.source.parent.parent.parent.name if replay.source.parent.parent.name == "eval" else ""
    where = f"{run} {name}".strip()
    return f"{tr.scenario_id}: predictions of {where}"


def _animate(replay, frames, events, targets, style, out, suffix, dpi, playback_fps, progress) -> tuple[int, int]:
    fs = 9.0
    tl_h = _grid_heights(replay)
    fig = plt.figure(figsize=(12.0, 6.6 + 1.6 + tl_h))
    gs = fig.add_gridspec(3, 2, height_ratios=[6.6, 1.6, tl_h], width_ratios=[1.25, 1.0], hspace=0.2, wspace=0.08,
                          left=0.11, right=0.89, top=0.95, bottom=0.04)
    ax_top = fig.add_subplot(gs[0, 0])
    side = gs[0, 1].subgridspec(2, 1, height_ratios=[1.0, 1.25], hspace=0.05)
    ax_info = fig.add_subplot(side[0])
    ax_info.axis("off")
    _legend(fig.add_subplot(side[1]), replay, style, fs, bool(targets), any(e.kind == "engage" for e in events))
    ax_alt, ax_tl = _bottom(fig, gs[1, :], gs[2, :], replay, style, events, fs)
    fig.suptitle(_header(replay), fontsize=fs + 2, x=0.11, ha="left")
    top = _TopView(ax_top, replay, style, targets, fontsize=fs)
    cursors = [ax.axvline(frames[0].time_s, color="black", lw=1.2, zorder=6) for ax in (ax_alt, ax_tl)]
    clock = ax_info.text(0.02, 0.97, "", transform=ax_info.transAxes, fontsize=fs + 7, va="top", family="monospace")
    score = ax_info.text(0.02, 0.74, "", transform=ax_info.transAxes, fontsize=fs + 1, va="top")
    wrong = ax_info.text(0.02, 0.56, "", transform=ax_info.transAxes, fontsize=fs, va="top", color=WRONG)
    moving = [*cursors, clock, score, wrong]
    for a in moving:
        a.set_animated(True)
    # Blitting: the static parts (axes, strips, timeline, legend) are drawn once; each frame
    # restores them and draws only the moving artists on top.
    w, h = fig.get_size_inches()
    fig.set_size_inches(round(w * dpi) / dpi, round(h * dpi) / dpi)
    fig.set_dpi(dpi)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    writer = _PillowFrames(fps=playback_fps) if suffix == ".gif" else _FFMpegFrames(fps=playback_fps)
    n_samples = replay.truth.time.size
    progress.start(len(frames), f"frames of {replay.scenario_id}")
    with atomic_path(out, suffix=".tmp" + suffix) as tmp:
        with writer.saving(fig, str(tmp), dpi):
            for f in frames:
                top.draw(f, animated=True)
                for c in cursors:
                    c.set_xdata([f.time_s, f.time_s])
                clock.set_text(f"t = {f.time_s:6.1f} s")
                score.set_text(f"sample {f.sample + 1} / {n_samples}   {_phases(f, style)}\n"
                               f"{_summary(f, replay.has_truth)}")
                lines = _wrong_lines(f, 7)
                wrong.set_text("wrong now:\n" + "\n".join(lines) if lines else "")
                canvas.restore_region(background)
                for a in sorted([*top.artists, *moving], key=lambda a: a.get_zorder()):
                    a.axes.draw_artist(a)
                rgba = np.asarray(canvas.buffer_rgba())
                if rgba.shape[1::-1] != tuple(writer.frame_size):  # the raw ffmpeg stream relies on it
                    raise MrtgnError(f"frame of {rgba.shape[1::-1]} px, the video writer expects "
                                     f"{writer.frame_size}", path=out)
                writer.grab_rgba(rgba)
                progress.advance(1)
    plt.close(fig)
    return int(rgba.shape[1]), int(rgba.shape[0])


class _PillowFrames(animation.PillowWriter):
    """matplotlib's Pillow (GIF) writer, fed with already drawn frames."""

    def grab_rgba(self, rgba: np.ndarray) -> None:
        self._frames.append(Image.fromarray(np.ascontiguousarray(rgba[..., :3])))


class _FFMpegFrames(animation.FFMpegWriter):
    """matplotlib's ffmpeg writer (H.264), fed with already drawn RGBA frames."""

    def __init__(self, fps: float):
        super().__init__(fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"])
        self.frame_format = "rgba"

    def grab_rgba(self, rgba: np.ndarray) -> None:
        self._proc.stdin.write(np.ascontiguousarray(rgba).tobytes())


def _snapshot_figure(replay, frames, events, targets, style):
    fs = 8.5
    n = len(frames)
    tl_h = _grid_heights(replay)
    panel = 3.6
    width = panel * n + 3.4
    fig = plt.figure(figsize=(width, panel + 1.0 + 1.6 + tl_h))
    gs = fig.add_gridspec(3, n + 1, height_ratios=[panel + 0.6, 1.6, tl_h], width_ratios=[panel] * n + [3.2],
                          hspace=0.24, wspace=0.22, left=1.3 / width, right=1 - 1.1 / width, top=0.93, bottom=0.04)
    letters = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
    for k, f in enumerate(frames):
        ax = fig.add_subplot(gs[0, k])
        top = _TopView(ax, replay, style, targets, fontsize=fs)
        top.draw(f)
        if k:
            ax.set_ylabel("")
        ax.set_title(f"{letters[k % 26]}   t = {f.time_s:.1f} s   {_phases(f, style)}\n{_summary(f, replay.has_truth)}",
                     fontsize=fs + 0.5, loc="left")
        ax.text(0.0, -0.17, _wrong_ids(f, 10), transform=ax.transAxes, fontsize=fs - 1, va="top", color=WRONG)
    _legend(fig.add_subplot(gs[0, n]), replay, style, fs, bool(targets), any(e.kind == "engage" for e in events))
    ax_alt, ax_tl = _bottom(fig, gs[1, :], gs[2, :], replay, style, events, fs)
    for k, f in enumerate(frames):
        for ax in (ax_alt, ax_tl):
            ax.axvline(f.time_s, color="black", lw=1.0, zorder=6)
        ax_alt.annotate(letters[k % 26], (f.time_s, 0.0), xycoords=("data", "axes fraction"), xytext=(2, 2),
                        textcoords="offset points", fontsize=fs + 1, weight="bold")
    fig.suptitle(_header(replay), fontsize=fs + 2, x=1.3 / width, ha="left")
    return fig
