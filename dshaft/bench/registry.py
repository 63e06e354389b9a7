"""Where ``dshaft bench`` finds its sections.

A section is a ``Section(key, title, run)``; ``run(quick)`` returns a list of rows
(dicts) or a result dict (``method``, ``rows``, named sub-tables). The key says where
the result goes in the report (and in ``--json``):

- ``"1"`` .. ``"6"``: the core's numbered sections;
- ``"PARENT.NAME"``: a sub-table ``NAME`` of section ``PARENT``, run with it, stored
  as ``results[PARENT][NAME] = {"results": run(quick)}`` (the thermal node rates are
  ``"1.thermal"``; calibration declares ``"1.calibration"``);
- any other key: a section of its own, after the core's.

Packages installed beside dshaft (calibration, later inverse) declare theirs as an
entry point in the group ``dshaft.bench`` naming a list of ``Section``; the core
never imports them by name.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import NamedTuple

from dshaft import plugins
from dshaft.bench import (
    accuracy,
    comparison,
    curing,
    gradient,
    granular,
    pile,
    precision,
    setup,
    shaft,
    sharding,
    specialisation,
    thermal,
    throughput,
)

GROUP = "dshaft.bench"


class Section(NamedTuple):
    """One bench section (see the module docstring for ``key``)."""

    key: str
    title: str
    run: Callable[[bool], dict | list]


def installed() -> list[Section]:
    """Every installed package's sections, in entry-point name order.

    An entry point that does not load becomes a section that fails with the reason
    (it is declared, so it is meant to run: that is not a skip)."""
    found: list[Section] = []
    for ep, listed in plugins.load(GROUP):
        if isinstance(listed, Exception):  # report the broken plugin, run the others
            found.append(Section(ep.name, f"{ep.name} (entry point {ep.value})",
                                 _raiser(f"{type(listed).__name__}: {listed}")))
        else:
            found.extend(listed)
    return found


def _raiser(message: str) -> Callable[[bool], dict | list]:
    def run(quick: bool) -> dict | list:
        raise ImportError(message)

    return run


def sections(sizes: Sequence[int] | None = None) -> list[Section]:
    """The core's sections, then every installed package's.

    ``sizes``: particle counts of the throughput section (default: 4000 in --quick,
    else 4000, 32000, 256000)."""
    return core_sections(sizes) + installed()


def core_sections(sizes: Sequence[int] | None = None) -> list[Section]:
    """The core's sections in report order."""
    return [
        Section("1", "Throughput", functools.partial(throughput.section, sizes=sizes)),
        Section("1.thermal", "thermal node-steps/s", thermal.thermal_benchmarks),
        Section("2", "Peers in the same run", comparison.section),
        Section("3", "Run time against error", accuracy.section),
        Section("3.thermal_slab", "thermal slab against its Fourier series",
                thermal.thermal_accuracy),
        Section("4", "Gradient cost", gradient.section),
        Section("5", "Scene specialisation", specialisation.section),
        Section("6", "float32 accuracy (displacement storage)", precision.section),
        Section("pile_1d", "1-D sonic-echo rod: run time and error", pile.section),
        Section("shaft_wave", "3-D shaft in soil: wave run and gradient cost",
                shaft.section),
        Section("granular", "Unbonded grains: neighbour list and step against N",
                granular.section),
        Section("setup", "Setup time against N (time step, compiles) beside a "
                "1000-step run", setup.section),
        Section("sharding", "One lattice across 1, 2, 4 host devices: weak and "
                "strong scaling, communication", sharding.section),
        Section("curing", "Curing stress: coupled 7-day runs, gradient cost, mix "
                "table against the 20 C rule", curing.section),
    ]
