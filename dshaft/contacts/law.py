"""What a contact law provides (the protocol every module in ``dshaft.contacts`` fills).

A law is a ``ContactLaw`` record: its parameters (``dshaft.params.Param``), the
per-slot history it keeps, the single-pair kernel (lifted with ``vmap`` by
``dshaft.contacts.unbonded``) and, for the critical time step, the stiffness each
pair can reach. Adding a law is one module that builds a ``ContactLaw`` plus one
line in ``dshaft.contacts.LAWS``.
"""

from __future__ import annotations

from typing import Callable, NamedTuple


class ContactLaw(NamedTuple):
    """An unbonded contact law.

    name: the ``contact=`` name in builders and configs.
    params: tuple of ``Param`` (the scene's ``params`` keys the law reads).
    init_history: ``(shape, dtype) -> dict`` of per-slot history arrays.
    pair: ``(params, geom, history, dt, friction, shear_on) -> (force on i (3,),
      tangential part (3,), new history, dissipated J, stored J)`` for one pair
      (``geom``: ``dshaft.contacts.kinematics.PairGeometry``).
    pair_stiffness: host-side ``(config, params, i, j, mass, velocity) -> (kn, ks)``,
      (P,) arrays of the normal and tangential stiffness (N/m) each candidate pair
      ``i, j`` can reach in this scene, for ``dshaft.mechanics.timestep``.
    """

    name: str
    params: tuple
    init_history: Callable
    pair: Callable
    pair_stiffness: Callable
