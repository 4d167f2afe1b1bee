"""``plot-scenario``: a quick look at one recorded scenario.

Left: top view (x east, y north, km), one line per aircraft coloured by team, a dot at each
aircraft's first sample and a marker wherever its team's phase changes (circle -> P2, star ->
P3); targets as their straight tracks, an X at their final position. Mission teams get distinct
colours, NM aircraft (each its own team) shades of grey. Right: altitude versus time with the
same colours and dashed vertical lines at each team's phase changes. Enough to see at a glance
whether flankers split, the ASS attacker goes low, Recon spreads then converges.

``overlay``: a second table in the same layout (what a sensor observed of the flight,
:func:`mrtgn.eval.plots.plot_observed_scenario`) drawn over the truth in the same colours,
dashed, with a dot at each of its rows, so a person sees what the sensor made of each track.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_path

PHASE_MARKERS = {2: "o", 3: "*"}


def read_scenario_table(trajectory_file: str | Path) -> tuple[Any, dict]:
    """(table, metadata) of a trajectory parquet, checked to have the columns the plot draws."""
    from mrtgn.sim.recorder import read_trajectory

    path = Path(trajectory_file)
    if not path.exists():
        raise MrtgnError("file not found", path=path)
    try:
        df, meta = read_trajectory(path)
    except (OSError, ValueError) as err:
        raise MrtgnError(f"not a readable trajectory parquet file: {err}", path=path) from None
    missing = {"agent_id", "team_id", "intent", "phase", "x", "y", "z", "time"} - set(df.columns)
    if missing:
        raise MrtgnError(f"missing columns {sorted(missing)}: not a mrtgn trajectory file", path=path)
    return df, meta


def plot_scenario(trajectory_file: str | Path, out_png: str | Path, overlay: Any = None,
                  overlay_label: str = "observed") -> Path:
    """Draw one trajectory file (and an ``overlay`` table over it) into ``out_png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(trajectory_file)
    df, meta = read_scenario_table(path)
    fig = scenario_figure(df, meta, path.stem, overlay, overlay_label)
    out = Path(out_png)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return out


def scenario_figure(df: Any, meta: dict, name: str, overlay: Any = None, overlay_label: str = "observed") -> Any:
    """The figure of :func:`plot_scenario`; each truth line has the gid ``truth:<agent>``
    (top view) / ``truth-alt:<agent>``, each overlay line ``overlay:<agent>`` /
    ``overlay-alt:<agent>``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    teams = sorted(df.team_id.unique())
    intent_of = df.groupby("team_id").intent.first()
    mission_teams = [t for t in teams if intent_of[t] != "NM"]
    nm_teams = [t for t in teams if intent_of[t] == "NM"]
    # mission teams in distinct colours; NM aircraft (each its own team) in shades of grey
    tab10 = plt.get_cmap("tab10")
    colour = {t: tab10(k % 10) for k, t in enumerate(mission_teams)}
    colour.update({t: str(0.25 + 0.45 * k / max(1, len(nm_teams) - 1)) for k, t in enumerate(nm_teams)})
    fig, (top, alt) = plt.subplots(1, 2, figsize=(15, 6.5), gridspec_kw={"width_ratios": [1.1, 1.0]})
    labelled: set[int] = set()
    for agent, g in df.groupby("agent_id", sort=True):
        team = int(g.team_id.iloc[0])
        c = colour[team]
        label = None
        if team not in labelled:
            labelled.add(team)
            label = f"team {team} {g.intent.iloc[0]}"
        top.plot(g.x / 1000.0, g.y / 1000.0, color=c, lw=1.0, label=label, gid=f"truth:{agent}")
        top.plot(g.x.iloc[0] / 1000.0, g.y.iloc[0] / 1000.0, "o", color=c, ms=3)
        alt.plot(g.time, g.z, color=c, lw=1.0, gid=f"truth-alt:{agent}")
        changes = g[g.phase.diff().fillna(0) != 0]
        for row in changes.itertuples(index=False):
            marker = PHASE_MARKERS.get(int(row.phase), "x")
            top.plot(row.x / 1000.0, row.y / 1000.0, marker, color=c, ms=8, mec="k", mew=0.5)
    if overlay is not None:
        first = True
        for agent, g in overlay.groupby("agent_id", sort=True):
            c = colour[int(g.team_id.iloc[0])]
            label = overlay_label if first else None
            first = False
            style = dict(color=c, lw=0.8, ls="--", marker=".", ms=2.5, alpha=0.85)
            top.plot(g.x / 1000.0, g.y / 1000.0, label=label, gid=f"overlay:{agent}", **style)
            alt.plot(g.time, g.z, gid=f"overlay-alt:{agent}", **style)
    for team in teams:
        g = df[df.team_id == team].drop_duplicates("time")
        for row in g[g.phase.diff().fillna(0) != 0].itertuples(index=False):
            alt.axvline(row.time, color=colour[team], ls="--", lw=0.8)
    duration_s = float(df.time.max()) if len(df) else 0.0
    for target in meta.get("scenario", {}).get("targets", []):
        # straight track at constant speed, as flown (mrtgn.sim.missions.TargetTrack)
        h = math.radians(target.get("heading_deg", 0.0))
        v = target.get("speed_mps", 0.0)
        x0, y0 = target["x_m"] / 1000.0, target["y_m"] / 1000.0
        x1, y1 = x0 + v * math.sin(h) * duration_s / 1000.0, y0 + v * math.cos(h) * duration_s / 1000.0
        top.plot([x0, x1], [y0, y1], "k:", lw=1.0)
        top.plot(x1, y1, "kX", ms=9)
        top.annotate(f"{target['id']} ({target['kind']})", (x1, y1), fontsize=8)
    scenario_id = df.scenario_id.iloc[0] if len(df) else name
    seen = f", dashed dots: {overlay_label}" if overlay is not None else ""
    top.set(xlabel="x east (km)", ylabel="y north (km)", title=f"{scenario_id}: top view (o: P2, *: P3{seen})")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(fontsize=7, loc="best")
    alt.set(xlabel="time (s)", ylabel="altitude (m)", title="altitude (dashed: phase changes)")
    fig.tight_layout()
    return fig
