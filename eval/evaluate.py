"""``mrtgn evaluate``: score trained runs on a graph folder's split and write the results.

:func:`evaluate_run` predicts every scenario of the split with a run's best checkpoint
(``Run.predict_scenario``, docs/architecture.md section 5), pairs the predictions with the
ScenarioGraph labels (:class:`~mrtgn.eval.metrics.ScenarioResult`) and writes into ``out_dir``
(default ``RUN_DIR/eval/<split>-<observe>/``)::

    metrics.json          every score, each once (layout: mrtgn.eval.columns)
    predictions.parquet   one row per scenario x sample x active agent
    summary.md            the headline, phase and early tables in markdown
    confusion.png, accuracy_vs_samples.png, ecs_cumulative.png, ttss_heatmap.png,
    role_usage.png        (the last only for models with role prototypes)
    cache/<scenario>.npz  per-scenario predictions: a killed evaluation resumes from here

Resuming: each scenario's predictions are cached atomically under a key made of the code version,
the checkpoint's hash, the graph file's hash and the protocol; a rerun reuses matching entries and recomputes the
rest, so nothing is lost or counted twice. The final files are written only after every scenario
is scored, each atomically.

Several runs and the ``mrtgn evaluate`` entry point: :mod:`mrtgn.eval.compare`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import pandas as pd

from mrtgn.errors import MrtgnError
from mrtgn.eval import early, metrics, plots, roles
from mrtgn.eval import columns
from mrtgn.eval.columns import METRICS_VERSION
from mrtgn.eval.metrics import ScenarioResult
from mrtgn.io import atomic_path, atomic_write_json, atomic_write_text, file_hash, relative_path
from mrtgn.labels import INTENT_NAMES, ROLE_NAMES
from mrtgn.model.runfolder import code_version
from mrtgn.progress import NullProgress, Progress

if TYPE_CHECKING:  # torch is imported only when a run is actually loaded
    from mrtgn.dataset.graphs import ScenarioGraph
    from mrtgn.model.run import Run

SPLITS: tuple[str, ...] = ("train", "val", "test", "all")
EARLY_K = early.DEFAULT_K
CACHE_VERSION = 1


@dataclass(frozen=True)
class EvalTarget:
    """What to evaluate: split, observation protocol and, optionally, a team decoder that
    replaces the run's own (it only changes decoding: the partition is not trained), validated
    up front."""

    split: str = "test"
    observe: str = "full"
    team_decoder: str | None = None

    def __post_init__(self) -> None:
        from mrtgn.dataset.protocols import PROTOCOLS
        from mrtgn.model.decode import PARTITIONERS

        if self.split not in SPLITS:
            raise MrtgnError(f"unknown split {self.split!r} (known: {', '.join(SPLITS)})", field="split")
        if self.observe not in PROTOCOLS:
            raise MrtgnError(
                f"unknown observation protocol {self.observe!r} (known: {', '.join(PROTOCOLS)})", field="observe"
            )
        if self.team_decoder is not None and self.team_decoder not in PARTITIONERS:
            raise MrtgnError(f"unknown team decoder {self.team_decoder!r} (known: {', '.join(PARTITIONERS)})",
                             field="team_decoder")

    @property
    def name(self) -> str:
        """``<split>-<observe>``, plus ``-<decoder>`` when the run's decoder is replaced."""
        return f"{self.split}-{self.observe}" + ("" if self.team_decoder is None else f"-{self.team_decoder}")


def default_out_dir(run_dir: str | Path, target: EvalTarget) -> Path:
    return Path(run_dir) / "eval" / target.name


# --- loading -------------------------------------------------------------------------------------


def _load_run(run_dir: Path, device: str = "cpu") -> "Run":
    from mrtgn.model.run import load_run

    if not run_dir.is_dir():
        raise MrtgnError("run folder not found", path=run_dir)
    best = run_dir / "checkpoints" / "best.pt"
    if not best.is_file():
        raise MrtgnError("no checkpoint (checkpoints/best.pt missing): train the run first", path=run_dir,
                         field="checkpoints/best.pt")
    return load_run(run_dir) if device == "cpu" else load_run(run_dir, device=device)


def _scenarios(graph_dir: Path, target: EvalTarget) -> tuple[list["ScenarioGraph"], "Reference"]:
    """The split's scenarios, and where the majority-class reference takes its intent counts
    from: the training split (every active agent-sample), or the evaluated split where the
    folder has no training scenarios."""
    from mrtgn.dataset import load_graphs

    dataset = load_graphs(graph_dir)
    scenarios = list(dataset) if target.split == "all" else list(dataset.split(target.split))
    if not scenarios:
        raise MrtgnError(f"split {target.split!r} has no scenarios", path=graph_dir, field=target.split)
    train = list(dataset.split("train"))
    counts = metrics.intent_counts(np.where(sc.active, sc.intent, -1) for sc in train)
    if counts.sum() == 0:
        return scenarios, Reference(None, f"the evaluated split ({target.split}): no training scenarios")
    return scenarios, Reference(counts, "training split")


@dataclass(frozen=True)
class Reference:
    """Intent counts the majority-class reference predicts from (None: the scored samples
    themselves) and how to say where they come from."""

    counts: np.ndarray | None
    source: str


def check_compatible(run: "Run", scenario: "ScenarioGraph", run_dir: Path) -> None:
    """The data must carry the features (names and dims) and the intents the run was trained
    on, as recorded in the run's dataset fingerprint (``run.json`` ``dataset``)."""
    where = scenario.path or scenario.scenario_id
    trained = run.info["dataset"]
    if list(scenario.intent_names) != list(trained["intent_names"]):
        raise MrtgnError(f"intent set {list(scenario.intent_names)} differs from the run's "
                         f"{list(trained['intent_names'])} (run {run_dir})", path=where, field="intent_names")
    for kind, names, dim in (("node", scenario.node_feature_names, scenario.node_features.shape[-1]),
                             ("edge", scenario.edge_feature_names, scenario.edge_features.shape[-1])):
        want = list(trained.get(f"stored_{kind}_features", trained[f"{kind}_features"]))
        if list(names) != want or dim != len(want):
            raise MrtgnError(f"{dim} {kind} features {list(names)} do not match the run's {len(want)} {want} "
                             f"(run {run_dir})", path=where, field=f"{kind}_features")


# --- predictions -> ScenarioResult, with a resumable cache -------------------------------------------


_PRED_FIELDS = ("team_pred", "intent_pred", "intent_prob", "role_probs", "observed")


def _predict_cached(run: "Run", scenario: "ScenarioGraph", observe: str, cache_dir: Path, key: str) -> dict[str, np.ndarray | None]:
    path = cache_dir / f"{scenario.scenario_id}.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as data:
                if str(data["key"]) == key:
                    return {f: (data[f] if f in data.files else None) for f in _PRED_FIELDS}
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is recomputed
    pred = run.predict_scenario(scenario, observe=observe)
    arrays = {f: getattr(pred, f) for f in _PRED_FIELDS}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, key=np.array(key), **{f: np.asarray(v) for f, v in arrays.items() if v is not None})
    return arrays


def scenario_result(scenario: "ScenarioGraph", pred: dict[str, np.ndarray | None], has_team_head: bool) -> ScenarioResult:
    """Pair one scenario's labels with its predictions (observed = predicted-observed AND active)."""
    observed = np.asarray(pred["observed"], dtype=bool) & scenario.active
    return ScenarioResult(
        scenario_id=scenario.scenario_id,
        time=scenario.time,
        agent_ids=scenario.agent_ids,
        observed=observed,
        team=scenario.team,
        intent=scenario.intent,
        phase=scenario.phase,
        role=scenario.role,
        intent_pred=np.asarray(pred["intent_pred"], dtype=np.int64),
        team_pred=np.asarray(pred["team_pred"], dtype=np.int64) if has_team_head else None,
        intent_prob=pred["intent_prob"],
        role_probs=pred["role_probs"],
    )


def has_team_head(preds: Sequence[dict[str, np.ndarray | None]]) -> bool:
    """Whether the model partitions agents into teams: the prediction contract gives team label
    -1 to every agent of a model without a team head, and a label >= 0 to every observed agent
    otherwise, so one labelled observed agent anywhere in the split decides it."""
    return any(bool(((np.asarray(p["team_pred"]) >= 0) & np.asarray(p["observed"], dtype=bool)).any())
               for p in preds)


def predictions_table(results: Sequence[ScenarioResult], active: Sequence[np.ndarray]) -> pd.DataFrame:
    """One row per scenario x sample x active agent: ids, time, ``observed``, ``obs_index`` (the
    agent's observed-sample index, -1 when unobserved), true team / intent / phase / role,
    predicted team / intent, one ``p_<intent>`` column per intent and the argmax role prototype."""
    frames = []
    intent_names = np.array(INTENT_NAMES + ("",), dtype=object)  # index -1 -> ""
    role_names = np.array(ROLE_NAMES + ("",), dtype=object)
    for r, act in zip(results, active):
        t, n = np.nonzero(act)  # row-major: sorted by (t, agent column)
        obs_index = np.cumsum(r.ip_mask, axis=0) - 1  # (T, N)
        obs_index = np.where(r.ip_mask, obs_index, -1)
        cols: dict[str, Any] = {
            "scenario_id": np.full(t.size, r.scenario_id, dtype=object),
            "t": t.astype(np.int64),
            "time": r.time[t],
            "agent_id": r.agent_ids[n].astype(np.int64),
            "observed": r.observed[t, n],
            "obs_index": obs_index[t, n].astype(np.int64),
            "team": r.team[t, n],
            "intent": intent_names[r.intent[t, n]],
            "phase": r.phase[t, n],
            "role": role_names[r.role[t, n]],
            "team_pred": (r.team_pred[t, n] if r.team_pred is not None else np.full(t.size, -1)).astype(np.int64),
            "intent_pred": intent_names[np.where(r.observed[t, n], r.intent_pred[t, n], -1)],
        }
        probs = r.intent_prob[t, n] if r.intent_prob is not None else np.full((t.size, len(INTENT_NAMES)), np.nan)
        for i, name in enumerate(INTENT_NAMES):
            cols[f"p_{name}"] = np.where(r.observed[t, n], probs[:, i], np.nan).astype(np.float32)
        proto = r.role_probs[t, n].argmax(axis=-1) if r.role_probs is not None else np.full(t.size, -1)
        cols["role_proto"] = np.where(r.observed[t, n], proto, -1).astype(np.int64)
        frames.append(pd.DataFrame(cols))
    return pd.concat(frames, ignore_index=True)


# --- scoring ---------------------------------------------------------------------------------------


def score(results: Sequence[ScenarioResult], k: int = EARLY_K, reference: Reference | None = None) -> dict:
    """Every metric over a list of scenario results (the body of ``metrics.json``, layout in
    :mod:`mrtgn.eval.columns`; each figure once).

    ``reference``: the intent counts of the majority-class reference row (default: the scored
    samples' own, "evaluated split")."""
    ta = metrics.team_assignment(results)
    ip = metrics.intent_prediction(results)
    mission = metrics.mission_only(results)
    clear = metrics.unambiguous(results)
    early_all = early.early_metrics(results, k=k, accuracy=ip["accuracy"])
    n_agents = sum(int(r.ip_mask.any(axis=0).sum()) for r in results)
    ref = reference or Reference(None, "evaluated split")
    return {
        "metrics_version": METRICS_VERSION,
        "ta": ta,
        "ip": {**ip, "confusion_labels": list(INTENT_NAMES)},
        "ip_mission": mission,
        "ip_unambiguous": {key: v for key, v in clear.items() if key != "confusion"},
        "reference": metrics.reference_scores(results, ref.counts, ref.source),
        "by_phase": metrics.by_phase(results),
        "early": early_all,
        "accuracy_by_observed_index": early.accuracy_by_observed_index(results),
        "roles": roles.role_metrics(results),
        "counts": {
            "scenarios": len(results),
            "agents": n_agents,
            "agent_samples": int(sum(r.ip_mask.sum() for r in results)),
        },
        "per_scenario": metrics.per_scenario(results),
    }


def _pct(v: float | None) -> str:
    return "--" if v is None else f"{100 * v:.1f}"


def _num(v: Any, digits: int = 1) -> str:
    if v is None:
        return "--"
    return f"{v + 0.0:.{digits}f}" if isinstance(v, float) else str(v)  # + 0.0: no "-0.0"


def _frac(v: float | None) -> str:
    """A score that is not a percentage (ARI, NMI, earliness): two decimals."""
    return _num(v, 2)


def agents_cell(count: int, agents: int) -> str:
    """An ECS / TTSS count of agents with its percentage of the agents scored: ``169 (84.5 %)``."""
    return f"{count} ({100 * count / agents:.1f} %)" if agents else f"{count}"


def summary_markdown(m: dict, title: str) -> str:
    """A short human-readable summary of one evaluation (percentages)."""
    k = m["early"]["k"]
    lines = [f"# {title}", "", f"split `{m['split']}`, observation `{m['observe']}`, "
             f"{m['counts']['scenarios']} scenarios, {m['counts']['agents']} agents, "
             f"{m['counts']['agent_samples']} agent-samples", "",
             "| metric | value |", "|---|---|",
             f"| TA accuracy (pairwise, pooled) | {_pct(columns.value(m, 'ta_accuracy'))} |",
             f"| IP accuracy | {_pct(columns.value(m, 'ip_accuracy'))} |",
             f"| IP mission-only (true intent not NM) | {_pct(columns.value(m, 'ip_mission_accuracy'))} |",
             f"| IP without phase-1 SSS / EPS (ambiguous by design) | "
             f"{_pct(columns.value(m, 'ip_unambiguous_accuracy'))} |",
             f"| IP macro-F1 | {_pct(columns.value(m, 'ip_macro_f1'))} |"]
    if m["ta"] is not None:
        lines += [f"| TA same-team pair precision | {_pct(m['ta']['precision'])} |",
                  f"| TA same-team pair recall | {_pct(m['ta']['recall'])} |",
                  f"| TA same-team pair F1 | {_pct(m['ta']['f1'])} |",
                  f"| TA exact partition match | {_pct(m['ta']['exact_match'])} |",
                  f"| TA mean ARI | {_frac(m['ta']['ari'])} |"]
    lines += ["", "## By phase", "",
              "| phase | TA acc. | pair precision | pair recall | pair F1 | IP acc. | IP scored |",
              "|---|---|---|---|---|---|---|"]
    for key, row in m["by_phase"].items():
        lines.append(f"| {key} | {_pct(row['ta_accuracy'])} | {_pct(row.get('ta_pair_precision'))} | "
                     f"{_pct(row.get('ta_pair_recall'))} | {_pct(row.get('ta_pair_f1'))} | "
                     f"{_pct(row['ip_accuracy'])} | {row['ip_scored']} |")
    lines += ["", "Pairs of a phase: both agents in it. Phases 1-3 hold mission aircraft only (their IP is "
              "mission-only); NM aircraft are never on one team (pair recall and F1 undefined)."]
    if m.get("reference"):
        lines += ["", "## Reference rows (labels only, no model)", "", reference_markdown(m["reference"])]
    lines += ["", f"## Early prediction (samples from each agent's first observed sample; k = {k})", "",
              "| metric | <5 | <10 | <15 | <20 | median | never | agents | earliness |",
              "|---|---|---|---|---|---|---|---|---|"]
    for key in ("ecs", f"ttss@{k}"):
        e = m["early"][key]
        counts = [agents_cell(e[c], e["agents"]) for c in ("within_5", "within_10", "within_15", "within_20")]
        lines.append(f"| {key.upper()} | " + " | ".join(counts) + f" | {_num(e['median'])} | "
                     f"{agents_cell(e['never'], e['agents'])} | {e['agents']} | {_frac(e['earliness'])} |")
    d = m["early"]["decision"]
    lines += ["", "`<k`: agents whose ECS / TTSS@3 index is below k (reached within the first k observed "
              "samples; 0 = at first sight), with their percentage of `agents`; median over the agents that "
              "get there; never: agents that do not (kept in `agents`).", "",
              f"Truth-free early decision (first sample where the last {k} predictions agree): accuracy "
              f"{_pct(d['accuracy'])}, earliness {_frac(d['earliness'])}, harmonic mean {_frac(d['harmonic_mean'])}."]
    if m["roles"] is not None:
        r = m["roles"]
        lines += ["", f"## Roles (K = {r['k']})", "",
                  f"effective prototypes {_num(r['effective_number'])} of {r['k']}, purity {_pct(r['purity'])}, "
                  f"NMI vs true roles {_frac(r['nmi'])}"]
    return "\n".join(lines) + "\n"


def reference_markdown(ref: dict) -> str:
    """The label-only reference predictors of :func:`mrtgn.eval.metrics.reference_scores` as a
    small table: what a model's TA and IP must be read against."""
    alone = ref["every_agent_alone"]
    lines = ["| reference | TA | pair F1 | ARI | IP | IP mission-only |", "|---|---|---|---|---|---|",
             f"| every agent alone (TA floor) | {_pct(alone['ta_accuracy'])} | {_pct(alone['ta_pair_f1'])} | "
             f"{_frac(alone['ta_ari'])} | -- | -- |"]
    what_of = {"majority_class": "majority class", "majority_mission_class": "majority mission intent"}
    for key in metrics.majority_keys(ref):
        r, what = ref[key], what_of[key]
        lines.append(f"| {what}: always {r['intent'] or '--'} (IP floor; from the {r['source']}) | -- | -- | -- | "
                     f"{_pct(r['ip_accuracy'])} | {_pct(r['ip_mission_accuracy'])} |")
    return "\n".join(lines)


def _write_plots(m: dict, out_dir: Path, label: str) -> list[str]:
    k = m["early"]["k"]
    per = m["early"]["per_agent"]
    written = [
        plots.plot_confusion(m["ip"]["confusion"], out_dir / "confusion.png", title=f"Intent confusion: {label}"),
        plots.plot_accuracy_vs_samples({label: m["accuracy_by_observed_index"]}, out_dir / "accuracy_vs_samples.png"),
        plots.plot_cumulative_ecs({label: [a["ecs"] for a in per]}, out_dir / "ecs_cumulative.png"),
        plots.plot_ttss_heatmap({label: _ttss_by_agent(per, k)}, out_dir / "ttss_heatmap.png", k=k),
    ]
    if m["roles"] is not None:
        written.append(plots.plot_role_usage(m["roles"]["contingency"], m["roles"]["role_names"],
                                             out_dir / "role_usage.png", title=f"Role prototypes: {label}"))
    return [p.name for p in written]


def _ttss_by_agent(per_agent: Sequence[dict], k: int) -> dict[str, int | None]:
    return {f"{a['scenario_id']}/{a['agent_id']}": a[f"ttss@{k}"] for a in per_agent}


# --- public API --------------------------------------------------------------------------------------


def evaluate_run(
    run_dir: str | Path,
    graph_dir: str | Path,
    split: str = "test",
    observe: str = "full",
    out_dir: str | Path | None = None,
    progress: Progress = NullProgress(),
    team_decoder: str | None = None,
    device: str = "cpu",
    plots: bool = True,
) -> dict:
    """Evaluate one run on ``split`` under protocol ``observe``; return the ``metrics.json`` dict.

    ``device``: where the model predicts (``cuda`` for a GPU; the CPU's predictions are the
    reference, and a prediction cached on one device is not reused on another).

    Keys (layout and column names: :mod:`mrtgn.eval.columns`): ``ta`` (pooled pairwise
    same-team ``accuracy``, the same-team pair ``precision`` / ``recall`` / ``f1``, mean ``ari``
    of each eligible sample's partition, ``exact_match``, ``pairs``; null without a team head),
    ``ip`` (``accuracy``, ``macro_f1``, per-class ``f1``, ``scored``, ``confusion`` 5 x 5 rows true,
    columns predicted, in ``confusion_labels`` order), ``ip_mission`` (IP over agent-samples whose
    true intent is not NM), ``ip_unambiguous`` (IP without the phase-1 SSS / EPS agent-samples,
    indistinguishable by design), ``by_phase`` {"1", "2", "3", "NM"}, ``reference`` (label-only
    floors: ``every_agent_alone`` for TA, ``majority_class`` and ``majority_mission_class`` for
    IP, the majority taken from the training split; see
    :func:`mrtgn.eval.metrics.reference_scores`), ``early`` {"ecs", "ttss@3", "decision",
    "per_agent"}, ``roles``, ``accuracy_by_observed_index``, ``counts``, ``per_scenario`` (the
    counts behind TA / IP per scenario, :func:`mrtgn.eval.metrics.per_scenario`),
    ``metrics_version``, ``run``, ``data`` (their ``dir`` relative to the output
    folder: :func:`mrtgn.io.resolve_stored`), ``split``, ``observe``, ``team_decoder`` (the one used;
    ``team_decoder`` replaces the run's own, e.g. ``average-linkage`` for a run trained with
    ``components``), ``warnings`` (the scenarios' out-of-distribution lines against the run's
    input profile, :func:`input_warnings`), ``plots`` (the figures drawn: none when ``plots`` is
    False, as a study with ``[output] plots = false`` asks). Accuracies are fractions in [0, 1].
    Metric definitions: :mod:`mrtgn.eval.metrics`, :mod:`mrtgn.eval.early`, :mod:`mrtgn.eval.roles`.
    """
    target = EvalTarget(split=split, observe=observe, team_decoder=team_decoder)
    run_dir, graph_dir = Path(run_dir), Path(graph_dir)
    out = Path(out_dir) if out_dir is not None else default_out_dir(run_dir, target)
    run = _load_run(run_dir, device)
    decoder = _use_team_decoder(run, target.team_decoder)
    scenarios, reference = _scenarios(graph_dir, target)
    for sc in scenarios:
        check_compatible(run, sc, run_dir)

    # from here on the folder is being rewritten: drop the old marker of a complete evaluation so
    # that a kill never leaves a metrics.json beside predictions of another checkpoint
    (out / "metrics.json").unlink(missing_ok=True)
    ckpt_hash = file_hash(run_dir / "checkpoints" / "best.pt")
    version = code_version()  # new prediction code never reuses old cached predictions
    progress.start(len(scenarios), f"evaluate {run_dir.name} ({target.name})")
    preds = []
    for sc in scenarios:
        src = file_hash(sc.path) if sc.path is not None else sc.scenario_id
        key = f"v{CACHE_VERSION}:{version}:{ckpt_hash}:{src}:{target.observe}:{decoder}:{run.model.config.team_threshold}"
        if device != "cpu":  # the CPU's predictions are the reference: no device suffix for them
            key += f":{device}"
        preds.append(_predict_cached(run, sc, target.observe, out / "cache", key))
        progress.advance(1)
    team_head = has_team_head(preds)
    results = [scenario_result(sc, p, team_head) for sc, p in zip(scenarios, preds)]
    active = [sc.active for sc in scenarios]

    m = score(results, reference=reference)
    m.update(
        split=target.split,
        observe=target.observe,
        team_decoder=decoder,
        team_threshold=run.model.config.team_threshold,
        run=run_info(run, run_dir, ckpt_hash, out),
        evaluated_with=version,
        data={"dir": relative_path(graph_dir, out), "scenarios": [r.scenario_id for r in results]},
        warnings=input_warnings(run_dir, scenarios),
    )
    table = predictions_table(results, active)
    with atomic_path(out / "predictions.parquet") as tmp:
        table.to_parquet(tmp, index=False)
    m["plots"] = _write_plots(m, out, run_dir.name) if plots else []
    atomic_write_text(out / "summary.md", summary_markdown(m, f"Evaluation of {run_dir.name}"))
    atomic_write_json(out / "metrics.json", m)  # last: its presence means the evaluation is complete
    progress.log(f"{run_dir.name}: wrote {out}")
    return m


def input_warnings(run_dir: Path, scenarios: Sequence["ScenarioGraph"]) -> list[str]:
    """The out-of-distribution warnings of ``scenarios`` against the run's ``input_profile.json``
    (:mod:`mrtgn.dataset.profile`), one line each; one line saying so for a run without one."""
    from mrtgn.dataset.profile import graph_statistics, run_profile

    profile, notes = run_profile(run_dir)
    if profile is None:
        return notes
    return [w for sc in scenarios for w in profile.check(sc.scenario_id, graph_statistics(sc))]


def _use_team_decoder(run: "Run", team_decoder: str | None) -> str:
    """Switch the run's model to ``team_decoder`` (if given; at its calibrated threshold when the
    run has one); return the decoder in use."""
    return run.use_team_decoder(team_decoder)


def run_info(run: "Run", run_dir: Path, checkpoint_hash: str, out: Path) -> dict:
    """Run metadata for metrics.json in ``out``: folder (relative to ``out``), model, seed, code
    version, checkpoint epoch."""
    info = {"dir": relative_path(run_dir, out), "name": run_dir.name, "model": run.model_name, "epoch": run.epoch,
            "checkpoint": "checkpoints/best.pt", "checkpoint_hash": checkpoint_hash}
    info.update({key: run.info[key] for key in ("seed", "code_version") if key in run.info})
    return info


def validation_curve(run_dir: str | Path, column: str = "val/ip_accuracy") -> tuple[list[float], list[float]]:
    """(epochs, values) of one ``metrics.csv`` column of a run (default the validation intent
    accuracy, ``val/ta_accuracy`` for TA), for :func:`mrtgn.eval.plots.plot_validation_curves`;
    epochs without a value (NaN) are skipped."""
    import math

    from mrtgn.model.runfolder import read_metrics_csv

    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        raise MrtgnError("metrics.csv missing", path=run_dir, field="metrics.csv")
    rows = read_metrics_csv(path)
    if rows and column not in rows[0]:
        raise MrtgnError(f"no column {column!r} (have: {', '.join(rows[0])})", path=path, field=column)
    pts = [(r.get("epoch", i + 1), r[column]) for i, r in enumerate(rows) if not math.isnan(r[column])]
    return [p[0] for p in pts], [p[1] for p in pts]
