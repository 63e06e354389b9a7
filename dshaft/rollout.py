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


def _stepper(step):
    """(pack, step, unpack) of a ``dshaft.packed.Stepper``, or identities."""
    if hasattr(step, "pack"):
        return step.pack, step.step, step.unpack
    return (lambda p, s: s), step, (lambda p, s: s)


def rollout(step, observe, params, state, n_samples: int, sample_every: int, dt,
            keep_inner: bool = False):
    """(final state, stacked observations with leading axis n_samples).

    ``step`` is a step function or a ``dshaft.packed.Stepper``: then the loop carries
    its packed state, unpacked for each observation and at the end. ``keep_inner``
    returns that carry as a third output: a jitted caller that returns it too (and
    drops it) runs the loop 15-20 % faster on the stencil path, because XLA then
    places the loop's buffers apart from the temporaries (measured on a 32k block;
    the loop bodies compile identically either way).
    """
    pack, inner_step, unpack = _stepper(step)

    def sample(s, _):
        s = _repeat(inner_step, params, s, dt, sample_every)
        return s, observe(params, unpack(params, s))

    if n_samples > 1:
        # Keep only the sample boundaries; with one sample this outer level would
        # just recompute the whole forward pass once more under jax.grad.
        sample = jax.checkpoint(sample)
    inner, obs = jax.lax.scan(sample, pack(params, state), None, length=n_samples)
    final = unpack(params, inner)
    return (final, obs, inner) if keep_inner else (final, obs)


@functools.lru_cache(maxsize=128)
def compiled_rollout(step, observe, n_samples: int, sample_every: int):
    """A jitted rollout for fixed sizes, (params, state, dt) -> (final state,
    observations); ``step``/``observe`` must be cached callables."""

    def run(params, state, dt):
        return rollout(step, observe, params, state, n_samples, sample_every, dt,
                       keep_inner=True)

    jitted = jax.jit(run)

    def call(params, state, dt):
        final, obs, _ = jitted(params, state, dt)
        return final, obs

    call._cache_size = jitted._cache_size  # for the compile-once tests
    call.lower = jitted.lower
    return call
