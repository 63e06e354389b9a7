"""The 1-D inversion's fits, order by order (``inverse.sonic_echo`` describes the
steps): ``prepare`` turns records and a prior into the problem's data and rod
grid; ``Fit`` runs the scans and optimisers of every order, the Laplace posterior
of each, and writes the ``Report``."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from inverse import laplace as lp
from inverse import problem, rod
from inverse.optimise import make_lbfgs, make_objective, make_polish
from inverse.prior import ShaftPrior
from inverse.problem import TOE_STIFFNESS_RANGE
from inverse.records import check_record, first_arrival
from inverse.report import Report, interval

STRONG = 3.0
# The window compared: up to this many times the longest plausible toe echo time
# after the onset, plus two pulse widths.
WINDOW = 1.25
SCAN_STEP = 0.25  # m, the depths tried for a new defect
SCAN_THICKNESS = 0.5
SCAN_RATIOS = (0.8, 1.25)
# The intact fit's scan: wave speeds over the prior's range, toe impedances.
SCAN_SPEEDS = 48
SCAN_TOES = (0.03, 0.1, 0.3, 0.8)
DRAWS = 4000
BATCH = 32  # objective evaluations are batched in multiples of this
# The noise model's blocks, in pulse widths, and its floor (``inverse.laplace``):
# the rod against pile_1d at 2 cm on the true shaft (``tests/test_inverse_rod``)
# differs by 2.6-3.5 % of the record's RMS overall and 8-13 % after the first
# arrival, where a rock toe's spring and the soil's dispersion act.
BLOCK = 4.0
MODEL_ERROR = 0.05
# The toe guard, in pulse lengths c T (``Fit``).
TOE_GUARD = 0.25
# A toe echo is seen when leaving it out raises the effective chi-square by more.
TOE_CHI2 = 9.0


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

    def __init__(self, records, prior, max_defects, starts, iterations,
                 toe_guard: bool = True):
        self.records, self.prior = records, prior
        self.max_defects, self.starts = max_defects, int(starts)
        self.data, self.grid = prepare(records, prior)
        width = min(d.width for d in self.data)
        # Within half a pulse length of the toe a defect's echo merges with the
        # toe's, which the rod reproduces least well (``MODEL_ERROR``): a defect
        # there would fit the toe's model error, so none is sought.
        guard = TOE_GUARD * prior.wave_speed * width if toe_guard else 0.0
        self.layout = problem.make_layout(prior, self.data, max(max_defects, 1), guard)
        dt = min(float(d.times[1] - d.times[0]) for d in self.data)
        half = int(math.ceil(1.5 * width / dt))
        self.smooth = 0.5 * width
        residual, self.predict = problem.make_residual(self.layout, self.grid,
                                                       self.data, half)
        self.residual = jax.jit(residual)
        objective = make_objective(residual)
        self.objective = jax.jit(jax.vmap(objective, in_axes=(0, None, None)))
        self.lbfgs = make_lbfgs(objective, iterations)
        self.polish_many, self.jacobian = make_polish(residual)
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

    def values(self, thetas, order: int, smooth: float = 0.0) -> np.ndarray:
        """The objective of each row of ``thetas``; the rows are padded to a
        multiple of ``BATCH`` so that every batch runs one compiled shape."""
        thetas = np.asarray(thetas)
        n = thetas.shape[0]
        pad = (-n) % BATCH
        rows = np.concatenate([thetas, np.repeat(thetas[-1:], pad, axis=0)])
        return np.asarray(self.objective(jnp.asarray(rows), self.mask(order),
                                         smooth))[:n]

    def _best(self, thetas, order):
        values = self.values(thetas, order)
        return np.asarray(thetas)[int(np.nanargmin(values))]

    def _order0(self):
        """The intact fit: a scan of travel times (the wave speed over its range
        at the as-built length) and toe impedances on the low-passed records, the
        ``starts`` best at distinct travel times refined by L-BFGS there, then by
        Levenberg-Marquardt on the raw records."""
        lo, hi = self.prior.wave_speed_range
        speeds = np.linspace(lo, hi, SCAN_SPEEDS)
        rows, keys = [], []
        for c in speeds:
            for ratio in SCAN_TOES:
                theta = problem.start(self.layout, self.prior, self.data, c)
                theta[list(self.layout.shared).index("toe_ratio")] = \
                    self.layout.shared["toe_ratio"].theta(ratio)
                rows.append(theta)
                keys.append(c)
        rows, keys = np.stack(rows), np.asarray(keys)
        values = self.values(rows, 0, self.smooth)
        # Starts at least a pulse width apart in toe-echo time.
        spacing = 2.0 * self.prior.length * (1 / lo - 1 / hi) / SCAN_SPEEDS
        gap = max(min(d.width for d in self.data), spacing)
        chosen = self._distinct(values, 2.0 * self.prior.length / keys, gap)
        mask = self.mask(0)
        thetas, _ = self.lbfgs(jnp.asarray(rows[chosen]), mask, self.smooth)
        thetas = self.polish_many(thetas, mask, jnp.asarray(self.layout.active(0)))
        return self._best(thetas, 0)

    def _distinct(self, values, where, gap) -> list:
        """The indices of the ``starts`` lowest ``values`` whose ``where`` are at
        least ``gap`` apart (the best repeated when there are fewer)."""
        chosen = []
        for i in np.argsort(values):
            if all(abs(where[i] - where[j]) >= gap for j in chosen):
                chosen.append(int(i))
            if len(chosen) == self.starts:
                break
        return chosen + [chosen[0]] * (self.starts - len(chosen))

    def _candidates(self, base, k):
        """(n, p) the order k - 1 optimum with a trial defect in slot k - 1."""
        shaft, _ = self.layout.unpack(jnp.asarray(base))
        length = float(shaft["length"])
        tops = np.arange(problem.MIN_TOP, length - self.layout.toe_guard -
                         SCAN_THICKNESS, SCAN_STEP)
        if not tops.size:
            tops = np.array([problem.MIN_TOP])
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
        chosen = self._distinct(self.values(rows, k), tops, 1.0)
        thetas = self.polish_many(jnp.asarray(rows[chosen]), mask,
                                  jnp.asarray(self.layout.active(k)))
        polished = self._best(thetas, k)
        # An order never fits worse than the order below it with the best scanned
        # defect added.
        previous = np.array(base)
        previous[self.layout.defect_index(k - 1)] = rows[chosen[0]][
            self.layout.defect_index(k - 1)]
        values = self.values(np.stack([polished, previous]), k)
        return polished if values[0] <= values[1] else previous

    # --- posterior, verdict, report ------------------------------------------------

    def segments(self, blocks: bool = True) -> tuple:
        """Slices of the residual vector: one per record x sensor, each cut into
        blocks of ``BLOCK`` pulse widths when ``blocks``."""
        slices, start = [], 0
        for d in self.data:
            n = d.velocity.shape[0]
            block = max(int(BLOCK * d.width / float(d.times[1] - d.times[0])), 32)
            for _ in range(d.velocity.shape[1]):
                edges = np.array([0, n])
                if blocks and n > block:
                    edges = np.unique(np.r_[np.arange(0, n, block)[:-1], n])
                slices += [slice(start + a, start + b) for a, b in zip(edges, edges[1:])]
                start += n
        return tuple(slices)

    def posteriors(self):
        slices = self.segments()
        residuals = [np.asarray(self.residual(jnp.asarray(t), self.mask(k), 0.0))
                     for k, t in enumerate(self.thetas)]
        signal = np.concatenate([(d.velocity / d.noise).T.reshape(-1) for d in self.data])
        jacobians = [np.asarray(self.jacobian(jnp.asarray(t), self.mask(k), 0.0))
                     for k, t in enumerate(self.thetas)]
        # The noise model is the chosen order's residual's, found self-consistently
        # (from the highest order's, until the order it selects is its own), so
        # that the verdict does not depend on how many orders were tried.
        reference, seen = len(self.thetas) - 1, []
        while True:
            noise = lp.NoiseModel.from_residual(residuals[reference], slices,
                                                signal, MODEL_ERROR)
            out = [lp.laplace(t, r, j, self.layout.active(k), noise) for k, (t, r, j)
                   in enumerate(zip(self.thetas, residuals, jacobians))]
            chosen = int(np.argmax([p.log_evidence for p in out]))
            if chosen == reference or chosen in seen:
                return out, noise
            seen.append(reference)
            reference = chosen

    def report(self, seconds: float, seed: int) -> Report:
        posts, noise = self.posteriors()
        evidence = {k: p.log_evidence for k, p in enumerate(posts)}
        order = max(evidence, key=evidence.get)
        seen = [self._toe_seen(p, k, noise) for k, p in enumerate(posts)]
        summaries = [self._summary(p, k, seed, seen[k]) for k, p in enumerate(posts)]
        chosen = summaries[order]
        verdict, summary, notes = self._verdict(evidence, order, chosen, seen[order])
        notes.append(f"noise model: {len(noise.tau)} blocks, residual correlation "
                     f"times {np.min(noise.tau):.1f} to {np.max(noise.tau):.1f} "
                     "samples")
        orders = [{"defects": s["defects"], "log_evidence": evidence[k],
                   "misfit": s["misfit"]} for k, s in enumerate(summaries)]
        return Report(
            verdict=verdict, summary=summary, length=chosen["length"],
            wave_speed=chosen["wave_speed"], defects=chosen["defects"],
            evidence=evidence, misfit=chosen["misfit"], seconds=seconds, model="1d",
            toe={"toe_ratio": chosen["toe_ratio"]}, soil=chosen["soil"],
            records=chosen["records"], profile=chosen["profile"],
            samples=chosen["samples"], orders=orders, notes=notes)

    def _toe_seen(self, post: lp.Posterior, order: int, noise) -> bool:
        """Whether the fit's toe echo stands above the noise: removing it (a toe
        of the shaft's own impedance) raises the effective chi-square by more
        than ``TOE_CHI2``."""
        k = list(self.layout.shared).index("toe_ratio")
        theta = np.array(post.mean)
        r = np.asarray(self.residual(jnp.asarray(theta), self.mask(order), 0.0))
        theta[k] = self.layout.shared["toe_ratio"].theta(1.0)
        j = list(self.layout.shared).index("toe_stiffness")
        theta[j] = self.layout.shared["toe_stiffness"].theta(TOE_STIFFNESS_RANGE[0])
        r_none = np.asarray(self.residual(jnp.asarray(theta), self.mask(order), 0.0))
        return float(np.sum(noise.weights(r) * (r_none**2 - r**2))) > TOE_CHI2

    def _summary(self, post: lp.Posterior, order: int, seed: int, seen: bool) -> dict:
        draws = jnp.asarray(post.samples(DRAWS, seed))
        unpack = jax.jit(jax.vmap(lambda t: self.layout.unpack(t)[0]))
        shaft = jax.tree_util.tree_map(np.asarray, unpack(draws))
        best = jax.tree_util.tree_map(np.asarray,
                                      self.layout.unpack(jnp.asarray(post.mean))[0])
        if not seen:
            best, shaft = self._from_prior(best, shaft, seed)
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

    def _from_prior(self, best, shaft, seed):
        """Without a toe echo nothing fixes the wave speed or the length: the
        records fix travel times. Both are then the prior's (its draws, the
        as-built length and nominal speed as values), and every depth and
        thickness is its fitted travel time at the prior's speed."""
        rng = np.random.default_rng(seed + 1)
        n = np.asarray(shaft["wave_speed"]).size
        draw = {name: np.asarray(self.layout.shared[name].value(
            jnp.asarray(rng.normal(0.0, problem.PRIOR_SD, n))))
            for name in ("wave_speed", "length")}
        shaft, best = dict(shaft), dict(best)
        scale = draw["wave_speed"] / shaft["wave_speed"]
        shaft["defects"] = {name: value * (scale[:, None] if name != "area_ratio"
                                           else 1.0)
                            for name, value in shaft["defects"].items()}
        shaft.update(draw)
        factor = self.prior.wave_speed / float(best["wave_speed"])
        best["defects"] = {name: value * (factor if name != "area_ratio" else 1.0)
                           for name, value in best["defects"].items()}
        best["wave_speed"] = np.asarray(self.prior.wave_speed)
        best["length"] = np.asarray(self.prior.length)
        return best, shaft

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

    def _verdict(self, evidence, order, chosen, toe_seen: bool):
        notes = []
        if not toe_seen:
            notes.append("no toe echo above the noise: the length and the wave speed "
                         "are the prior's, and depths are travel times at the prior's "
                         "speed")
        if order == 0:
            if toe_seen:
                return ("intact", "no impedance change the records support above the "
                        "toe", notes)
            return ("inconclusive", "no defect found, but no toe echo either", notes)
        factor = evidence[order] - evidence[0]
        notes.append(f"log Bayes factor of {order} defect(s) over none: {factor:.1f} "
                     f"(strong above {STRONG})")
        if factor > STRONG:
            where = ", ".join(f"{d['kind']} at {d['top']['value']:.2f} m"
                              for d in chosen["defects"])
            return "defect", f"impedance change(s): {where}", notes
        return ("inconclusive", "a defect model fits better, but not by enough to "
                "report it", notes)
