"""Every evaluation plot, drawn with matplotlib's Agg backend and written atomically as PNG.

Functions take plain data (lists, dicts, arrays: what ``metrics.json`` holds) rather than runs,
so the evaluate and experiment stages, and tests, call them the same way. Each returns the path
it wrote.

"Never" values (an agent that never reaches ECS / TTSS@k) are drawn explicitly, never dropped:
grey cells in the heatmap, a separate column on the scatter's edge, a count in the ECS legend.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mrtgn.io import atomic_path  # noqa: E402
from mrtgn.labels import INTENT_NAMES  # noqa: E402

DPI = 120


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _annotate(ax: plt.Axes, values: np.ndarray, text: np.ndarray, threshold: float) -> None:
    for (i, j), v in np.ndenumerate(values):
        if text[i, j]:
            colour = "white" if np.isfinite(v) and v > threshold else "black"
            ax.text(j, i, text[i, j], ha="center", va="center", fontsize=7, color=colour)


def plot_confusion(
    confusion: Sequence[Sequence[int]], path: str | Path, names: Sequence[str] = INTENT_NAMES, title: str = "Intent confusion"
) -> Path:
    """Confusion matrix (rows true, columns predicted): colour = row-normalised rate (recall of
    the true intent), text = count."""
    counts = np.asarray(confusion, dtype=np.float64)
    rows = counts.sum(axis=1, keepdims=True)
    rate = np.divide(counts, rows, out=np.zeros_like(counts), where=rows > 0)
    fig, ax = plt.subplots(figsize=(4.8, 4.2))
    im = ax.imshow(rate, cmap="Blues", vmin=0.0, vmax=1.0)
    _annotate(ax, rate, np.vectorize(lambda c: f"{int(c)}")(counts), threshold=0.6)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("predicted intent")
    ax.set_ylabel("true intent")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="fraction of true intent")
    return _save(fig, path)


def plot_accuracy_vs_samples(
    curves: Mapping[str, Mapping[str, Sequence[float]]], path: str | Path, min_count: int = 1
) -> Path:
    """IP accuracy against the agent's observed-sample index, one line per model.

    ``curves[model]`` is :func:`mrtgn.eval.early.accuracy_by_observed_index` output; indices
    with fewer than ``min_count`` agents are not drawn (a tail of one long-lived agent is noise).
    """
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for name, c in curves.items():
        idx = np.asarray(c["index"])
        keep = np.asarray(c["count"]) >= min_count
        ax.plot(idx[keep], 100.0 * np.asarray(c["accuracy"])[keep], label=name, lw=1.3)
    ax.set_xlabel("observed samples since the agent was first seen")
    ax.set_ylabel("intent accuracy (%)")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Intent accuracy versus observed samples")
    return _save(fig, path)


def plot_cumulative_ecs(
    values: Mapping[str, Sequence[int | None]], path: str | Path, max_samples: int | None = None, label: str = "ECS"
) -> Path:
    """Cumulative number of agents with ECS < x (correct within the first x samples), x = 1 ..
    ``max_samples``, one step curve per model; the legend says how many never get there."""
    finite = [v for vs in values.values() for v in vs if v is not None]
    if max_samples is None:
        max_samples = max(20, (max(finite) + 1) if finite else 1)
    x = np.arange(1, max_samples + 1)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    total = 0
    for name, vs in values.items():
        arr = np.array([v for v in vs if v is not None], dtype=np.int64)
        counts = (arr[None, :] < x[:, None]).sum(axis=1)
        never = len(vs) - arr.size
        total = max(total, len(vs))
        ax.step(x, counts, where="post", label=f"{name} (never: {never})", lw=1.3)
    ax.axhline(total, color="grey", ls=":", lw=1)
    for k in (5, 10, 15, 20):
        if k <= max_samples:
            ax.axvline(k, color="grey", lw=0.5, alpha=0.5)
    ax.set_xlabel(f"samples observed (agents with {label} < x)")
    ax.set_ylabel("agents with a correct intent")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Cumulative {label}")
    return _save(fig, path)


def plot_ttss_heatmap(
    values: Mapping[str, Mapping[str, int | None]], path: str | Path, k: int = 3, max_agents: int = 40
) -> Path:
    """TTSS@k per agent (rows) and model (columns); grey cells = never stable.

    ``values[model][agent_label]``; rows are the union of agent labels in first-seen order,
    the first ``max_agents`` of them (the title says how many were left out).
    """
    agents: list[str] = []
    for per in values.values():
        agents.extend(a for a in per if a not in agents)
    shown = agents[:max_agents]
    models = list(values)
    grid = np.full((len(shown), len(models)), np.nan)
    for j, m in enumerate(models):
        for i, a in enumerate(shown):
            v = values[m].get(a)
            grid[i, j] = np.nan if v is None else v
    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(models), 1.0 + 0.28 * max(len(shown), 1)))
    cmap = plt.get_cmap("viridis_r").with_extremes(bad="lightgrey")
    vmax = np.nanmax(grid) if np.isfinite(grid).any() else 1.0
    im = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, aspect="auto", vmin=0, vmax=max(vmax, 1.0))
    text = np.vectorize(lambda v: "never" if math.isnan(v) else f"{int(v)}")(grid) if grid.size else grid
    _annotate(ax, grid, text, threshold=0.5 * vmax)
    ax.set_xticks(range(len(models)), models, rotation=30, ha="right")
    ax.set_yticks(range(len(shown)), shown, fontsize=7)
    title = f"TTSS@{k} per agent"
    if len(agents) > len(shown):
        title += f" (first {len(shown)} of {len(agents)} agents)"
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label=f"TTSS@{k} (samples)")
    return _save(fig, path)


def plot_role_usage(
    contingency: Sequence[Sequence[int]], role_names: Sequence[str], path: str | Path, title: str = "Role prototypes"
) -> Path:
    """Argmax prototype (rows) x true role (columns): colour = share of that role's agent-samples
    given to each prototype (columns sum to 1), text = that share in percent; roles never seen
    are left out."""
    table = np.asarray(contingency, dtype=np.float64)
    used = table.sum(axis=0) > 0
    if not used.any():
        used[:] = True
    table = table[:, used]
    names = [n for n, u in zip(role_names, used) if u]
    cols = table.sum(axis=0, keepdims=True)
    share = np.divide(table, cols, out=np.zeros_like(table), where=cols > 0)
    fig, ax = plt.subplots(figsize=(1.5 + 0.7 * len(names), 1.2 + 0.4 * table.shape[0]))
    im = ax.imshow(share, cmap="magma_r", vmin=0.0, vmax=1.0, aspect="auto")
    _annotate(ax, share, np.vectorize(lambda s: f"{100 * s:.0f}" if s > 0 else "")(share), threshold=0.5)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_yticks(range(table.shape[0]), [f"p{i}" for i in range(table.shape[0])])
    ax.set_xlabel("true role")
    ax.set_ylabel("argmax prototype")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label="share of the true role's agent-samples")
    return _save(fig, path)


def plot_validation_curves(
    curves: Mapping[str, tuple[Sequence[float], Sequence[float]]], path: str | Path, ylabel: str = "validation intent accuracy (%)"
) -> Path:
    """One line per model of a per-epoch validation metric: ``curves[model] = (epochs, values)``
    with values as fractions (drawn in percent). See :func:`mrtgn.eval.evaluate.validation_curve`
    for reading them from a run's ``metrics.csv``."""
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for name, (epochs, vals) in curves.items():
        ax.plot(np.asarray(epochs), 100.0 * np.asarray(vals, dtype=np.float64), label=name, lw=1.3)
    ax.set_xlabel("epoch")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Validation accuracy per epoch")
    return _save(fig, path)


def plot_ecs_vs_ttss(
    points: Mapping[str, Sequence[tuple[int | None, int | None]]], path: str | Path, k: int = 3, seed: int = 0
) -> Path:
    """ECS against TTSS@k per agent, one colour per configuration (the K sweep: ``points["K=8"]``).

    Lower-left is better. Points are jittered by up to +-0.25 samples (seeded, so the figure is
    reproducible) to show how many agents share a value; "never" is drawn on a separate line
    just past the largest value, with an "x" marker.
    """
    finite = [v for pts in points.values() for p in pts for v in p if v is not None]
    never_at = (max(finite) if finite else 0) + 3
    rng = np.random.default_rng(seed)
    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    for name, pts in points.items():
        if not pts:
            continue
        arr = np.array([[never_at if v is None else v for v in p] for p in pts], dtype=np.float64)
        never = np.array([p[0] is None or p[1] is None for p in pts])
        jit = rng.uniform(-0.25, 0.25, size=arr.shape)
        colour = ax.scatter(*(arr[~never] + jit[~never]).T, s=14, alpha=0.6, label=name).get_facecolor()
        if never.any():
            ax.scatter(*(arr[never] + jit[never]).T, s=20, marker="x", color=colour)
    ax.axvline(never_at - 1.5, color="grey", lw=0.5, ls=":")
    ax.axhline(never_at - 1.5, color="grey", lw=0.5, ls=":")
    ax.set_xlabel("ECS (samples)")
    ax.set_ylabel(f"TTSS@{k} (samples)")
    ax.set_title(f"ECS vs TTSS@{k} (x = never, drawn at {never_at})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_observed_scenario(trajectory_file: str | Path, observation_file: str | Path, out_png: str | Path) -> Path:
    """``plot-scenario --observation``: the truth of one trajectory file with what the sensor of
    ``observation_file`` observes of it drawn over it, the same draw as ``build-graphs
    --observation`` makes of that file."""
    from mrtgn.dataset.build import file_seed
    from mrtgn.dataset.observation import load_named_observation, observe
    from mrtgn.sim.plots import plot_scenario, read_scenario_table

    named = load_named_observation(observation_file)
    df, _ = read_scenario_table(trajectory_file)
    observed = observe(df, named.spec, file_seed(Path(trajectory_file)))
    return plot_scenario(trajectory_file, out_png, overlay=observed, overlay_label=f"observed ({named.name})")
