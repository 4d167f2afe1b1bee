"""The ``mrtgn`` command line: thin typer commands, one library call each.

Library errors (:class:`mrtgn.errors.MrtgnError`) become one line on stderr and exit code 2;
progress bars are drawn here with rich, fed through :class:`mrtgn.progress.Progress`.
"""

from __future__ import annotations

import contextlib
import functools
import sys
from pathlib import Path
from typing import Annotated, Any, Callable, Iterator, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress as RichProgress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from mrtgn import __version__
from mrtgn.errors import MrtgnError

app = typer.Typer(
    name="mrtgn",
    help="Team-level intent prediction: simulate phased air-combat missions, build temporal "
    "interaction graphs, train MR-TGN and baselines, evaluate accuracy and earliness.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console(stderr=True)


class RichBar:
    """:class:`mrtgn.progress.Progress` drawn as a rich progress bar on stderr.

    The display starts with the first ``start`` call, i.e. after the library has validated its
    input, so a bad input prints its one error line and nothing else.
    """

    def __init__(self, bar: RichProgress):
        self._bar = bar
        self._task: Any = None

    def start(self, total: int, description: str) -> None:
        if not self._bar.live.is_started:
            self._bar.start()
        if self._task is not None:
            self._bar.update(self._task, visible=False)
        self._task = self._bar.add_task(description, total=total, info="")

    def advance(self, n: int = 1, **info: Any) -> None:
        text = "  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in info.items())
        self._bar.update(self._task, advance=n, info=text)

    def log(self, message: str) -> None:
        self._bar.console.print(message)

    def child(self) -> "RichBar":
        """A second bar on the same display (e.g. the current job under a study's bar)."""
        return RichBar(self._bar)


@contextlib.contextmanager
def progress_bar() -> Iterator[RichBar]:
    """A lazily started rich progress display, stopped on exit."""
    bar = RichProgress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[info]}"),
        console=console,
    )
    try:
        yield RichBar(bar)
    finally:
        if bar.live.is_started:
            bar.stop()


def cli_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn project errors into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except MrtgnError as err:
            # escaped: a message may hold brackets (`pip install -e '.[ray]'`) that are not markup
            console.print(f"[red]error:[/red] {escape(str(err))}", highlight=False, soft_wrap=True)
            raise typer.Exit(code=2) from None

    return wrapper


ExecutorOption = Annotated[str, typer.Option("--executor", help="Where tasks run: local (this machine) or ray (a Ray cluster; pip install -e '.\\[ray]').")]
AddressOption = Annotated[Optional[str], typer.Option("--address", help="Ray cluster HOST:PORT (what `ray start --head` prints), or auto (the one `ray start` runs here); default: $RAY_ADDRESS, else a private Ray for this command.")]
WorkersOption = Annotated[Optional[int], typer.Option("--workers", help="Local: processes running tasks at once (default 1). Ray: tasks in flight (default: the cluster's CPUs).")]


def _executor(kind: str, address: Optional[str], workers: Optional[int]) -> Any:
    from mrtgn.executor import ExecutorConfig

    return ExecutorConfig(kind, address=address, workers=workers)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"mrtgn {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        Optional[bool],
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """mrtgn: team-level intent prediction in multi-agent systems."""


# --- sim stage: simulate, plot-scenario, export-acmi -------------------------------------------


@app.command()
@cli_errors
def simulate(
    spec: Annotated[Path, typer.Argument(help="A dataset recipe (\\[recipe]) or an explicit scenario (\\[scenario]) TOML.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder: one parquet per scenario, events, manifest.json.")],
    count: Annotated[Optional[int], typer.Option("--count", help="Draw the recipe's first N scenarios, any N (past the recipe's count: more from the same distribution; scenario i is the same for every N). Default: the recipe's count.")] = None,
    seed: Annotated[Optional[int], typer.Option("--seed", help="Replace the recipe's (or scenario's) seed.")] = None,
    workers: WorkersOption = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
) -> None:
    """Fly the scenarios of SPEC on JSBSim and record them (resumes an interrupted run)."""
    from mrtgn.sim.batch import simulate as run_simulate

    with progress_bar() as bar:
        summary = run_simulate(spec, out, count=count, seed=seed, executor=_executor(executor, address, workers),
                               progress=bar)
    typer.echo(summary.line())


@app.command("plot-scenario")
@cli_errors
def plot_scenario(
    file: Annotated[Path, typer.Argument(help="A trajectory parquet written by `mrtgn simulate`.")],
    out: Annotated[Path, typer.Option("--out", help="PNG to write.")],
    observation: Annotated[Optional[Path], typer.Option("--observation", help="Observation spec (TOML): draw what that sensor observes of each aircraft over the truth (dashed, a dot per row), the draw build-graphs --observation makes.")] = None,
) -> None:
    """Top view and altitude over time of one scenario, coloured by team, phase changes marked."""
    if observation is not None:
        from mrtgn.eval.plots import plot_observed_scenario

        typer.echo(str(plot_observed_scenario(file, observation, out)))
        return
    from mrtgn.sim.plots import plot_scenario as run_plot

    typer.echo(str(run_plot(file, out)))


@app.command("export-acmi")
@cli_errors
def export_acmi(
    file: Annotated[Path, typer.Argument(help="A trajectory parquet written by `mrtgn simulate`.")],
    out: Annotated[Path, typer.Option("--out", help="Tacview .acmi text file to write.")],
    predictions: Annotated[Optional[Path], typer.Option(
        "--predictions", metavar="RUN_DIR_OR_PREDICTIONS",
        help="Add a model's predicted team (colour) and intent (in the name; WRONG where wrong) per aircraft and "
             "sample: a predictions.parquet, an evaluation folder, or a run folder (its eval/<--eval>/).")] = None,
    eval_name: Annotated[str, typer.Option(
        "--eval", help="With a run folder: which evaluation, eval/<split>-<observe>[-<decoder>].")] = "test-full",
) -> None:
    """Export one scenario to Tacview ACMI 2.2 text (teams as coalitions, roles in names).

    With --predictions (a run folder: its eval/test-full/predictions.parquet, or eval/<--eval>/; an
    evaluation folder; or the file itself) each aircraft's colour is its predicted team and its name
    carries the predicted intent and probability, WRONG where team or intent is wrong; custom
    properties PredTeam, PredIntent, PredProb, PredCorrect. Without it the export is unchanged."""
    if predictions is None:
        from mrtgn.sim.acmi import export_acmi as run_export

        n = run_export(file, out)
        typer.echo(f"{out}: {n} aircraft")
        return
    from mrtgn.eval.replay_acmi import export_acmi_predictions

    res = export_acmi_predictions(file, out, predictions, eval_name=eval_name)
    typer.echo(f"{out}: {res.aircraft} aircraft, predictions from {res.predictions} "
               f"({res.wrong_samples} wrong agent-samples)")


# --- dataset stage: build-graphs ---------------------------------------------------------------


@app.command("build-graphs")
@cli_errors
def build_graphs_command(
    raw_dir: Annotated[Path, typer.Argument(help="Folder of raw trajectories (mrtgn parquet or published CSVs).")],
    out: Annotated[Path, typer.Option("--out", help="Graph folder to write; run again to update it (unchanged sources are skipped).")],
    source_format: Annotated[str, typer.Option("--format", help="Raw format: mrtgn (simulator parquet) or htid (published CSVs).")] = "mrtgn",
    workers: WorkersOption = None,
    split_seed: Annotated[int, typer.Option("--split-seed", help="Seed of the 70/15/15 scenario-level split.")] = 0,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
    observation: Annotated[Optional[Path], typer.Option("--observation", help="Observation spec (TOML): build what that sensor sees of the truth; labels stay the truth (scenarios/README.md).")] = None,
    split_by: Annotated[str, typer.Option("--split-by", help="Split method: random (seeded shuffle) or mission (stratified on each mission's teams).")] = "random",
) -> None:
    """Build fully connected temporal interaction graphs and the scenario splits."""
    from mrtgn.dataset.build import BuildConfig, build_graphs
    from mrtgn.dataset.observation import load_named_observation
    from mrtgn.dataset.splits import SplitConfig

    observed = None if observation is None else load_named_observation(observation)
    config = BuildConfig(source_format=source_format, splits=SplitConfig(seed=split_seed, by=split_by),
                         observation=observed)
    with progress_bar() as bar:
        report = build_graphs(raw_dir, out, config, progress=bar, executor=_executor(executor, address, workers))
    typer.echo(f"{report.scenarios} scenario(s), {report.edges} directed edges: {len(report.built)} built, "
               f"{len(report.skipped)} unchanged, {report.seconds:.1f} s -> {out}")


# --- model stage: train --------------------------------------------------------------------------


@app.command("train")
@cli_errors
def train_command(
    graph_dir: Annotated[Path, typer.Argument(help="Graph folder written by build-graphs.")],
    model: Annotated[str, typer.Option("--model", help="mr-tgn, tgn, gat, attn-lstm, gnn-bilstm, stgcn or dysat.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder to create (or continue with --resume).")],
    config: Annotated[Optional[Path], typer.Option("--config", help="TOML file with \\[model] and \\[train] tables.")] = None,
    epochs: Annotated[Optional[int], typer.Option("--epochs", help="Override \\[train] epochs (paper: 100).")] = None,
    seed: Annotated[Optional[int], typer.Option("--seed", help="Override \\[train] seed.")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue a killed run from checkpoints/last.pt.")] = False,
    device: Annotated[Optional[str], typer.Option("--device", help="Override \\[train] device: cpu (bit-reproducible) or cuda.")] = None,
    k: Annotated[Optional[int], typer.Option("--k", help="Number of global role prototypes K (paper: 8).")] = None,
    no_role_memory: Annotated[bool, typer.Option("--no-role-memory", help="Ablation: MR-TGN without global role memory.")] = False,
    no_node_memory: Annotated[bool, typer.Option("--no-node-memory", help="Ablation: without TGN node memory.")] = False,
    no_attention: Annotated[bool, typer.Option("--no-attention", help="Ablation: mean aggregation instead of attention.")] = False,
    no_team_head: Annotated[bool, typer.Option("--no-team-head", help="Ablation: without the team-assignment head.")] = False,
) -> None:
    """Train a model on a graph folder: best/last checkpoints, metrics.csv and a log in the run folder."""
    from mrtgn.model.options import TrainOptions, train_from_options

    flags = {"no_role_memory": no_role_memory, "no_node_memory": no_node_memory,
             "no_attention": no_attention, "no_team_head": no_team_head}
    options = TrainOptions(graph_dir, model, out, config_file=config, epochs=epochs, seed=seed, resume=resume, device=device,
                           num_prototypes=k, ablations=frozenset(name for name, on in flags.items() if on))
    with progress_bar() as bar:
        result = train_from_options(options, progress=bar)
    typer.echo(f"{result.epochs_run} epoch(s) run; best epoch {result.best_epoch} "
               f"({result.best_metric} {result.best_value:.4f}) -> {result.run_dir}")


# --- eval stage: evaluate, plot-predictions, experiment --------------------------------------------------------------

# evaluate


@app.command("evaluate")
@cli_errors
def evaluate_command(
    run_dirs: Annotated[list[Path], typer.Argument(metavar="RUN_DIR...", help="Run folder(s) written by train; several are compared.")],
    data: Annotated[Path, typer.Option("--data", help="Graph folder written by build-graphs.")],
    split: Annotated[str, typer.Option("--split", help="Scenarios to score: train, val, test or all.")] = "test",
    observe: Annotated[str, typer.Option("--observe", help="Observation protocol: full or from-phase-2.")] = "full",
    out: Annotated[Optional[Path], typer.Option("--out", help="Output folder (default RUN_DIR/eval/<split>-<observe>[-<decoder>]/).")] = None,
    team_decoder: Annotated[Optional[str], typer.Option("--team-decoder", help="Replace the runs' team decoder: components or average-linkage.")] = None,
    device: Annotated[str, typer.Option("--device", help="Where the models predict: cpu (the reference) or cuda.")] = "cpu",
    threads: Annotated[int, typer.Option(
        "--threads", help="torch threads while predicting (0: torch's default, one per core); use 1 when "
                          "running several evaluations at once.")] = 0,
) -> None:
    """Score runs: TA/IP accuracy overall and by phase, ECS / TTSS@3, roles; writes metrics.json,
    predictions.parquet, plots and summary.md (plus one comparison table for several runs)."""
    from mrtgn.eval.compare import evaluate_runs

    with progress_bar() as bar:
        result = evaluate_runs(run_dirs, data, split=split, observe=observe, out_dir=out, progress=bar,
                               team_decoder=team_decoder, device=device, threads=threads)
    typer.echo(result.table, nl=False)
    for folder in result.out_dirs:
        typer.echo(f"results: {folder}")
    if result.comparison_dir is not None:
        typer.echo(f"comparison: {result.comparison_dir}")


# plot-predictions


@app.command("plot-predictions")
@cli_errors
def plot_predictions_command(
    scenario_id: Annotated[str, typer.Argument(metavar="SCENARIO_ID", help="A scenario of the graph folder, e.g. default_007.")],
    run: Annotated[Path, typer.Option(
        "--run", metavar="RUN_DIR_OR_PREDICTIONS",
        help="A run folder (reads RUN_DIR/eval/<--eval>/predictions.parquet), an evaluation folder, or a "
             "predictions.parquet written by `mrtgn evaluate`: no model is loaded.")],
    data: Annotated[Path, typer.Option("--data", help="The graph folder the predictions were evaluated on.")],
    out: Annotated[Path, typer.Option("--out", help=".gif or .mp4 (animation; .mp4 needs ffmpeg) or .png (snapshot grid).")],
    eval_name: Annotated[str, typer.Option(
        "--eval", help="With a run folder: which evaluation, eval/<split>-<observe>[-<decoder>].")] = "test-full",
    raw: Annotated[Optional[Path], typer.Option(
        "--raw", help="The raw folder of `mrtgn simulate`: phase changes and engagements from its events table, "
                      "targets from its metadata (without it: phase changes from the labels only).")] = None,
    fps: Annotated[float, typer.Option("--fps", help="Animation frames per second of scenario time.")] = 2.0,
    playback_fps: Annotated[float, typer.Option("--playback-fps", help="Frames per second the animation plays at.")] = 10.0,
    snapshots: Annotated[int, typer.Option("--snapshots", help="Snapshots in a .png grid, evenly spread over the scenario.")] = 4,
    dpi: Annotated[Optional[int], typer.Option("--dpi", help="Resolution (default: 64 gif, 100 mp4 / png).")] = None,
) -> None:
    """Replay one scenario with a model's predictions: top view coloured by predicted team (shape =
    true team), predicted intent labels, wrong predictions ringed, events, altitude strip, and a
    per-aircraft timeline of predicted vs true intent with ECS / TTSS@3 marked.

    Reads only predictions.parquet (no model): --run is a run folder (its
    eval/test-full/predictions.parquet, or eval/<--eval>/), an evaluation folder or the file
    itself. The predictions must be of this graph folder's scenario (checked row by row)."""
    from mrtgn.eval.replay_plot import plot_predictions

    with progress_bar() as bar:
        res = plot_predictions(scenario_id, run, data, out, eval_name=eval_name, raw_dir=raw, fps=fps,
                               playback_fps=playback_fps, snapshots=snapshots, dpi=dpi, progress=bar)
    typer.echo(f"{res.path}: {len(res.frames)} {'frames' if res.kind == 'animation' else 'snapshots'}, "
               f"predictions from {res.predictions}")


# predict


@app.command("predict")
def predict_command(
    inputs: Annotated[list[Path], typer.Argument(metavar="INPUT...", help="Track files: mrtgn parquet, Tacview .acmi / .zip.acmi, CSV tracks, or the published CSVs.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder: predictions.parquet, summary.md, predict.json.")],
    run: Annotated[Optional[Path], typer.Option("--run", metavar="RUN_DIR", help="A run folder written by train (default: the bundled model, models/mr-tgn-default).")] = None,
    source_format: Annotated[str, typer.Option("--format", help="auto (by suffix; CSVs with Team_id / Intent_id columns are htid), mrtgn, acmi, csv or htid.")] = "auto",
    units: Annotated[str, typer.Option("--units", help="CSV positions and altitude: m or ft.")] = "m",
    speed_units: Annotated[str, typer.Option("--speed-units", help="CSV vx, vy, vz: mps or kt.")] = "mps",
    origin: Annotated[Optional[str], typer.Option("--origin", metavar="LAT,LON", help="Origin of a lat/lon CSV in degrees (default: its first row).")] = None,
    acmi: Annotated[bool, typer.Option("--acmi", help="Also write each source as ACMI: colour = predicted team, intent in the name.")] = False,
    plot: Annotated[bool, typer.Option("--plot", help="Also draw each source's replay (PNG snapshots, no truth).")] = False,
    strict: Annotated[bool, typer.Option("--strict", help="An input outside the model's training range is an error (exit 3, nothing written).")] = False,
) -> None:
    """Predict teams and intents of tracks the tool did not simulate: one row per source, sample
    and aircraft in predictions.parquet (stable team labels), a summary, and warnings where an
    input lies outside what the model was trained on."""
    from mrtgn.eval.predict import OutOfRange, ReadOptions, parse_origin, predict

    try:
        options = ReadOptions(units=units, speed_units=speed_units, origin=parse_origin(origin))
        with progress_bar() as bar:
            result = predict(inputs, out, run_dir=run, fmt=source_format, options=options, acmi=acmi, plot=plot,
                             strict=strict, progress=bar)
    except OutOfRange as err:
        for line in err.warnings:
            console.print(escape(line), highlight=False, soft_wrap=True)
        console.print(f"[red]error:[/red] {escape(str(err))}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=3) from None
    except MrtgnError as err:
        console.print(f"[red]error:[/red] {escape(str(err))}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=2) from None
    for line in result.warnings:
        console.print(escape(line), highlight=False, soft_wrap=True)
    typer.echo(f"{len(result.sources)} source(s), {result.rows} rows -> {result.out}")


# experiment


@app.command("experiment")
@cli_errors
def experiment_command(
    spec: Annotated[Path, typer.Argument(help="Experiment spec (TOML), e.g. scenarios/experiments/small.toml.")],
    out: Annotated[Path, typer.Option("--out", help="Study folder; run again into the same folder to resume.")],
    epochs: Annotated[Optional[int], typer.Option("--epochs", help="Replace the spec's train.epochs (e.g. a short CPU run).")] = None,
    device: Annotated[Optional[str], typer.Option("--device", help="Replace the spec's train.device (cpu, cuda).")] = None,
    graphs: Annotated[Optional[Path], typer.Option("--graphs", help="Use this graph folder instead of the spec's data table.")] = None,
    workers: WorkersOption = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
) -> None:
    """Run a whole study: train every model, ablation and K over the seeds, evaluate each run under
    every protocol, write results.csv and REPORT.md. Finished jobs are never redone."""
    import shlex

    from mrtgn.study import run_experiment

    command = " ".join(["mrtgn experiment", shlex.quote(str(spec)), "--out", shlex.quote(str(out)),
                        *([] if epochs is None else ["--epochs", str(epochs)]),
                        *([] if device is None else ["--device", shlex.quote(device)]),
                        *([] if graphs is None else ["--graphs", shlex.quote(str(graphs))]),
                        *([] if workers in (None, 1) else ["--workers", str(workers)]),
                        *([] if executor == "local" else ["--executor", shlex.quote(executor)]),
                        *([] if address is None else ["--address", shlex.quote(address)])])
    with progress_bar() as bar:
        result = run_experiment(spec, out, epochs=epochs, device=device, graphs=graphs,
                                executor=_executor(executor, address, workers), command=command, progress=bar,
                                job_progress=bar.child())
    typer.echo(f"{len(result.ran)} job(s) run, {len(result.skipped)} already done")
    typer.echo(f"report: {result.report}")
    typer.echo(f"results: {result.results_csv}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
