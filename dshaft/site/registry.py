"""The site-job kinds there are: the core's (``dshaft.site.builtin``) and those of
the packages beside it, through the entry-point group ``dshaft.site_jobs`` (a
sequence of ``dshaft.site.jobs.JobKind``): inverse adds ``sonic_echo`` and
``tip``, calibration adds ``calibration``. The core never imports them by name.
"""

from __future__ import annotations

from dshaft import plugins
from dshaft.errors import InputError
from dshaft.site import builtin
from dshaft.site.jobs import JobKind

ENTRY_POINT_GROUP = "dshaft.site_jobs"


def kinds() -> dict[str, JobKind]:
    """name -> ``JobKind`` of the core's kinds and every installed package's (one
    whose entry point does not load is an error naming it)."""
    found = {kind.name: kind for kind in builtin.KINDS}
    for ep, listed in plugins.load(ENTRY_POINT_GROUP):
        if isinstance(listed, Exception):
            raise InputError(f"the site-job entry point {ep.name} = {ep.value!r} "
                             f"does not load ({type(listed).__name__}: {listed})")
        for kind in listed:
            found[kind.name] = kind
    return found
