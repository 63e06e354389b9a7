"""What runs return, and the host side of a chunked run (a leaf module).

``Result`` is what ``dshaft.run`` returns for every kind of scene; ``FinalState``
and ``ThermalFinal`` are its ``final`` for mechanics and thermal scenes. ``HostLoop``
is the progress bar and Ctrl-C handling that both drivers share. Nothing here
imports a driver, so drivers, ``io`` and ``thermal`` can all import it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from dshaft import io


@dataclasses.dataclass
class FinalState:
    """The last state of a mechanics run, with absolute positions (``position``,
    (N, 3), m) and the full ``MechState`` as ``state``."""

    position: Any
    velocity: Any
    displacement: Any
    angular_velocity: Any
    bond_intact: Any
    time: Any
    state: Any


@dataclasses.dataclass
class ThermalFinal:
    """Last state: ``temperature`` (N,) degC, ``hydration`` (N,), ``position`` (N, 3) m
    of the modelled nodes (flat C order of the grid), ``state`` the full grid state."""

    temperature: Any
    hydration: Any
    position: Any
    state: Any


@dataclasses.dataclass
class Result:
    """What ``dshaft.run`` recorded.

    times: (n_samples,) s. receivers[q]: (n_samples, n_receivers, 3) for each
    requested quantity q. energy[k]: (n_samples,) J for the recorded terms (kinetic,
    rotational, elastic, gravitational, dissipated, external, total by default).
    probes: thermal probes (thermal scenes). final: ``FinalState`` or
    ``ThermalFinal``. dt: time step, s. critical_dt: s. summary: scalars describing
    the run (``backend`` names the force kernel and time loop of a mechanics run,
    ``backend_reason`` why a scene is not on the fast path). interrupted: stopped
    early by Ctrl-C
    (or kept after a failure). fields: a run's own arrays, {group: {name: (array,
    unit)}} (a curing run's crack list and cracking index), saved under
    ``/fields``.
    """

    times: Any
    receivers: dict
    energy: dict
    final: Any
    dt: float
    critical_dt: float
    scene: Any
    receiver_nodes: dict
    probes: dict = dataclasses.field(default_factory=dict)
    summary: dict = dataclasses.field(default_factory=dict)
    interrupted: bool = False
    fields: dict = dataclasses.field(default_factory=dict)

    def save(self, path) -> None:
        """Write the result to HDF5 (layout in ``dshaft.io``)."""
        io.save_result(self, path)


class HostLoop:
    """The host side of a chunked run: an optional progress bar, and Ctrl-C.

    ``with HostLoop(progress, total) as loop: ... loop.update(n)``; a
    KeyboardInterrupt inside the block ends it quietly with ``loop.interrupted``
    set, so that the caller keeps (and saves) what was recorded.
    """

    def __init__(self, enabled: bool, total: int):
        self.interrupted = False
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="sample")

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self.bar is not None:
            self.bar.close()
        if exc_type is KeyboardInterrupt:
            self.interrupted = True
            return True
        return False
