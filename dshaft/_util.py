"""Small helpers every layer uses: the working dtype, casting, concrete values.

A leaf module: it imports nothing from dshaft but the error types.
"""

from __future__ import annotations

import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.errors import InputError

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))

DTYPES = {"float32": jnp.float32, "float64": jnp.float64}


def working_dtype(dtype=None):
    """The float dtype a run works in: ``dtype`` when given (a numpy/jax dtype or
    "float32"/"float64"), else float64 when ``jax_enable_x64`` is on and float32
    otherwise. Only the public entry points (``dshaft.run``, ``dshaft.relax``, the
    CLI, calibration's fits) call this with ``None``; below them the dtype is an
    argument."""
    if dtype is None:
        return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    if isinstance(dtype, str):
        if dtype not in DTYPES:
            raise InputError(f"dtype={dtype!r} must be 'float32' or 'float64'")
        dtype = DTYPES[dtype]
    dtype = jnp.dtype(dtype)
    if dtype == jnp.float64 and not jax.config.jax_enable_x64:
        raise InputError(
            "dtype=float64 needs jax_enable_x64: call "
            "jax.config.update('jax_enable_x64', True) before building arrays")
    return dtype.type


def cast(tree, dtype):
    """Floating numpy and (concrete) jax leaves and Python floats of ``tree`` as
    ``dtype`` jax arrays; other numpy arrays as jax arrays; everything else
    (tracers included) as is. (A scene model's engine params are jax arrays.)"""

    def one(x):
        if isinstance(x, jax.core.Tracer):
            return x
        if isinstance(x, (np.ndarray, np.floating, float)):
            # Converted on the host and put on the device as is: no compiled
            # conversion per array shape.
            x = np.asarray(x)
            return jax.device_put(x.astype(dtype) if np.issubdtype(x.dtype, np.floating)
                                  else x)
        if isinstance(x, jax.Array):
            if jnp.issubdtype(jnp.result_type(x), jnp.floating):
                return jnp.asarray(x, dtype)
            return jnp.asarray(x)
        return x

    return jax.tree_util.tree_map(one, tree)


def concrete(x):
    """The numeric value of ``x`` as float64 numpy, or None under ``jit`` (an
    abstract tracer has no value).

    Under ``jax.grad`` outside ``jit`` the value is read through
    ``jax.lax.stop_gradient``, which drops the tangent and returns the primal array:
    the host loop of ``dshaft.run`` checks time steps and NaNs on it."""
    if isinstance(x, jax.core.Tracer):
        x = jax.lax.stop_gradient(x)
    try:
        return np.asarray(x, dtype=np.float64)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def caller_stacklevel() -> int:
    """The ``stacklevel`` for ``warnings.warn`` that points at the first frame outside
    the dshaft package (the user's call), however deep inside dshaft it is raised."""
    frame, level = sys._getframe(1), 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(
            _PACKAGE_DIR):
        frame, level = frame.f_back, level + 1
    return level
