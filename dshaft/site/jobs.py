"""Job kinds of a site batch (``dshaft batch``) and the worker's entry, ``execute``.

A kind is a ``JobKind``: ``run(shaft, job, out_dir) -> dict``, a JSON-able summary
of the result (its optional keys ``headline``, a one-line verdict, ``profiles``,
``[{"label", "depth", "value", "low", "high"}]`` of a section ratio against depth
(m, 1), and ``bands``, ``[{"label", "top", "bottom"}]`` (m), are what the site's
summary page draws); the ``options`` a site file may give it; which of the
shaft's ``records`` it reads; whether it is 3-D (``three_d(shaft, job)``: a GPU
helps, where there is one); an eager ``check(shaft, job)``, run when the site
file is read; and how many CPUs it asks for.

``dshaft.site.registry.kinds()`` lists them: the core's (``forward``,
``curing``, in ``dshaft.site.builtin``) and those packages beside the core add
through the entry-point group ``dshaft.site_jobs``.

``execute(task)`` runs one job in a worker process (a Ray task or a process of
the pool) and never raises for the job's own failure: the outcome's ``error`` is
``"ExceptionType: message"`` on one line.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

OPTION_TYPES = ("float", "int", "bool", "str", "floats", "path", "table")
# Every compile is worth keeping: a site's workers compile the same programs
# (an inversion's stages) again and again, most of them under JAX's 1 s default.
CACHE_MIN_COMPILE_S = 0.0


@dataclasses.dataclass(frozen=True)
class Option:
    """A key a job's table may hold: its ``type`` (one of ``OPTION_TYPES``; a
    ``path`` is relative to the site file and must exist), default, the values
    it may take (``choices``) and what it is (``help``, with its unit)."""

    name: str
    type: str
    default: Any = None
    required: bool = False
    choices: tuple = ()
    help: str = ""


@dataclasses.dataclass(frozen=True)
class JobKind:
    """One kind of job (see the module docstring)."""

    name: str
    run: Callable[..., dict]
    options: tuple[Option, ...] = ()
    records: str | None = None
    three_d: Callable[..., bool] | None = None
    check: Callable[..., None] | None = None
    cpus: int = 1
    help: str = ""

    def is_3d(self, shaft, job) -> bool:
        return bool(self.three_d(shaft, job)) if self.three_d is not None else False


def always_3d(shaft, job) -> bool:
    """``JobKind.three_d`` of a kind whose every job runs a lattice."""
    return True


@dataclasses.dataclass(frozen=True)
class Task:
    """What a worker needs to run one job: the shaft and the job (``dshaft.site.
    spec``), the folder for the job's files, the folder of JAX's persistent
    compilation cache (None: no cache) and whether it was given a GPU."""

    shaft: Any
    job: Any
    job_dir: str
    cache_dir: str | None = None
    gpu: bool = False


def execute(task: Task) -> dict:
    """Run ``task`` here: ``{"status": "done" | "failed", "seconds", "result",
    "error", "started" (s since the epoch), "platform", "host"}``. x64 is on; a task without a GPU works on the
    CPU (so that workers sharing a machine do not each claim its GPU)."""
    platform = _configure_jax(task)
    started, start = time.time(), time.perf_counter()
    try:
        job_dir = Path(task.job_dir)
        job_dir.mkdir(parents=True, exist_ok=True)
        result = task.job.handler.run(task.shaft, task.job, job_dir)
        if not isinstance(result, dict):
            raise TypeError(f"the {task.job.kind!r} job returned a "
                            f"{type(result).__name__}, not a dict")
        status, error, result = "done", None, plain(result)
    except Exception as exc:  # noqa: BLE001 (a job's failure is its outcome)
        status, error, result = "failed", one_line(exc), None
    return {"status": status, "seconds": time.perf_counter() - start,
            "result": result, "error": error, "started": started,
            "platform": platform, "host": socket.gethostname()}


def _configure_jax(task: Task) -> str:
    """x64, the platform and the compilation cache of this worker; the platform
    JAX runs on. A worker that has already computed keeps its platform."""
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", None if task.gpu else "cpu")
    if task.cache_dir is not None:
        Path(task.cache_dir).mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(task.cache_dir))
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          CACHE_MIN_COMPILE_S)
    return jax.default_backend()


def one_line(exc: BaseException) -> str:
    """``"ExceptionType: message"`` on one line."""
    message = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


def plain(value):
    """``value`` as strict JSON types: numpy scalars and arrays as numbers and
    lists, tuples as lists, NaN and infinities as None."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return plain(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if hasattr(value, "__array__") and np.ndim(value) >= 0:
        return plain(np.asarray(value))
    raise TypeError(f"a job result holds a {type(value).__name__}, which is not JSON")


def series(depth, value, low=None, high=None, label: str = "", points: int = 120):
    """A ``profiles`` item: ``depth`` (m) and ``value`` (and its band) thinned to
    at most ``points`` samples."""
    depth = np.asarray(depth, float)
    step = max(1, math.ceil(depth.size / points))
    pick = slice(None, None, step)

    def thin(x):
        return None if x is None else np.asarray(x, float)[pick].tolist()

    return {"label": label, "depth": thin(depth), "value": thin(value),
            "low": thin(low), "high": thin(high)}
