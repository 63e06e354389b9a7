"""Running a site's jobs: on Ray, or in a local process pool, with the same job
functions and the same results.

``run_site(site, out_dir, executor="auto", workers=None, address=None)``:

- ``executor`` "ray": Ray (imported only here): a local Ray started in-process
  with ``num_cpus=workers`` (nothing to set up), or the cluster at ``address``
  (``ray start --head`` ...), or the Ray this process has already started. Each
  job is a task asking for its kind's CPUs, and for a GPU when the job is 3-D
  and the cluster has GPUs. Ray re-runs a task whose worker died
  (``max_retries``).
- ``executor`` "pool": spawned local processes (CPU only). A job whose process
  dies is run again, at most ``retries`` times.
- "auto": Ray when it is importable, else the pool.

Every job runs in a fresh worker process (Ray's ``max_calls=1``; in the pool, a
process a job): its memory (a GPU's too) is freed when it ends. The workers
share JAX's persistent compilation cache, which serves a job that compiles what
an earlier process compiled: a retried job, a rerun's, the same job on the other
executor (a 1-D sonic-echo inversion: 11 s against 53 s cold on two busy cores).
The same inversion of a record of the same length but other noise compiled
afresh (53 and 58 s): numbers taken from the record seem to be compiled in. At
most ``workers`` jobs are in flight at once, in the site file's order. A job's
failure (an exception) is its outcome, recorded with the job; the others go on.
Jobs a previous run finished with the same inputs are skipped
(``dshaft.site.report``). Ctrl-C stops the run and keeps what finished.
"""

from __future__ import annotations

import collections
import dataclasses
import importlib.util
import multiprocessing
import os
import pickle
import socket
from multiprocessing import connection as mp_connection
from pathlib import Path

from dshaft import checks
from dshaft.errors import InputError
from dshaft.site.jobs import Task, execute, one_line
from dshaft.site.report import SiteReport, job_dir, read_job, write_job
from dshaft.site.spec import digest

EXECUTORS = ("auto", "ray", "pool")
RETRIES = 2  # re-runs of a job whose worker died, after its first attempt
WAIT_S = 1.0  # how often the scheduler looks up from waiting (Ctrl-C, progress)
CLUSTER_HINT = 'pip install ".[cluster]" (or pip install "ray>=2.30")'
CONNECT_TIMEOUT_S = 5.0
# A local Ray's object store only holds the jobs' small results.
LOCAL_OBJECT_STORE_BYTES = 256 * 2**20


class WorkerLost(RuntimeError):
    """A job's worker process died before the job's outcome came back."""


def ray_available() -> bool:
    try:
        return importlib.util.find_spec("ray") is not None
    except (ImportError, ValueError):  # a broken or blocked install
        return False


def choose_executor(executor: str = "auto", address: str | None = None) -> str:
    """"ray" or "pool" (module docstring); ``InputError`` for Ray asked for
    (``executor="ray"`` or an ``address``) where it is not installed, and for an
    address where nothing answers."""
    checks.choice("executor", executor, EXECUTORS)
    if address is not None and executor == "pool":
        raise InputError("--address is a Ray cluster's: it goes with --executor ray "
                         "(or auto), not pool")
    wants_ray = executor == "ray" or address is not None
    if wants_ray and not ray_available():
        what = f"--address {address}" if address is not None else "--executor ray"
        raise InputError(f"{what} needs Ray, which is not installed: {CLUSTER_HINT}")
    if address is not None:
        _check_reachable(address)
    if executor == "auto":
        return "ray" if ray_available() else "pool"
    return executor


def run_site(site, out_dir, executor: str = "auto", workers: int | None = None,
             address: str | None = None, retries: int = RETRIES,
             compile_cache=True, stream=None) -> dict:
    """Run ``site``'s jobs into ``out_dir``; the site report (``site_report.json``'s
    object). ``workers``: jobs at once (default: the machine's CPUs, or the Ray
    cluster's). ``compile_cache``: JAX's persistent compilation cache, shared by
    the workers: True for ``out_dir/jax_cache``, a folder, or False for none (on a
    cluster, a path each node can write). ``stream``: progress lines (default
    stderr). The pool spawns its processes: a script that calls this needs the
    ``if __name__ == "__main__":`` guard."""
    kind = choose_executor(executor, address)
    if workers is not None and (not isinstance(workers, int) or isinstance(
            workers, bool) or workers < 1):
        raise InputError(f"workers={workers!r} must be a whole number >= 1")
    out = Path(out_dir).resolve()
    report = SiteReport(site, out, stream)
    queue = _queue(site, out, report, _cache_dir(compile_cache, out))
    interrupted = False
    try:
        if queue:
            with _start(kind, workers, address, retries) as ex:
                report.start(ex.name, ex.slots, len(queue))
                _schedule(queue, ex, report, out, retries)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        document = report.finish(interrupted)
    return document


def _cache_dir(compile_cache, out: Path) -> str | None:
    if compile_cache is False or compile_cache is None:
        return None
    return str(out / "jax_cache" if compile_cache is True else
               Path(compile_cache).resolve())


def _queue(site, out: Path, report: SiteReport, cache: str | None) -> list:
    """``(task, digest)`` of each job to run; those an earlier run finished with
    the same digest go into the report as skipped."""
    queue = []
    for shaft, job in site.jobs():
        key = digest(shaft, job)
        previous = read_job(out, job)
        if previous and previous.get("status") == "done" and previous.get(
                "digest") == key:
            report.record(shaft, job, {**previous, "status": "skipped"}, update=False)
        else:
            queue.append((Task(shaft, job, str(job_dir(out, job)), cache), key))
    report.refresh()
    return queue


def _start(kind: str, workers, address, retries):
    if kind == "ray":
        return RayExecutor(workers, address, retries)
    return PoolExecutor(workers or os.cpu_count() or 1)


def _schedule(queue, ex, report: SiteReport, out: Path, retries: int) -> None:
    """Keep ``ex.slots`` jobs in flight, in the site file's order, until every
    job has an outcome."""
    waiting = collections.deque((task, key, 1) for task, key in queue)
    running = {}
    while waiting or running:
        while waiting and len(running) < ex.slots:
            task, key, attempt = waiting.popleft()
            running[ex.submit(task)] = (task, key, attempt)
        for handle in ex.wait(list(running)):
            task, key, attempt = running.pop(handle)
            try:
                outcome = ex.outcome(handle)
            except WorkerLost as exc:
                if not ex.retries_itself and attempt <= retries:
                    waiting.appendleft((task, key, attempt + 1))
                    continue
                outcome = _failed(exc)
            outcome = {**outcome, "digest": key,
                       "attempts": None if ex.retries_itself else attempt}
            write_job(out, task.job, outcome)
            report.record(task.shaft, task.job, outcome, running=len(running),
                          waiting=len(waiting))


def _failed(exc: BaseException) -> dict:
    """The outcome of a job that never reported one."""
    return {"status": "failed", "seconds": None, "result": None,
            "error": one_line(exc), "started": None, "platform": None, "host": None}


class PoolExecutor:
    """Each job in a fresh spawned process of its own, at most ``workers`` at
    once; ``submit``/``wait``/``outcome`` as the scheduler wants them. A process
    that dies loses only its own job, which the scheduler retries
    (``retries_itself`` False); on the way out (Ctrl-C) the running ones are
    terminated."""

    name = "pool"
    retries_itself = False

    def __init__(self, workers: int):
        self.slots = int(workers)
        self._context = multiprocessing.get_context("spawn")
        self._running: set[_Process] = set()

    def submit(self, task: Task) -> _Process:
        job = _Process()
        try:
            payload = pickle.dumps(task)
        except Exception as exc:  # noqa: BLE001 (e.g. a job kind's lambda)
            job.outcome = _failed(exc)
            return job
        job.receive, send = self._context.Pipe(duplex=False)
        job.process = self._context.Process(target=_child, args=(send, payload),
                                            name=f"dshaft batch: {task.job.id}")
        job.process.start()
        send.close()
        self._running.add(job)
        return job

    def wait(self, handles: list) -> list:
        ready = [h for h in handles if h.outcome is not None]
        if ready:
            return ready
        readable = mp_connection.wait([h.receive for h in handles], timeout=WAIT_S)
        return [h for h in handles if h.receive in readable]

    def outcome(self, job: _Process) -> dict:
        if job.outcome is not None:
            return job.outcome
        try:
            found = job.receive.recv()
        except EOFError:  # it died before it sent its outcome
            found = None
        job.receive.close()
        job.process.join()
        self._running.discard(job)
        if found is None:
            raise WorkerLost(f"the worker process died (exit code "
                             f"{job.process.exitcode})")
        return found

    def __enter__(self):
        return self

    def __exit__(self, kind, value, traceback):
        for job in self._running:  # interrupted: what is still running
            job.process.terminate()
            job.process.join()
        self._running.clear()


class _Process:
    """One job's process and the end of its pipe, or its outcome when it never
    started."""

    def __init__(self):
        self.process = self.receive = self.outcome = None


def _child(send, payload: bytes) -> None:
    """A pool process: the task's outcome up the pipe."""
    try:
        task = pickle.loads(payload)
    except Exception as exc:  # noqa: BLE001 (e.g. a job kind it cannot import)
        send.send(_failed(exc))
    else:
        send.send(execute(task))
    send.close()


def _init_ray(ray, workers, address) -> None:
    """A local Ray of ``workers`` CPUs, or a connection to the cluster at
    ``address`` (``InputError`` where none answers)."""
    if address is None:
        ray.init(num_cpus=workers or os.cpu_count(), include_dashboard=False,
                 log_to_driver=False, object_store_memory=LOCAL_OBJECT_STORE_BYTES)
        return
    try:
        ray.init(address=address, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise InputError(f"--address {address}: no Ray cluster could be reached "
                         f"({one_line(exc)}); start one with ray start --head") from None


def _check_reachable(address: str) -> None:
    """A ``HOST:PORT`` address must accept a connection within
    ``CONNECT_TIMEOUT_S`` (Ray itself retries for minutes)."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or "://" in address:
        return  # "auto", ray://...: Ray's own
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise InputError(f"--address {address}: nothing answers there ({exc}); start "
                         "the cluster with ray start --head --port PORT on its head "
                         "node") from None


class RayExecutor:
    """Jobs as Ray tasks (module docstring). ``retries_itself`` True: Ray re-runs a
    task whose worker died, ``retries`` times."""

    name = "ray"
    retries_itself = True

    def __init__(self, workers, address, retries: int):
        import ray

        self.ray = ray
        self._owned = not ray.is_initialized()
        if self._owned:
            _init_ray(ray, workers, address)
        resources = ray.cluster_resources()
        self.gpus = int(resources.get("GPU", 0))
        self.slots = int(workers or max(1, int(resources.get("CPU", 1))))
        self._task = ray.remote(max_retries=retries, max_calls=1)(execute)
        self._refs = []

    def submit(self, task: Task):
        handler = task.job.handler
        gpu = self.gpus > 0 and handler.is_3d(task.shaft, task.job)
        ref = self._task.options(num_cpus=handler.cpus, num_gpus=1 if gpu else 0
                                 ).remote(dataclasses.replace(task, gpu=gpu))
        self._refs.append(ref)
        return ref

    def wait(self, handles: list) -> list:
        done, _ = self.ray.wait(handles, num_returns=1, timeout=WAIT_S)
        return done

    def outcome(self, ref) -> dict:
        self._refs.remove(ref)
        errors = self.ray.exceptions
        try:
            return self.ray.get(ref)
        except (errors.WorkerCrashedError, errors.NodeDiedError,
                errors.ObjectLostError) as exc:  # after Ray's own retries
            raise WorkerLost(one_line(exc)) from None
        except errors.RayError as exc:  # e.g. a job kind the worker cannot import
            return _failed(exc)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, traceback):
        for ref in self._refs:  # interrupted: what is still running
            self.ray.cancel(ref, force=True)
        if self._owned:
            self.ray.shutdown()
