"""Where ``dshaft validate`` finds its cases.

The core's producers are listed here; packages installed beside dshaft (calibration,
later inverse) declare theirs as an entry point in the group ``dshaft.validation``,
an object that is a list of producers, so the core never imports them by name.
"""

from __future__ import annotations

from importlib.metadata import entry_points

from dshaft.validation import contacts, mechanics, thermal

GROUP = "dshaft.validation"
CORE = (mechanics.PRODUCERS + contacts.PRODUCERS + thermal.PRODUCERS)


def producers() -> list:
    """The core's producers, then each installed package's."""
    found = list(CORE)
    for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name):
        found.extend(ep.load())
    return found
