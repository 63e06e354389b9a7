"""What a site batch writes, and its progress lines.

- ``DIR/jobs/<job id>.json``, one a job, written (atomically) when it finishes:
  ``{"shaft", "kind", "name", "status": "done" | "failed", "seconds", "result",
  "error", "digest", "attempts", "started" (s since the epoch), "platform",
  "host", "finished"}``; the job's own
  files (a run's ``run.h5``, a report's ``report.h5``) are in ``DIR/jobs/<job
  id>/``. A rerun skips a job whose file says "done" with the same input digest.
- ``DIR/site_report.json``, rewritten (atomically) after every job:
  ``{"site", "site_file", "executor", "workers", "started", "updated",
  "complete", "interrupted", "counts": {"done", "failed", "skipped", "running",
  "pending"}, "seconds_left", "jobs": [{"shaft", "kind", "name", "status",
  "seconds", "result", "error", "attempts"}]}``, the finished jobs in the site
  file's order; status "skipped" is a job finished by an earlier run (its
  ``result`` and ``seconds`` are that run's).
- ``DIR/site_summary.html`` and ``DIR/plots/<shaft>.png`` (``dshaft.site.
  summary``), redrawn as jobs finish.

A progress line goes to ``stream`` (stderr) for every finished job: how many are
done, running, failed and waiting, and the time left, estimated from the
seconds of the jobs of each kind this run has finished.
"""

from __future__ import annotations

import datetime
import json
import os
import sys
from pathlib import Path

from dshaft.site import summary

STATUSES = ("done", "failed", "skipped")
ENTRY_KEYS = ("shaft", "kind", "name", "status", "seconds", "result", "error",
              "attempts")


def now() -> str:
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def write_json(path: Path, obj) -> None:
    """``obj`` as JSON at ``path``, atomically (a reader sees the old file or the
    new one, never half of one)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=1, allow_nan=False)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def job_file(out_dir: Path, job) -> Path:
    return Path(out_dir) / "jobs" / f"{job.id}.json"


def job_dir(out_dir: Path, job) -> Path:
    return Path(out_dir) / "jobs" / job.id


def read_job(out_dir: Path, job) -> dict | None:
    """The job's result file from an earlier run, or None (also for one that
    cannot be read: the job then runs again)."""
    try:
        found = json.loads(job_file(out_dir, job).read_text())
    except (OSError, ValueError):
        return None
    return found if isinstance(found, dict) else None


def write_job(out_dir: Path, job, outcome: dict) -> None:
    record = {"shaft": job.shaft, "kind": job.kind, "name": job.name, **outcome,
              "finished": now()}
    write_json(job_file(out_dir, job), record)


class SiteReport:
    """The site report of one run over ``site`` into ``out_dir``."""

    def __init__(self, site, out_dir: Path, stream=None):
        self.site, self.out = site, Path(out_dir)
        self.stream = sys.stderr if stream is None else stream
        self.order = [job.id for _, job in site.jobs()]
        self.entries: dict[str, dict] = {}
        self.ran: dict[str, list[float]] = {}  # kind -> seconds of its jobs run
        self.running, self.waiting, self.slots = 0, len(self.order), 1
        self.meta = {"site": site.name, "site_file": site.path, "executor": None,
                     "workers": None, "started": now(), "complete": False,
                     "interrupted": False}
        (self.out / "jobs").mkdir(parents=True, exist_ok=True)

    def start(self, executor: str, workers: int, queued: int) -> None:
        """The executor is up with ``workers`` slots and ``queued`` jobs to run."""
        self.meta.update(executor=executor, workers=workers)
        self.slots, self.waiting = max(1, workers), queued
        skipped = len(self.entries)
        self.line(f"{len(self.order)} jobs on {len(self.site.shafts)} shafts: "
                  f"{queued} to run on {executor} ({workers} workers), {skipped} "
                  "already done")
        self.write()

    def record(self, shaft, job, outcome: dict, running: int = 0, waiting: int = 0,
               update: bool = True) -> None:
        """A finished (or skipped) job into the report; with ``update``, the report
        and the shaft's plot written again (else ``refresh`` does it later)."""
        entry = {"shaft": job.shaft, "kind": job.kind, "name": job.name,
                 **{k: outcome.get(k) for k in ENTRY_KEYS[3:]}}
        self.entries[job.id] = entry
        self.running, self.waiting = running, waiting
        if entry["status"] != "skipped":
            self.ran.setdefault(job.kind, []).append(float(entry["seconds"] or 0.0))
            self.progress(job, entry)
        if update:
            self.write()
            summary.draw_shaft(self.out, shaft, self.shaft_entries(shaft))

    def shaft_entries(self, shaft) -> list[dict]:
        return [self.entries[j.id] for j in shaft.jobs if j.id in self.entries]

    def refresh(self) -> None:
        """The report, the summary page and every shaft's plot written again."""
        self.write()
        for shaft in self.site.shafts:
            if self.shaft_entries(shaft):
                summary.draw_shaft(self.out, shaft, self.shaft_entries(shaft))

    def counts(self) -> dict:
        found = {s: 0 for s in STATUSES}
        for entry in self.entries.values():
            found[entry["status"]] += 1
        return {**found, "running": self.running, "pending": self.waiting}

    def seconds_left(self) -> float | None:
        """Each job still to finish costed at the mean seconds of the jobs of its
        kind this run finished (of all of them, for a kind none has), over the
        workers; None before the first finishes."""
        kinds = [job.kind for _, job in self.site.jobs() if job.id not in self.entries]
        if not kinds:
            return 0.0
        if not self.ran:
            return None
        every = [s for seconds in self.ran.values() for s in seconds]
        overall = sum(every) / len(every)
        cost = [sum(self.ran[k]) / len(self.ran[k]) if k in self.ran else overall
                for k in kinds]
        return sum(cost) / self.slots

    def document(self) -> dict:
        jobs = [self.entries[i] for i in self.order if i in self.entries]
        return {**self.meta, "updated": now(), "counts": self.counts(),
                "seconds_left": self.seconds_left(), "jobs": jobs}

    def write(self) -> None:
        doc = self.document()
        write_json(self.out / "site_report.json", doc)
        summary.write_page(self.out, self.site, doc)

    def finish(self, interrupted: bool = False) -> dict:
        self.meta.update(complete=not interrupted and len(self.entries) == len(
            self.order), interrupted=interrupted)
        if interrupted:
            self.running = 0
        self.write()
        c = self.counts()
        self.line(f"{'interrupted' if interrupted else 'finished'}: {c['done']} done, "
                  f"{c['skipped']} skipped, {c['failed']} failed; report "
                  f"{self.out / 'site_report.json'}, summary "
                  f"{self.out / 'site_summary.html'}")
        return self.document()

    def progress(self, job, entry: dict) -> None:
        c = self.counts()
        left = self.seconds_left()
        finished = c["done"] + c["failed"] + c["skipped"]
        what = entry["status"] + (f" ({entry['error']})" if entry["error"] else "")
        self.line(f"[{finished}/{len(self.order)}] {job.id}: {what} in "
                  f"{float(entry['seconds'] or 0.0):.1f} s | done {c['done']}, "
                  f"running {c['running']}, failed {c['failed']}, pending "
                  f"{c['pending']} | time left {_duration(left)}")

    def line(self, text: str) -> None:
        print(f"dshaft batch: {text}", file=self.stream, flush=True)


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "unknown"
    if seconds < 90:
        return f"~{seconds:.0f} s"
    if seconds < 5400:
        return f"~{seconds / 60:.0f} min"
    return f"~{seconds / 3600:.1f} h"
