"""Where ``dshaft validate`` finds its cases: a list of ``Producer`` records.

The core's producers (``mechanics``, ``contacts``, ``thermal``, ``pile``,
``shaft``, ``curing``, ``structures``) are listed here; packages installed beside dshaft (calibration, later inverse) declare theirs as
an entry point in the group ``dshaft.validation`` naming a list of producers, e.g. in
their ``pyproject.toml``::

    [project.entry-points."dshaft.validation"]
    calibration = "calibration.validation:PRODUCERS"

so that the core never imports them by name. ``Producer`` itself lives in the leaf
``dshaft.validation.case``, which the case modules import.
"""

from __future__ import annotations

from dshaft import plugins
from dshaft.validation import (contacts, curing, mechanics, pile, shaft, structures,
                               thermal)
from dshaft.validation.case import Producer

GROUP = "dshaft.validation"
CORE: tuple[Producer, ...] = tuple(mechanics.PRODUCERS + contacts.PRODUCERS
                                   + thermal.PRODUCERS + pile.PRODUCERS
                                   + shaft.PRODUCERS + curing.PRODUCERS
                                   + structures.PRODUCERS)


def installed() -> list[Producer]:
    """The producers of installed packages, in the order of their entry-point names.

    An entry point installed twice (an editable and a regular install) counts once.
    An entry point that fails to import, or names something other than a list of
    ``Producer``, raises ImportError / TypeError naming it.
    """
    found = []
    for ep, listed in plugins.load(GROUP):
        if isinstance(listed, ImportError):
            raise ImportError(f"entry point {ep.name} = {ep.value!r} in group "
                              f"{GROUP!r} does not import: {listed}") from listed
        if isinstance(listed, Exception):
            raise listed
        if not all(isinstance(p, Producer) for p in listed):
            raise TypeError(f"entry point {ep.name} = {ep.value!r} in group {GROUP!r} "
                            "must be a list of dshaft.validation.case.Producer")
        found.extend(listed)
    return found


def producers() -> list[Producer]:
    """The core's producers, then each installed package's."""
    return list(CORE) + installed()
