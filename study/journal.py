"""The study's journal, ``DIR/journal.json``: which jobs ran, under which hash, with which
outputs. A job counts as done only when the journal records it ``done`` under the same hash
*and* its outputs all exist, so a killed or edited study resumes where it stopped."""

from __future__ import annotations

import json
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Sequence

from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_write_json
from mrtgn.study.plan import Job

JOURNAL = "journal.json"


class Journal:
    """``journal.json``: job id -> {hash, status, outputs, started, finished, wall_s}.

    A job is recorded ``started`` (with its resume key, so that a kind that can continue partial
    output knows the folder holds its own) before it runs, ``done`` once every output file
    exists, or ``failed`` with its ``reason`` when it raised. The file is rewritten atomically
    after each change: a kill never half-writes it.
    """

    def __init__(self, study_dir: Path):
        self.path = study_dir / JOURNAL
        self.study_dir = study_dir
        self.entries: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            try:
                data = json.loads(self.path.read_text(encoding="utf-8"))
                self.entries = dict(data["jobs"])
            except (ValueError, KeyError, TypeError) as err:
                raise MrtgnError(f"not a study journal ({err.__class__.__name__})", path=self.path) from None

    def _save(self) -> None:
        atomic_write_json(self.path, {"jobs": self.entries})

    def is_done(self, job: Job) -> bool:
        entry = self.entries.get(job.job_id)
        if not entry or entry.get("status") != "done" or entry.get("hash") != job.hash:
            return False
        folder = self.study_dir / job.folder
        return all((folder / name).is_file() for name in entry.get("outputs", ()))

    def may_continue(self, job: Job) -> bool:
        """The job's folder holds work this job may continue: recorded (started or done) under
        the same resume key (e.g. a training killed mid-way, or one asked for more epochs)."""
        entry = self.entries.get(job.job_id)
        return bool(entry) and entry.get("resume_key") == job.resume_key

    def mark_started(self, job: Job) -> None:
        self.entries[job.job_id] = {"hash": job.hash, "resume_key": job.resume_key, "status": "started",
                                    "started": _now()}
        self._save()

    def mark_done(self, job: Job, outputs: Sequence[str], wall_s: float) -> None:
        entry = self.entries[job.job_id]
        entry.update(status="done", outputs=list(outputs), finished=_now(), wall_s=round(wall_s, 3))
        self._save()

    def mark_failed(self, job: Job, reason: str) -> None:
        """The job raised: ``failed`` with the reason (a re-run retries it; its resume key is
        kept, so a training continues from its last checkpoint)."""
        entry = self.entries.setdefault(job.job_id, {"hash": job.hash, "resume_key": job.resume_key})
        entry.update(status="failed", reason=reason, finished=_now())
        self._save()


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
