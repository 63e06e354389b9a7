"""Sonic-echo (pulse-echo, ASTM D5882) and impulse-response inversion: head
records to defects, length and wave speed, with credible intervals.

``invert(record, shaft=ShaftPrior(...), model="1d", max_defects=3)``:

1. Each record's first arrival gives the pulse's onset and width (``inverse.
   records.first_arrival``); the records are checked against the longest
   plausible toe echo (``2 L_hi / c_lo``) and the pulse's sampling.
2. Order 0 (no defect): L-BFGS from ``starts`` wave speeds spread over the prior's
   range (vmapped) against records low-passed by a Gaussian of half the pulse
   width, then Levenberg-Marquardt on the raw records (continuation against
   cycle skipping: the low-passed misfit has one basin per toe echo, not one per
   pulse wiggle).
3. Order k from order k - 1: every depth on a grid of about a quarter metre is
   tried as the top of a new 0.5 m neck (area ratio 0.8) or bulge (1.25) on the
   order k - 1 optimum (one vmapped batch of forward runs); the ``starts`` best,
   at distinct depths, are refined by Levenberg-Marquardt on all unknowns.
4. Each order's Laplace posterior and evidence (``inverse.laplace``); the order
   of highest evidence is reported. The verdict is "defect" when its Bayes factor
   over the intact model exceeds ``STRONG`` (e^3, "strong" on Kass & Raftery's
   scale) and every reported defect's area-ratio interval excludes 1,
   "inconclusive" when a defect model wins by less, or when the intact model wins
   but no toe echo is seen, and "intact" otherwise.

Intervals are the 5th and 95th percentiles of Laplace posterior draws pushed
through the bounded transforms. A 1-D rod sees only impedance: a neck, an
inclusion and a void of the same section are the same reflector, so a reduction
is reported as ``neck`` (``soft_toe`` when it reaches the toe), an increase as
``bulge``.
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft.errors import InputError
from inverse import laplace as lp
from inverse import problem, rod
from inverse.optimise import make_lbfgs, make_objective, make_polish
from inverse.prior import ShaftPrior
from inverse.records import Record, check_record, first_arrival
from inverse.report import Report, interval

MODELS = ("1d", "3d")
STRONG = 3.0
# The window compared: up to this many times the longest plausible toe echo time
# after the onset, plus two pulse widths.
WINDOW = 1.25
SCAN_STEP = 0.25  # m, the depths tried for a new defect
SCAN_THICKNESS = 0.5
SCAN_RATIOS = (0.8, 1.25)
DRAWS = 4000
BATCH = 32  # objective evaluations are batched in multiples of this
# A toe reflecting less than this (toe impedance ratio above ~0.8) is not seen.
TOE_SEEN = 0.8


def invert(record, shaft: ShaftPrior, model: str = "1d", max_defects: int = 3, *,
           starts: int = 6, iterations: int = 40, progress: bool = False,
           sensor_radius=None, seed: int = 0) -> Report:
    """Invert one ``Record`` or a list of records of one shaft (see the module
    docstring). ``starts``: parallel starts per stage; ``iterations``: L-BFGS
    steps per stage. ``sensor_radius`` (m) is used by the 3-D model only."""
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
    if model == "3d":
        from inverse import shaft3d
        return shaft3d.invert(records, shaft, max_defects=max_defects,
                              sensor_radius=sensor_radius, progress=progress,
                              seed=seed, start_time=t0)
    fit = Fit(records, shaft, max_defects, starts, iterations)
    fit.run(progress)
    return fit.report(time.perf_counter() - t0, seed)


def prepare(records: list, prior: ShaftPrior):
    """(per-record ``problem.Data``, the rod ``Grid``)."""
    c_lo = prior.wave_speed_range[0]
    l_hi = prior.length_range[1]
    arrivals = [first_arrival(r) for r in records]
    width = min(a["width"] for a in arrivals)
    ends = []
    for rec, a in zip(records, arrivals):
        onset = a["onset"] - float(rec.times[0])
        check_record(rec, onset + 2.0 * l_hi / c_lo + a["width"], a["width"])
        ends.append(min(rec.duration, onset + WINDOW * 2.0 * l_hi / c_lo +
                        2.0 * a["width"]))
    grid = rod.make_grid(prior, width, max(ends) + 2.0 * width)
    data = []
    for rec, a, end in zip(records, arrivals, ends):
        t = rec.times - rec.times[0]
        keep = t <= end
        noise = rec.noise if rec.noise is not None else np.full(rec.n_sensors, np.nan)
        peak = np.max(np.abs(rec.velocity[keep]), axis=0)
        # A noise level below 0.1 % of the peak is not believed (quantisation,
        # model error dominate).
        noise = np.where(np.isfinite(noise), np.maximum(noise, 1e-3 * peak), 1e-2 * peak)
        force = None
        if rec.force is not None:
            force = np.interp(grid.times, t, rec.force, left=0.0, right=0.0)
            force = force / max(np.max(np.abs(force)), 1e-300)
        data.append(problem.Data(times=t[keep], velocity=rec.velocity[keep],
                                 noise=noise, onset=a["onset"] - float(rec.times[0]),
                                 width=a["width"], force=force))
    return data, grid


class Fit:
    """The fits of every order for one set of records (``invert``'s steps)."""

    def __init__(self, records, prior, max_defects, starts, iterations):
        self.records, self.prior = records, prior
        self.max_defects, self.starts = max_defects, int(starts)
        self.data, self.grid = prepare(records, prior)
        self.layout = problem.make_layout(prior, self.data, max(max_defects, 1))
        width = min(d.width for d in self.data)
        dt = min(float(d.times[1] - d.times[0]) for d in self.data)
        half = int(math.ceil(1.5 * width / dt))
        self.smooth = 0.5 * width
        residual, self.predict = problem.make_residual(self.layout, self.grid,
                                                       self.data, half)
        self.residual = jax.jit(residual)
        objective = make_objective(residual)
        self.objective = jax.jit(jax.vmap(objective, in_axes=(0, None, None)))
        self.lbfgs = make_lbfgs(objective, iterations)
        self.polish, self.polish_many, self.jacobian = make_polish(residual)
        self.thetas = []  # per order, the optimum

    def mask(self, order: int):
        return jnp.asarray((np.arange(self.layout.max_defects) < order).astype(float))

    def run(self, progress: bool = False):
        from tqdm import tqdm
        bar = tqdm(total=self.max_defects + 1, desc="sonic echo", unit="order",
                   disable=not progress)
        self.thetas.append(self._order0())
        bar.update()
        for k in range(1, self.max_defects + 1):
            self.thetas.append(self._next(k))
            bar.update()
        bar.close()

    def values(self, thetas, order: int) -> np.ndarray:
        """The objective of each row of ``thetas``; the rows are padded to a
        multiple of ``BATCH`` so that every batch runs one compiled shape."""
        thetas = np.asarray(thetas)
        n = thetas.shape[0]
        pad = (-n) % BATCH
        rows = np.concatenate([thetas, np.repeat(thetas[-1:], pad, axis=0)])
        return np.asarray(self.objective(jnp.asarray(rows), self.mask(order), 0.0))[:n]

    def _best(self, thetas, order):
        values = self.values(thetas, order)
        return np.asarray(thetas)[int(np.nanargmin(values))]

    def _order0(self):
        lo, hi = self.prior.wave_speed_range
        speeds = lo + (hi - lo) * (np.arange(self.starts) + 0.5) / self.starts
        thetas = jnp.asarray(np.stack([problem.start(self.layout, self.prior,
                                                     self.data, c) for c in speeds]))
        mask = self.mask(0)
        active = jnp.asarray(self.layout.active(0))
        thetas, _ = self.lbfgs(thetas, mask, self.smooth)
        thetas = self.polish_many(thetas, mask, active)
        return self._best(thetas, 0)

    def _candidates(self, base, k):
        """(n, p) the order k - 1 optimum with a trial defect in slot k - 1."""
        shaft, _ = self.layout.unpack(jnp.asarray(base))
        length = float(shaft["length"])
        tops = np.arange(problem.MIN_TOP, length - SCAN_THICKNESS, SCAN_STEP)
        rows = []
        slot = self.layout.defect_index(k - 1)
        for top in tops:
            for ratio in SCAN_RATIOS:
                theta = np.array(base)
                theta[slot] = [self.layout.top_theta(top, length),
                               self.layout.thickness.theta(SCAN_THICKNESS),
                               self.layout.area_ratio.theta(ratio)]
                rows.append(theta)
        return np.stack(rows), np.repeat(tops, len(SCAN_RATIOS))

    def _next(self, k):
        base = self.thetas[-1]
        rows, tops = self._candidates(base, k)
        mask = self.mask(k)
        values = self.values(rows, k)
        chosen = []
        for i in np.argsort(values):
            if all(abs(tops[i] - tops[j]) >= 1.0 for j in chosen):
                chosen.append(i)
            if len(chosen) == self.starts:
                break
        while len(chosen) < self.starts:
            chosen.append(chosen[0])
        thetas = self.polish_many(jnp.asarray(rows[chosen]), mask,
                                  jnp.asarray(self.layout.active(k)))
        polished = self._best(thetas, k)
        # An order never fits worse than the one below it with its slot empty.
        previous = np.array(base)
        previous[self.layout.defect_index(k - 1)] = rows[chosen[0]][
            self.layout.defect_index(k - 1)]
        values = self.values(np.stack([polished, previous]), k)
        return polished if values[0] <= values[1] else previous

    # --- posterior, verdict, report ------------------------------------------------

    def posteriors(self):
        slices, start = [], 0
        for d in self.data:
            n = d.velocity.shape[0]
            for _ in range(d.velocity.shape[1]):
                slices.append(slice(start, start + n))
                start += n
        residuals = [np.asarray(self.residual(jnp.asarray(t), self.mask(k), 0.0))
                     for k, t in enumerate(self.thetas)]
        noise = lp.NoiseModel.from_residual(residuals[-1], tuple(slices))
        out = []
        for k, (theta, r) in enumerate(zip(self.thetas, residuals)):
            jac = np.asarray(self.jacobian(jnp.asarray(theta), self.mask(k), 0.0))
            out.append(lp.laplace(theta, r, jac, self.layout.active(k), noise))
        return out, noise

    def report(self, seconds: float, seed: int) -> Report:
        posts, noise = self.posteriors()
        evidence = {k: p.log_evidence for k, p in enumerate(posts)}
        order = max(evidence, key=evidence.get)
        summaries = [self._summary(p, k, seed) for k, p in enumerate(posts)]
        chosen = summaries[order]
        verdict, summary, notes = self._verdict(evidence, order, chosen)
        notes.append(f"residual correlation times (samples): "
                     f"{', '.join(f'{t:.1f}' for t in noise.tau)}")
        orders = [{"defects": s["defects"], "log_evidence": evidence[k],
                   "misfit": s["misfit"]} for k, s in enumerate(summaries)]
        return Report(
            verdict=verdict, summary=summary, length=chosen["length"],
            wave_speed=chosen["wave_speed"], defects=chosen["defects"],
            evidence=evidence, misfit=chosen["misfit"], seconds=seconds, model="1d",
            toe={"toe_ratio": chosen["toe_ratio"]}, soil=chosen["soil"],
            records=chosen["records"], profile=chosen["profile"],
            samples=chosen["samples"], orders=orders, notes=notes)

    def _summary(self, post: lp.Posterior, order: int, seed: int) -> dict:
        draws = jnp.asarray(post.samples(DRAWS, seed))
        unpack = jax.jit(jax.vmap(lambda t: self.layout.unpack(t)[0]))
        shaft = jax.tree_util.tree_map(np.asarray, unpack(draws))
        best = jax.tree_util.tree_map(np.asarray,
                                      self.layout.unpack(jnp.asarray(post.mean))[0])
        out = {name: interval(best[name], shaft[name])
               for name in ("length", "wave_speed", "toe_ratio")}
        out["soil"] = {name: interval(best[name], shaft[name])
                       for name in ("shaft_stiffness", "shaft_damping")}
        defects, samples = [], []
        for j in range(order):
            top = best["defects"]["top"][j]
            h = best["defects"]["thickness"][j]
            r = best["defects"]["area_ratio"][j]
            kind = "bulge" if r > 1.0 else "neck"
            dz = float(best["wave_speed"]) * self.grid.dtau
            if r < 1.0 and top + h >= best["length"] - max(2 * dz, 0.3):
                kind = "soft_toe"
            defects.append({
                "kind": kind,
                **{name: interval(best["defects"][name][j], shaft["defects"][name][:, j])
                   for name in ("top", "thickness", "area_ratio")}})
            samples.append({"top": shaft["defects"]["top"][:, j],
                            "area_ratio": shaft["defects"]["area_ratio"][:, j],
                            "thickness": shaft["defects"]["thickness"][:, j]})
        ordering = np.argsort([d["top"]["value"] for d in defects])
        out["defects"] = [defects[i] for i in ordering]
        out["samples"] = [samples[i] for i in ordering]
        out["profile"] = self._profile(best, shaft, order)
        fits, _ = problem.fitted(self.predict, self.data, jnp.asarray(post.mean),
                                 self.mask(order))
        num = sum(float(np.sum((d.velocity - f) ** 2)) for d, f in zip(self.data, fits))
        den = sum(float(np.sum(d.velocity ** 2)) for d in self.data)
        out["misfit"] = math.sqrt(num / den)
        out["records"] = [{"times": d.times, "measured": d.velocity, "fitted": f}
                          for d, f in zip(self.data, fits)]
        return out

    def _profile(self, best, shaft, order):
        depth = np.linspace(0.0, self.prior.length_range[1], 400)
        w = float(best["wave_speed"]) * self.grid.dtau / 3.0

        def impedance(s, n):
            a = np.ones((n, depth.size))
            for j in range(order):
                top = np.reshape(s["defects"]["top"], (n, -1))[:, j, None]
                h = np.reshape(s["defects"]["thickness"], (n, -1))[:, j, None]
                r = np.reshape(s["defects"]["area_ratio"], (n, -1))[:, j, None]
                a = a + (r - 1.0) * np.asarray(
                    rod.piles.band(depth[None, :], top, h, w))
            share = 1.0 / (1.0 + np.exp(-(np.reshape(s["length"], (n, 1)) - depth) / w))
            return share * a + (1.0 - share) * np.reshape(s["toe_ratio"], (n, 1))

        n = np.asarray(shaft["length"]).size
        draws = impedance(shaft, n)
        lo, hi = np.percentile(draws, [5.0, 95.0], axis=0)
        return {"depth": depth, "value": impedance(best, 1)[0], "low": lo, "high": hi}

    def _verdict(self, evidence, order, chosen):
        notes = []
        toe_seen = chosen["toe_ratio"]["high"] < TOE_SEEN
        if not toe_seen:
            notes.append("no clear toe echo: the toe's impedance may match the "
                         "shaft's, and the length is not verified by the record")
        if order == 0:
            if toe_seen:
                return ("intact", "no impedance change the records support above the "
                        "toe", notes)
            return ("inconclusive", "no defect found, but no toe echo either", notes)
        factor = evidence[order] - evidence[0]
        sure = [d for d in chosen["defects"]
                if d["area_ratio"]["high"] < 1.0 or d["area_ratio"]["low"] > 1.0]
        notes.append(f"log Bayes factor of {order} defect(s) over none: {factor:.1f} "
                     f"(strong above {STRONG})")
        if factor > STRONG and len(sure) == len(chosen["defects"]):
            where = ", ".join(f"{d['kind']} at {d['top']['value']:.2f} m"
                              for d in chosen["defects"])
            return "defect", f"impedance change(s): {where}", notes
        return ("inconclusive", "a defect model fits better, but not by enough to "
                "report it", notes)
