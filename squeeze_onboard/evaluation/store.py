"""The resumable results directory: one JSON record per finished job, named by the job's key.

Layout: ``RESULTS/records/<key>.json`` and ``RESULTS/work/<key>/`` (the job's logs and CSVs). A record is
written to a temporary file and renamed, so a run killed mid-write leaves either the old state or the
complete record, never half a file; a rerun then skips every key that has an ``ok`` record.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord, JobSpecError


class ResultStore:
    """Records on disk, keyed by ``FlightJob.key``."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.records_dir = self.root / "records"
        self.work_root = self.root / "work"
        self.records_dir.mkdir(parents=True, exist_ok=True)
        self.work_root.mkdir(parents=True, exist_ok=True)

    def path_for(self, key: str) -> Path:
        return self.records_dir / f"{key}.json"

    def work_dir(self, job: FlightJob) -> Path:
        return self.work_root / job.key

    def get(self, job: FlightJob) -> FlightRecord | None:
        """The stored record of ``job``; None if absent. A record whose spec does not match is an error."""
        path = self.path_for(job.key)
        if not path.exists():
            return None
        record = FlightRecord.from_json(path.read_text(encoding="utf-8"))
        if record.job != job:
            raise JobSpecError(f"{path}: stored record is for a different job ({record.job.describe()})")
        return record

    def is_done(self, job: FlightJob) -> bool:
        """True when an ``ok`` record exists; errored jobs are retried on the next run."""
        record = self.get(job)
        return record is not None and record.status == "ok"

    def put(self, record: FlightRecord) -> Path:
        if record.key != record.job.key:
            raise JobSpecError(f"record key {record.key} does not match its job's key {record.job.key}")
        path = self.path_for(record.key)
        fd, tmp = tempfile.mkstemp(prefix=f".{record.key}.", suffix=".tmp", dir=self.records_dir)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(record.to_json())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def all_records(self) -> list[FlightRecord]:
        return [
            FlightRecord.from_json(p.read_text(encoding="utf-8"))
            for p in sorted(self.records_dir.glob("*.json"))
        ]

    def lookup(self, jobs: Iterable[FlightJob]) -> dict[str, FlightRecord]:
        """Records of the given jobs that exist, by key."""
        out: dict[str, FlightRecord] = {}
        for job in jobs:
            record = self.get(job)
            if record is not None:
                out[job.key] = record
        return out
