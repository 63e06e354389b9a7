"""The one time-loop driver: ``lax.scan`` with an observe hook and checkpointing.

``rollout(step, observe, params, state, n_samples, sample_every, dt)`` runs
``n_samples * sample_every`` steps and records ``observe(params, state)`` after each
block of ``sample_every`` steps. Under ``jax.grad`` the block is split into
``jax.checkpoint``-ed chunks of about sqrt(steps) so that memory grows like the square
root of the number of steps rather than linearly (the classic two-level scheme of
Griewank's checkpointing).
"""

from __future__ import annotations

import functools
import math

import jax


def _repeat(step, params, state, dt, n: int):
    """``n`` steps; chunks of ~sqrt(n), each rematerialised on the backward pass.

    ``step`` is a step function or a ``dshaft.packed.Stepper``, whose steps run on
    its packed state (converted once at each end of the ``n`` steps)."""
    if n == 0:
        return state
    if hasattr(step, "pack"):
        inner = _repeat(step.step, params, step.pack(params, state), dt, n)
        # Without the barrier XLA fuses the conversion back into the loop's output
        # and the loop runs 15 % slower.
        return step.unpack(params, jax.lax.optimization_barrier(inner))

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


def rollout(step, observe, params, state, n_samples: int, sample_every: int, dt):
    """(final state, stacked observations with leading axis n_samples); ``step`` as in
    ``_repeat``."""

    def sample(s, _):
        s = _repeat(step, params, s, dt, sample_every)
        return s, observe(params, s)

    if n_samples > 1:
        # Keep only the sample boundaries; with one sample this outer level would
        # just recompute the whole forward pass once more under jax.grad.
        sample = jax.checkpoint(sample)
    return jax.lax.scan(sample, state, None, length=n_samples)


@functools.lru_cache(maxsize=128)
def compiled_rollout(step, observe, n_samples: int, sample_every: int):
    """A jitted rollout for fixed sizes; ``step``/``observe`` must be cached callables."""

    def run(params, state, dt):
        return rollout(step, observe, params, state, n_samples, sample_every, dt)

    return jax.jit(run)
