"""Site batches (``dshaft batch SITE.toml``): the shafts of a site, the jobs to run
on each (sonic-echo and TIP inversions, forward runs, curing checks,
calibrations), run on Ray or in a local process pool with the same results.

``read_site(path)`` parses and checks a site file (``dshaft.site.spec``);
``run_site(site, out_dir, executor, workers, address)`` runs it
(``dshaft.site.runner``), each job writing its result file as it finishes, a
rerun skipping finished jobs; ``DIR/site_report.json`` and the summary page are
``dshaft.site.report``'s and ``dshaft.site.summary``'s. Job kinds are
``dshaft.site.jobs.JobKind``s (``kinds()``): the core's in ``dshaft.site.builtin``,
the rest from the entry-point group ``dshaft.site_jobs``.
"""

from dshaft.site.jobs import JobKind, Option
from dshaft.site.registry import kinds
from dshaft.site.runner import EXECUTORS, choose_executor, run_site
from dshaft.site.spec import Job, Shaft, Site, read_site

__all__ = ["EXECUTORS", "Job", "JobKind", "Option", "Shaft", "Site", "choose_executor",
           "kinds", "read_site", "run_site"]
