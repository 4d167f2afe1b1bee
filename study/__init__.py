"""Studies (``mrtgn experiment SPEC.toml --out DIR``): many trainings and evaluations from one
spec, resumable, ending in ``results.csv`` and REPORT.md.

One module per job: :mod:`~mrtgn.study.spec` (read and validate the spec),
:mod:`~mrtgn.study.plan` (jobs, folders and hashes), :mod:`~mrtgn.study.journal`
(``journal.json``), :mod:`~mrtgn.study.runner` (job kinds, scheduling, lock, resume) and
:mod:`~mrtgn.study.results` (rows, ``results.csv``, figures, the report call).
"""

from mrtgn.study.journal import JOURNAL, Journal
from mrtgn.study.plan import Job, StudyPlan, Variant, graph_fingerprint, plan_study, plan_variants
from mrtgn.study.results import collect_results, results_csv_text, write_study_report
from mrtgn.study.runner import JOB_KINDS, LOCK, StudyResult, run_experiment, run_study, study_lock
from mrtgn.study.spec import ABLATIONS, BASE_MODEL, PROTOCOLS, ExperimentSpec, load_spec

__all__ = ["ABLATIONS", "BASE_MODEL", "JOB_KINDS", "JOURNAL", "LOCK", "PROTOCOLS", "ExperimentSpec", "Job",
           "Journal", "StudyPlan", "StudyResult", "Variant", "collect_results", "graph_fingerprint", "load_spec",
           "plan_study", "plan_variants", "results_csv_text", "run_experiment", "run_study", "study_lock",
           "write_study_report"]
