"""Sonic-echo (pulse-echo, ASTM D5882) and impulse-response inversion: head
records to defects, length and wave speed, with credible intervals.

``invert(record, shaft=ShaftPrior(...), model="1d", max_defects=3)``:

1. Each record's first arrival gives the pulse's onset and width (``inverse.
   records.first_arrival``); the records are checked against the longest
   plausible toe echo (``2 L_hi / c_lo``) and the pulse's sampling.
2. Order 0 (no defect): a scan of travel times (48 wave speeds over the prior's
   range at the as-built length) and four toe impedances on records low-passed
   by a Gaussian of half the pulse width (one vmapped batch of forward runs);
   the ``starts`` best at distinct travel times go to L-BFGS on the low-passed
   records, then Levenberg-Marquardt on the raw records (continuation against
   cycle skipping: the low-passed misfit has one basin per toe echo, not one per
   pulse wiggle).
3. Order k from order k - 1: every depth on a grid of a quarter metre, down to
   a quarter pulse length above the toe (``fitting.TOE_GUARD``: nearer, a
   defect's echo merges with the toe's, and would fit the toe's model error), is
   tried as the top of a new 0.5 m neck (area ratio 0.8) or bulge (1.25) on the
   order k - 1 optimum (one batch); the ``starts`` best, at distinct depths, are
   refined by Levenberg-Marquardt on all unknowns.
4. Each order's Laplace posterior and evidence (``inverse.laplace``: blockwise,
   correlated residuals, a model-error floor of ``fitting.MODEL_ERROR`` of the
   record's local amplitude, the noise model taken self-consistently from the
   chosen order's residual); the order of highest evidence is reported. The
   verdict is "defect" when its Bayes factor over the intact model exceeds
   ``STRONG`` (e^3, "strong" on Kass & Raftery's scale), "inconclusive" when a
   defect model wins by less, or when the intact model wins but no toe echo
   stands above the noise, and "intact" otherwise.
5. Without a toe echo above the noise (removing the fitted toe raises the
   effective chi-square by less than 9), the length and wave speed are the
   prior's, and depths are the fitted travel times at the prior's speeds.

The soil is part of the fit: the Novak spring and dashpot scales, and each
prior layer's shear-wave speed (with one prior layer, each quarter of the
length's): a change of soil reflects like a change of section, and a fit that
could not move the soil reports it as defects.

Intervals are the 5th and 95th percentiles of Laplace posterior draws pushed
through the bounded transforms. A 1-D rod sees only impedance: a neck, an
inclusion and a void of the same section are the same reflector, so a reduction
is reported as ``neck`` (``soft_toe`` when it reaches the toe), an increase as
``bulge``.
"""

from __future__ import annotations

import time

from dshaft import checks
from dshaft.errors import InputError
from inverse import shaft3d
from inverse.fitting import STRONG, Fit  # noqa: F401 (STRONG: the verdict's threshold)
from inverse.prior import ShaftPrior
from inverse.profile import REGULARISERS, impedance_profile
from inverse.records import Record
from inverse.report import Report

MODELS = ("1d", "3d")


def invert(record, shaft: ShaftPrior, model: str = "1d", max_defects: int = 3, *,
           starts: int = 6, iterations: int = 40, progress: bool = False,
           sensor_radius=None, seed: int = 0, profile: str | None = None,
           profile_weight: float = 2.0) -> Report:
    """Invert one ``Record`` or a list of records of one shaft (see the module
    docstring). ``starts``: parallel starts per stage; ``iterations``: L-BFGS
    steps per stage. ``sensor_radius`` (m) is used by the 3-D model only.
    ``profile`` ("tv" or "smooth"): also run ``inverse.profile.impedance_profile``
    (weight ``profile_weight``) and report its profile instead of the chosen
    model's."""
    t0 = time.perf_counter()
    if not isinstance(shaft, ShaftPrior):
        raise InputError(f"shaft={shaft!r} must be an inverse.ShaftPrior")
    checks.choice("model", model, MODELS)
    if isinstance(max_defects, bool) or not isinstance(max_defects, int) or not (
            0 <= max_defects <= 5):
        raise InputError(f"max_defects={max_defects!r} must be an integer in 0..5")
    records = [record] if isinstance(record, Record) else list(record)
    if not records or not all(isinstance(r, Record) for r in records):
        raise InputError("record must be an inverse.Record or a list of them "
                         "(inverse.load_record reads one)")
    if profile is not None:
        checks.choice("profile", profile, REGULARISERS)
    if model == "3d":
        report = shaft3d.invert(records, shaft, max_defects=max_defects,
                                sensor_radius=sensor_radius, progress=progress,
                                seed=seed, start_time=t0)
    else:
        fit = Fit(records, shaft, max_defects, starts, iterations)
        fit.run(progress)
        report = fit.report(0.0, seed)
    if profile is not None:
        found = impedance_profile(records, shaft, profile, profile_weight, seed=seed)
        report.profile = {k: found[k] for k in ("depth", "value", "low", "high")}
        report.notes.append(f"profile: the {profile}-regularised impedance profile "
                            f"(weight {profile_weight:g}, {len(found['cells'])} "
                            f"cells), misfit {found['misfit']:.3f}")
    report.seconds = time.perf_counter() - t0
    return report


