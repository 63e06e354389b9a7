"""Tests run with jax_enable_x64 on, so that float64 is available; the working dtype
of a run is an explicit argument (``dtype=``), and tests that hold in both
precisions take the ``precision`` fixture and pass it on. The ``sphere_scene``
fixture builds free-form sphere scenes for the contact tests."""

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_code():
    """Drop JAX's compiled executables after each test file. Each one keeps its own
    memory maps, and the whole suite in one process otherwise passes the kernel's
    ``vm.max_map_count`` (65530): XLA then crashes (SIGSEGV) in a later compile."""
    yield
    jax.clear_caches()


@pytest.fixture(params=["float64", "float32"])
def precision(request) -> str:
    """The dtype name a test runs in: pass it as ``dtype=precision``."""
    return request.param


@pytest.fixture
def sphere_scene():
    """``sphere_scene(reference, velocity=None, *, radius, ...)``: see ``_spheres``."""
    return _spheres


def _spheres(reference, velocity=None, *, radius, contact="hertz", friction=None,
             fixed=None, bonds=(), capacity=0, **values):
    """Free-form spheres built straight from ``MechConfig`` (no builder), for tests of
    the contact laws and the unbonded driver on arrangements no builder makes.

    ``radius``: scalar or (N,) m. ``friction``: Coulomb coefficient, or None for no
    tangential forces (with a coefficient, shear, rotations and the cap are on).
    ``bonds``: (i, j) pairs, whose spheres then never touch as contacts.
    ``values``: the params (``mass`` at least), the schema's defaults elsewhere;
    ``gravity`` > 0 switches gravity on."""
    from dshaft.mechanics.config import MechConfig, initial_state
    from dshaft.mechanics.terms import scene_params
    from dshaft.scene import Scene

    reference = np.asarray(reference, float)
    n = len(reference)
    pairs = np.asarray(bonds, np.int64).reshape(-1, 2)
    shear = friction is not None
    config = MechConfig(
        builder="test",
        builder_args=(),
        reference=reference,
        radius=np.broadcast_to(np.asarray(radius, float), (n,)).copy(),
        fixed=np.zeros(n, bool) if fixed is None else np.asarray(fixed, bool),
        bond_i=pairs[:, 0],
        bond_j=pairs[:, 1],
        bond_vector=reference[pairs[:, 1]] - reference[pairs[:, 0]],
        contact=contact,
        shear=shear,
        rotations=shear,
        friction=shear,
        gravity=values.get("gravity", 0.0) > 0,
        neighbour_capacity=capacity,
    )
    params = scene_params(friction=friction or 0.0, **values)
    state = initial_state(n, len(pairs), velocity, shear=False, rotations=shear)
    return Scene(config, params, state)
