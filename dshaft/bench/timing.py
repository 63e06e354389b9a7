"""The bench's one timing rule, and the memory of a compiled program.

Every timed number of ``dshaft bench`` comes from ``best_of``: wall-clock time
(``time.perf_counter``) of a call whose outputs are waited for
(``jax.block_until_ready``), the best of ``repeats`` calls after one untimed
warm-up call (compilation, caches) unless the measurement is meant to include
them. The best, not the mean: this shared machine's speed wanders by tens of per
cent from one second to the next (noisy neighbours), and the best of a few runs is
the figure that repeats.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax


class Timing(NamedTuple):
    """``seconds``: the best wall time of the timed calls; ``output``: what the last
    call returned."""

    seconds: float
    output: Any


def best_of(fn: Callable, args: tuple = (), repeats: int = 1,
            warmup: bool = True) -> Timing:
    """Best wall time (s) of ``fn(*args)`` over ``repeats`` calls, each waited for
    with ``jax.block_until_ready``, after one untimed warm-up call unless
    ``warmup`` is False (for timings that include compilation, or code that does
    its own set-up)."""
    if repeats < 1:
        raise ValueError(f"repeats={repeats} must be at least 1")
    out = jax.block_until_ready(fn(*args)) if warmup else None
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return Timing(best, out)


def memory_mb(compiled) -> float | None:
    """XLA's buffers of a compiled program, MiB: arguments + outputs + temporaries
    less aliased buffers (``Compiled.memory_analysis``), what the executable holds
    at its peak; None where the backend does not report it."""
    try:
        m = compiled.memory_analysis()
        size = (m.argument_size_in_bytes + m.output_size_in_bytes
                + m.temp_size_in_bytes - m.alias_size_in_bytes)
    except Exception:  # not every backend reports it
        return None
    return int(size) / 2**20 or None
