"""Running a study: the job kinds, scheduling over an executor, the study lock and resuming.

:func:`run_study` runs a plan's jobs in order, each as soon as the jobs it depends on are done.
A job counts as done only when its outputs are all written *and* the journal records it with
the same hash; a killed study re-run into the same folder skips finished jobs, continues an
interrupted training from its last checkpoint and restarts other unfinished jobs from a clean
folder. An executor (:mod:`mrtgn.executor`: this process, ``workers`` local processes, or a Ray
cluster) runs the trainings and evaluations, one task each with its resource request (a
training on ``cuda`` asks for a GPU); the data jobs run in the study's process and spread their
scenarios over the same executor. Only the study's process writes the journal and the job
folders, and each job's result does not depend on the schedule. Layout of a study folder:
``scenarios/experiments/README.md``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from mrtgn.errors import MrtgnError
from mrtgn.eval.evaluate import evaluate_run
from mrtgn.executor import (Executor, ExecutorConfig, FolderRef, OutputRef, Resources, Task, open_executor)
from mrtgn.io import atomic_write_json
from mrtgn.progress import NullProgress, Progress
from mrtgn.study.journal import Journal
from mrtgn.study.plan import GRAPH_FOLDER_FILES, Job, StudyPlan, plan_study
from mrtgn.study.results import write_study_report
from mrtgn.study.spec import ExperimentSpec, load_spec, model_config_class, train_config_class

_model_config_class = model_config_class
_train_config_class = train_config_class


# ----------------------------------------------------------------------------------------------
# job kinds: each calls one library function of another stage and names the files that prove
# it finished (relative to the job's folder)


@dataclass
class JobContext:
    """What a job's ``run`` sees. ``out``, ``graphs`` and ``inputs`` are local folders: the
    study's own where the job runs on the driver's disk, copies where an executor ran it on
    another machine (:mod:`mrtgn.executor`)."""

    plan: StudyPlan
    progress: Progress  # the job's own progress (the study's bar reports over jobs)
    resume: bool  # continue the partial output in the job's folder (see JobKind.can_continue)
    out: Path  # the job's folder
    graphs: Path | None = None  # the study's graph folder (None for the data jobs)
    inputs: Path | None = None  # the folder of the job it depends on first (evaluate: the run)
    executor: "Executor | ExecutorConfig | None" = None  # where a data job runs its own tasks

    def folder(self, job: Job) -> Path:
        return self.out

    def graph_dir(self) -> Path:
        if self.graphs is None:
            raise MrtgnError("this job has no graph folder")
        return self.graphs


@dataclass(frozen=True)
class JobKind:
    """How to run one kind of job.

    ``run`` calls one library function of another stage and returns the files (relative to the
    job's folder) that prove it finished. ``can_continue(job, folder)`` says whether partial
    output left in the folder by an interrupted run of the same resume key can be continued
    (else the folder is cleared first); ``resume_params`` drops the parameters that continuing
    may change (a training may be continued to more epochs). ``on_driver`` kinds (the data
    jobs) run in the study's process and spread their own tasks over the study's executor; the
    others are one task each, with ``resources(job)``, reading the files ``reads`` of the folder
    of the job they depend on first.
    """

    run: Callable[[Job, JobContext], Sequence[str]]
    can_continue: Callable[[Job, Path], bool] = lambda job, folder: False
    resume_params: Callable[[Mapping[str, Any]], Mapping[str, Any]] = lambda params: params
    on_driver: bool = False
    resources: Callable[[Job], Resources] = lambda job: Resources(cpus=1)
    reads: tuple[str, ...] = ()
    reads_if_present: tuple[str, ...] = ()
    """Files of that folder sent along when they exist (a run's ``calibration.json``)."""


def _kind_simulate(job: Job, ctx: JobContext) -> Sequence[str]:
    from mrtgn.sim.batch import simulate

    p = job.params
    simulate(Path(p["recipe"]), ctx.folder(job), count=p["count"], seed=p["seed"], executor=ctx.executor,
             progress=ctx.progress)
    return ("manifest.json",)


def _kind_build_graphs(job: Job, ctx: JobContext) -> Sequence[str]:
    from mrtgn.dataset.build import BuildConfig, build_graphs
    from mrtgn.dataset.splits import SplitConfig

    p = job.params
    assert ctx.inputs is not None  # the simulated raw folder
    splits = SplitConfig(**({} if p["split_seed"] is None else {"seed": p["split_seed"]}),
                         **({"by": p["split_by"]} if "split_by" in p else {}))
    observation = _observation(p["observation"]) if "observation" in p else None  # absent: perfect states
    build_graphs(ctx.inputs, ctx.folder(job), BuildConfig(splits=splits, observation=observation),
                 progress=ctx.progress, executor=ctx.executor)
    return GRAPH_FOLDER_FILES


def _observation(record: Mapping[str, Any]) -> Any:
    """The observation spec a build job's parameters record (:meth:`NamedObservation.record`)."""
    from mrtgn.dataset.observation import NamedObservation, spec_class

    fields = dict(record["spec"])
    return NamedObservation(record["name"], spec_class(fields["level"])(**fields))


def _kind_train(job: Job, ctx: JobContext) -> Sequence[str]:
    from mrtgn.model.train import train

    p = job.params
    model_config = _model_config_class()(**p["model_config"])
    train_config = _train_config_class()(**p["train_config"])
    train(ctx.graph_dir(), ctx.folder(job), model_name=p["model"], model_config=model_config,
          train_config=train_config, resume=ctx.resume, progress=ctx.progress)
    outputs = ("config.toml", "run.json", "metrics.csv", "checkpoints/best.pt", "checkpoints/last.pt")
    return outputs + tuple(name for name in RUN_FILES_IF_PRESENT if (ctx.folder(job) / name).is_file())


def _train_resources(job: Job) -> Resources:
    """A training's request: its torch threads as CPUs, and one GPU when it trains on CUDA."""
    config = job.params["train_config"]
    on_gpu = str(config["device"]).split(":")[0] == "cuda"
    return Resources(cpus=max(1, int(config["num_threads"])), gpus=1.0 if on_gpu else 0.0)


def _kind_evaluate(job: Job, ctx: JobContext) -> Sequence[str]:
    p = job.params
    assert ctx.inputs is not None  # the run folder
    evaluate_run(ctx.inputs, ctx.graph_dir(), split=p["split"], observe=p["observe"], out_dir=ctx.folder(job),
                 progress=ctx.progress, plots=ctx.plan.spec.output.plots)
    return ("metrics.json",)


RUN_FILES = ("config.toml", "run.json", "normalization.json", "checkpoints/best.pt")
"""What an evaluation reads of its run folder (``load_run`` with the best checkpoint)."""
RUN_FILES_IF_PRESENT = ("calibration.json", "input_profile.json")
"""Run files an evaluation reads where the training wrote them (the team threshold calibrated on
validation; the input profile its warnings check against)."""


def _always(job: Job, folder: Path) -> bool:
    return True  # simulate / build-graphs skip what their manifest lists as done


def _train_can_continue(job: Job, folder: Path) -> bool:
    """A run folder whose metadata was written and that has not trained past the epochs asked
    for (``train(resume=True)`` continues from ``checkpoints/last.pt``)."""
    from mrtgn.model.runfolder import read_metrics_csv

    if not ((folder / "run.json").is_file() and (folder / "config.toml").is_file()):
        return False
    done = len(read_metrics_csv(folder / "metrics.csv")) if (folder / "metrics.csv").is_file() else 0
    return done <= job.params["train_config"]["epochs"]


def _train_resume_params(params: Mapping[str, Any]) -> Mapping[str, Any]:
    train_config = {k: v for k, v in params["train_config"].items() if k != "epochs"}
    return {**params, "train_config": train_config}


JOB_KINDS: dict[str, JobKind] = {
    "simulate": JobKind(_kind_simulate, can_continue=_always, on_driver=True),
    "build-graphs": JobKind(_kind_build_graphs, can_continue=_always, on_driver=True),
    "train": JobKind(_kind_train, can_continue=_train_can_continue, resume_params=_train_resume_params,
                     resources=_train_resources),
    "evaluate": JobKind(_kind_evaluate, reads=RUN_FILES, reads_if_present=RUN_FILES_IF_PRESENT),
}
"""Job kinds by name; an evaluation always restarts from an empty folder (it is short)."""


# ----------------------------------------------------------------------------------------------
# running


@dataclass(frozen=True)
class StudyResult:
    study_dir: Path
    report: Path
    results_csv: Path
    ran: tuple[str, ...]  # job ids run by this call
    skipped: tuple[str, ...]  # job ids already done


LOCK = ".lock"


@contextlib.contextmanager
def study_lock(study_dir: Path) -> Iterator[None]:
    """One ``mrtgn experiment`` per study folder at a time: ``DIR/.lock`` holds the owner's pid.
    A lock left by a killed run (its pid no longer alive) is taken over, so resuming just works."""
    path = study_dir / LOCK
    for _attempt in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            break
        except FileExistsError:
            try:
                pid = int(path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid > 0 and _alive(pid):
                raise MrtgnError(f"another experiment (pid {pid}) is running in this folder", path=study_dir) from None
            path.unlink(missing_ok=True)  # stale: its owner was killed
    else:
        raise MrtgnError("cannot take the study lock", path=path)
    try:
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        yield
    finally:
        path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _clear(folder: Path, study_dir: Path) -> None:
    """Remove a job folder's stale partial output (only ever inside the study folder)."""
    folder = folder.resolve()
    if study_dir.resolve() not in folder.parents:
        raise MrtgnError("refusing to clear a folder outside the study", path=folder)
    if folder.exists():
        shutil.rmtree(folder)


def run_study(spec: ExperimentSpec, study_dir: str | Path, *, workers: int = 1, command: str = "",
              progress: Progress = NullProgress(), job_progress: Progress = NullProgress(),
              executor: ExecutorConfig | Executor | None = None) -> StudyResult:
    """Run (or resume) every job of ``spec`` into ``study_dir``, then write results and report.

    ``progress`` gets one step per job; ``job_progress`` is handed to each job's library call
    when jobs run in this process (one local worker) and to the data jobs. Jobs already finished
    with the same parameters (journal + outputs) are skipped. ``executor`` (default: ``workers``
    local processes) runs the trainings and evaluations, each as soon as the jobs it depends on
    are done, as many at once as it has slots; every job's result is the same as in a sequential
    run (jobs are independent and seeded; set ``[train] num_threads`` so they share the cores).
    A job that raises is recorded ``failed`` with its reason in the journal; the jobs already
    running are finished and recorded, then the error is raised. A re-run retries it.
    """
    if executor is None:
        if workers < 1:
            raise MrtgnError(f"must be >= 1, got {workers}", field="workers")
        executor = ExecutorConfig("local", workers=workers)
    plan = plan_study(spec)  # validates the data before anything is written
    study_dir = Path(study_dir).resolve()
    with open_executor(executor) as ex:  # an unreachable cluster fails here, before any write
        study_dir.mkdir(parents=True, exist_ok=True)
        with study_lock(study_dir):
            return _run_study(plan, study_dir, ex, command, progress, job_progress)


def _run_study(plan: StudyPlan, study_dir: Path, executor: Executor, command: str, progress: Progress,
               job_progress: Progress) -> StudyResult:
    spec = plan.spec
    _write_study_files(plan, study_dir)
    journal = Journal(study_dir)
    progress.start(len(plan.jobs), f"study {spec.name}")
    skipped = [job.job_id for job in plan.jobs if journal.is_done(job)]
    if skipped:
        progress.advance(len(skipped), status=f"{len(skipped)} done earlier")
    pending = [job for job in plan.jobs if job.job_id not in skipped]
    ran = _run_jobs(plan, study_dir, journal, pending, progress, job_progress, executor)
    report, results_csv = write_study_report(plan, study_dir, command=command)
    return StudyResult(study_dir, report, results_csv, tuple(ran), tuple(skipped))


def _prepare(job: Job, study_dir: Path, journal: Journal, progress: Progress) -> bool:
    """Clear a job's stale folder unless its kind can continue it; record it started.
    Returns whether the job continues partial output."""
    kind = JOB_KINDS[job.kind]
    folder = study_dir / job.folder
    resume = journal.may_continue(job) and folder.is_dir() and kind.can_continue(job, folder)
    if not resume:
        _clear(folder, study_dir)
    journal.mark_started(job)
    progress.log(f"{'continuing' if resume else 'running'} {job.job_id}")
    return resume


def _finish(job: Job, outputs: Sequence[str], wall_s: float, study_dir: Path, journal: Journal,
            progress: Progress) -> None:
    missing = [name for name in outputs if not (study_dir / job.folder / name).is_file()]
    if missing:
        raise MrtgnError(f"job {job.job_id} finished without writing {', '.join(missing)}", path=study_dir / job.folder)
    journal.mark_done(job, outputs, wall_s)
    progress.advance(1, job=job.job_id, status="done")


def _run_job_task(job: Job, plan: StudyPlan, resume: bool, out: OutputRef, graphs: FolderRef,
                  inputs: FolderRef | None, threads: int | None, progress: Progress) -> tuple[list[str], float]:
    """One training or evaluation, as an executor task (in this process, a local worker or on
    a Ray node)."""
    from mrtgn.model.device import torch_threads

    t0 = time.perf_counter()
    ctx = JobContext(plan, progress, resume, out=out.path(), graphs=graphs.path(),
                     inputs=inputs.path() if inputs is not None else None)
    with torch_threads(threads or 0):
        outputs = JOB_KINDS[job.kind].run(job, ctx)
    return list(outputs), time.perf_counter() - t0


def _run_jobs(plan: StudyPlan, study_dir: Path, journal: Journal, pending: Sequence[Job], progress: Progress,
              job_progress: Progress, executor: Executor) -> list[str]:
    """Every pending job, in plan order as its dependencies finish, up to ``executor.slots`` at
    once. Data jobs run here (their scenarios are the executor's tasks); the others are one
    task each. Only this process writes the journal. A failing job is recorded failed and stops
    new submissions; the jobs already running are finished and recorded, then the error is
    raised."""
    done = {job.job_id for job in plan.jobs if journal.is_done(job)}
    waiting = list(pending)
    running: dict[Task, Job] = {}
    ran: list[str] = []
    error: BaseException | None = None
    graphs: dict[Path, FolderRef] = {}  # each graph folder, sent once its data jobs are done

    def record(job: Job, outcome: Callable[[], tuple[Sequence[str], float]]) -> None:
        nonlocal error
        try:
            outputs, wall_s = outcome()
            _finish(job, outputs, wall_s, study_dir, journal, progress)
        except Exception as err:  # noqa: BLE001 - re-raised once the running jobs end
            journal.mark_failed(job, _reason(err))
            progress.log(f"failed {job.job_id}: {_reason(err)}")
            error = error or err
            return
        done.add(job.job_id)
        ran.append(job.job_id)

    try:
        while (waiting and error is None) or running:
            while error is None and len(running) < executor.slots:
                ready = next((j for j in waiting if all(d in done for d in j.depends)), None)
                if ready is None:
                    break
                waiting.remove(ready)
                resume = _prepare(ready, study_dir, journal, progress)
                kind = JOB_KINDS[ready.kind]
                if kind.on_driver:
                    record(ready, functools.partial(_run_on_driver, ready, plan, study_dir, resume, job_progress,
                                                    executor))
                    continue
                where = plan.graphs_for(ready)  # the study's graphs, or an extra evaluation set's
                if where not in graphs:
                    graphs[where] = executor.send(_graph_dir(plan, study_dir, where), cache=True)
                running[_submit(ready, kind, plan, study_dir, resume, graphs[where], executor, job_progress)] = ready
            if not running:
                if waiting and error is None:
                    raise MrtgnError(f"jobs wait on unfinished dependencies: {', '.join(j.job_id for j in waiting)}")
                break
            for task in executor.wait(list(running)):
                record(running.pop(task), task.result)
    finally:
        if running:
            executor.cancel(list(running))
    if error is not None:
        raise error
    return ran


def _reason(err: BaseException) -> str:
    return str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__


def _graph_dir(plan: StudyPlan, study_dir: Path, where: Path | None = None) -> Path:
    where = plan.graph_dir if where is None else where
    return where if where.is_absolute() else study_dir / where


def _run_on_driver(job: Job, plan: StudyPlan, study_dir: Path, resume: bool, progress: Progress,
                   executor: Executor) -> tuple[Sequence[str], float]:
    """A data job in this process; its scenarios run on the study's executor (locally: the
    spec's ``[data] workers`` processes)."""
    t0 = time.perf_counter()
    inputs = study_dir / plan.job(job.depends[0]).folder if job.depends else None
    ctx = JobContext(plan, progress, resume, out=study_dir / job.folder, inputs=inputs,
                     executor=executor.sized(plan.spec.data.workers))
    outputs = JOB_KINDS[job.kind].run(job, ctx)
    return outputs, time.perf_counter() - t0


def _submit(job: Job, kind: JobKind, plan: StudyPlan, study_dir: Path, resume: bool, graphs: FolderRef,
            executor: Executor, job_progress: Progress) -> Task:
    resources = kind.resources(job)
    out = executor.receive(study_dir / job.folder, keep=resume)
    inputs = None
    if kind.reads:
        source = study_dir / plan.job(job.depends[0]).folder
        reads = [*kind.reads, *(name for name in kind.reads_if_present if (source / name).is_file())]
        inputs = executor.send(source, reads)
    progress = job_progress if executor.in_process else NullProgress()  # bars live in this process
    return executor.submit(_run_job_task, job, plan, resume, out, graphs, inputs, executor.threads(resources),
                           progress, resources=resources)


def run_experiment(spec_path: str | Path, out_dir: str | Path, *, epochs: int | None = None,
                   device: str | None = None, graphs: str | Path | None = None, workers: int = 1,
                   executor: ExecutorConfig | None = None, command: str = "", progress: Progress = NullProgress(),
                   job_progress: Progress = NullProgress()) -> StudyResult:
    """``mrtgn experiment SPEC --out DIR``: load the spec, apply the command-line overrides
    (``[train]`` ``epochs`` and ``device``; ``graphs`` replaces ``[data]``), run or resume on
    ``executor`` (default: ``workers`` local processes)."""
    spec = load_spec(spec_path).with_train_overrides(epochs=epochs, device=device).with_graphs(graphs)
    return run_study(spec, out_dir, workers=workers, executor=executor, command=command, progress=progress,
                     job_progress=job_progress)


def _write_study_files(plan: StudyPlan, study_dir: Path) -> None:
    """``study.json``: the resolved spec and the job list, for people and for the report."""
    spec = plan.spec
    atomic_write_json(study_dir / "study.json", {
        "name": spec.name,
        "spec_file": str(spec.path),
        "spec": _spec_to_json(spec),
        "variants": [{"name": v.name, "model": v.model, "overrides": dict(v.overrides),
                      "tables": sorted(v.tables), "ablation": v.ablation, "k": v.k, "train": dict(v.train)}
                     for v in plan.variants],
        "jobs": [{"id": j.job_id, "kind": j.kind, "folder": j.folder, "hash": j.hash,
                  "depends": list(j.depends), **({"eval_set": j.eval_set} if j.eval_set else {})}
                 for j in plan.jobs],
    })


def _spec_to_json(spec: ExperimentSpec) -> dict[str, Any]:
    out = dataclasses.asdict(spec)
    out["path"] = str(spec.path)
    return out
