"""The one time-loop driver: ``lax.scan`` with an observe hook and checkpointing.

``rollout(loop, observe, params, state, n_samples, sample_every, dt)`` runs
``n_samples * sample_every`` steps of ``loop.step`` and records
``observe(params, state)`` after each block of ``sample_every`` steps. ``loop`` is a
``Simulator`` (``dshaft.mechanics.simulator``) or a ``Loop``: the scan carries
whatever ``loop.pack`` returns (the stencil's sub-lattice arrays, say) and
``loop.unpack`` turns it back for each observation and at the end. Under
``jax.grad`` each block is split into ``jax.checkpoint``-ed chunks of about
sqrt(steps), so that memory grows like the square root of the number of steps
(the classic two-level scheme of Griewank's checkpointing).
"""

from __future__ import annotations

import functools
import math
from typing import Callable, NamedTuple

import jax


def _identity(params, state):
    return state


class Loop(NamedTuple):
    """A bare step function as a rollout loop (no change of layout)."""

    step: Callable  # (params, state, dt) -> state
    pack: Callable = _identity
    unpack: Callable = _identity


def repeat(step, params, state, dt, n: int):
    """``n`` steps of ``step(params, state, dt)``; chunks of ~sqrt(n), each
    rematerialised on the backward pass."""
    if n == 0:
        return state

    def body(s, _):
        return step(params, s, dt), None

    if n <= 16:
        return jax.lax.scan(body, state, None, length=n)[0]
    chunk = int(math.isqrt(n))
    n_chunks, rest = divmod(n, chunk)

    @jax.checkpoint
    def run_chunk(s, _):
        return jax.lax.scan(body, s, None, length=chunk)[0], None

    state = jax.lax.scan(run_chunk, state, None, length=n_chunks)[0]
    if rest:
        state = jax.lax.scan(body, state, None, length=rest)[0]
    return state


def rollout(loop, observe, params, state, n_samples: int, sample_every: int, dt,
            keep_inner: bool = False):
    """(final state, stacked observations with leading axis n_samples).

    ``keep_inner`` returns the loop's carry (its own layout) as a third output: a
    jitted caller that returns it too (and drops it) runs the loop 15-20 % faster on
    the stencil path, because XLA then places the loop's buffers apart from the
    temporaries (measured on a 32k block; the loop bodies compile identically
    either way).
    """

    def sample(s, _):
        s = repeat(loop.step, params, s, dt, sample_every)
        return s, observe(params, loop.unpack(params, s))

    if n_samples > 1:
        # Keep only the sample boundaries; with one sample this outer level would
        # just recompute the whole forward pass once more under jax.grad.
        sample = jax.checkpoint(sample)
    inner, obs = jax.lax.scan(sample, loop.pack(params, state), None, length=n_samples)
    final = loop.unpack(params, inner)
    return (final, obs, inner) if keep_inner else (final, obs)


class CountedJit:
    """``jax.jit(fn)`` that counts how often it was traced (compiled) in
    ``traces``: the count is a Python side effect, which runs only while tracing.
    For the compiles-once tests of every compiled loop."""

    def __init__(self, fn):
        self.traces = 0

        def counted(*args):
            self.traces += 1
            return fn(*args)

        self._jitted = jax.jit(counted)

    def __call__(self, *args):
        return self._jitted(*args)

    def lower(self, *args):
        return self._jitted.lower(*args)


class CompiledRollout:
    """A jitted rollout for fixed sizes: ``(params, state, dt) -> (final state,
    observations)``. ``traces`` counts how often it was traced (``CountedJit``);
    ``lower`` lowers it like ``jax.jit``'s."""

    def __init__(self, loop, observe, n_samples: int, sample_every: int):
        self._fn = CountedJit(lambda params, state, dt: rollout(
            loop, observe, params, state, n_samples, sample_every, dt, keep_inner=True))

    @property
    def traces(self) -> int:
        return self._fn.traces

    def __call__(self, params, state, dt):
        final, obs, _ = self._fn(params, state, dt)
        return final, obs

    def lower(self, params, state, dt):
        return self._fn.lower(params, state, dt)


@functools.lru_cache(maxsize=128)
def compiled_rollout(loop, observe, n_samples: int, sample_every: int) -> CompiledRollout:
    """The ``CompiledRollout`` of a loop and observer (both cached objects, so
    that equal requests share one compiled program)."""
    return CompiledRollout(loop, observe, n_samples, sample_every)
