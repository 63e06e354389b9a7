"""The forward model a TIP inversion fits: wire temperatures of a curing shaft as a
function of its radius profile, cage offset, mix, soil and site (issue 12).

The shaft is ``dshaft.scenes.drilled_shaft`` in full 3-D with one radius sector per
thermal wire (``sectors`` = the wires' angles): ``params["radius"]`` (n_z, S) is
the nominal radius times ``exp(r)``, with the log-radius ``r`` piecewise linear in
depth between knots (``KNOT_SPACING``) per sector, and periodic linear in angle
between sectors (the scene's law). The wires sit on the cage circle round the
cage centre ``(dx, dy)``; the field is interpolated at their true positions
(``dshaft.thermal.sample``), so the cage offset is differentiable.

Unknowns (``Layout``), each whitened by its prior (``z ~ N(0, 1)``): the knots'
log-radius ``r = RADIUS_SD z`` and the globals of ``GLOBALS``: scales on the heat
of hydration (H_u C_c), tau and beta (log-normal), the placement and soil
temperatures (normal, C), the soil conductivity (log-normal), the cage offset
(normal, m) and, when the record has no times, the time since the pour
(log-normal).

The run is the scene's own explicit step (``dshaft.make_simulator``), integrated
by diffrax (Euler on the step's increment, one solve per interval between record
times, ``dt = interval / n``, forward-mode differentiation) with ``n``
fixed from the stability limit at the priors' extremes, so a fitted time (traced)
changes ``dt``, not the graph. ``jacobian`` forms the full Jacobian of the
predictions with forward mode (one ``jax.jvp`` with its tangents vmapped),
compressed by colouring: knots further apart in depth than heat diffuses in the
record's time share one tangent (Curtis, Powell & Reid 1974).
"""

from __future__ import annotations

import dataclasses
import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import dshaft
from dshaft.errors import InputError
from dshaft.thermal import Mix, Soil
from dshaft.thermal.config import device_geometry
from dshaft.thermal.materials import concrete_fraction
from dshaft.thermal.probes import sample
from dshaft.thermal.step import critical_dt, hydration_box, make_increment

HOUR = 3600.0
KNOT_SPACING = 0.3  # m, radius knots in depth (the usual TIP reading interval)
RADIUS_SD = 0.15  # prior sd of the log-radius at a knot (~30 % in area)
RADIUS_BOUND = 0.3  # |log-radius| softly bounded by tanh (area 0.55-1.8 x nominal)
EXTENT = 0.8  # m of soil modelled beyond the surface (heat reaches ~0.3 m in a day)
BELOW_TOE = 0.8  # m of soil modelled below the toe
SAFETY = 0.9  # step as a fraction of the stability limit at the priors' extremes
# Knots share a tangent beyond sqrt(COLOUR_DECAY * 4 kappa t): the Jacobian's
# relative error is then ~6e-4 (measured against the uncoloured one).
COLOUR_DECAY = 2.0


def bounded_log_radius(x, xp=jnp):
    """(``RADIUS_BOUND tanh(x / RADIUS_BOUND)``, its derivative in x); ``xp``: jnp
    or np."""
    t = xp.tanh(x / RADIUS_BOUND)
    return RADIUS_BOUND * t, 1.0 - t**2


@dataclasses.dataclass(frozen=True)
class Global:
    """A global unknown: ``value = mean + sd z`` ("normal") or ``mean exp(sd z)``
    ("log")."""

    name: str
    mean: float
    sd: float
    law: str = "normal"
    unit: str = ""

    def value(self, z):
        if self.law == "log":
            return self.mean * jnp.exp(self.sd * z)
        return self.mean + self.sd * z


def default_globals(mix: Mix, soil: Soil, site: dict, time_s: float | None,
                    time_sd: float = 0.35) -> tuple:
    """The globals' priors: the as-designed values as means, with sds for a mix
    and a site known as specified (a few per cent on the heat, ~15 % on the
    hydration's time scale, a few degrees on the temperatures)."""
    out = [
        Global("heat_scale", 1.0, 0.08, "log"),
        Global("tau_scale", 1.0, 0.15, "log"),
        Global("beta_scale", 1.0, 0.10, "log"),
        Global("placement_temperature", float(site["placement_temperature"]), 3.0,
               "normal", "C"),
        Global("soil_temperature", float(soil.temperature), 3.0, "normal", "C"),
        Global("soil_conductivity", float(soil.conductivity), 0.3, "log", "W/(m K)"),
        Global("cage_dx", 0.0, 0.05, "normal", "m"),
        Global("cage_dy", 0.0, 0.05, "normal", "m"),
    ]
    if time_s is not None:
        out.append(Global("time", float(time_s), time_sd, "log", "s"))
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where each unknown sits in the whitened vector ``z``: the (K, S) knots
    first (row-major), then ``globals`` in order."""

    knots: np.ndarray  # (K,) m below the head
    sectors: int
    globals: tuple

    @property
    def n_radius(self) -> int:
        return len(self.knots) * self.sectors

    @property
    def size(self) -> int:
        return self.n_radius + len(self.globals)

    def index(self, name: str) -> int:
        names = [g.name for g in self.globals]
        return self.n_radius + names.index(name)

    def split(self, z):
        """(log-radius (K, S), {name: value}) of a whitened vector; the log-radius
        is ``bounded_log_radius(RADIUS_SD z)``."""
        r = RADIUS_SD * z[: self.n_radius].reshape(len(self.knots), self.sectors)
        r = bounded_log_radius(r)[0]
        values = {g.name: g.value(z[self.n_radius + k])
                  for k, g in enumerate(self.globals)}
        return r, values


def hat_matrix(knots: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """(n, K) linear interpolation weights from the knots to ``depth`` (m), held
    constant beyond the first and last knot."""
    d = np.clip(np.asarray(depth, float), knots[0], knots[-1])
    k = np.clip(np.searchsorted(knots, d, side="right") - 1, 0, len(knots) - 2)
    w = (d - knots[k]) / (knots[k + 1] - knots[k])
    out = np.zeros((len(d), len(knots)))
    out[np.arange(len(d)), k] = 1.0 - w
    out[np.arange(len(d)), k + 1] = w
    return out


@dataclasses.dataclass(frozen=True)
class Wires:
    """The thermal wires: angles (deg) on the cage circle of ``radius`` (m), read
    at ``depth`` (m below the head) at ``times`` (s since the pour; None: fitted)."""

    angles: np.ndarray
    radius: float
    depth: np.ndarray
    times: np.ndarray | None


class TipModel:
    """Wire temperatures (n_times, n_depth, n_wires), degC, from a whitened vector
    (module docstring). Build once per inversion; ``predict`` is jittable."""

    def __init__(self, length: float, diameter: float, wires: Wires, mix: Mix,
                 soil: Soil, site: dict, spacing: float = 0.1,
                 globals_: tuple | None = None, knot_spacing: float = KNOT_SPACING):
        self.length, self.diameter = float(length), float(diameter)
        self.wires = wires
        self.mix, self.soil, self.site = mix, soil, dict(site)
        self.radius = self.diameter / 2.0
        if wires.radius >= self.radius:
            raise InputError(f"cage radius {wires.radius:.3f} m must be smaller than "
                             f"the shaft radius {self.radius:.3f} m")
        soil_model = dataclasses.replace(soil, extent=EXTENT, depth_below_toe=BELOW_TOE)
        # One radius sector per wire, in ascending angle (the scene's order).
        self.sector_angles = np.sort(np.asarray(wires.angles, float) % 360.0)
        if np.any(np.diff(self.sector_angles) < 1.0):
            raise InputError(f"wire angles {list(wires.angles)} degrees must differ "
                             "by at least 1 degree")
        self.scene = dshaft.scenes.drilled_shaft(
            length=self.length, diameter=self.diameter, spacing=spacing, mix=mix,
            soil=soil_model, air_temperature=site["air_temperature"],
            h_conv=site["h_conv"],
            placement_temperature=site["placement_temperature"], symmetry="full",
            sectors=tuple(float(a) for a in self.sector_angles),
            band=self.radius * (math.exp(RADIUS_BOUND) - 1.0) * 1.02)
        self.config = self.scene.config
        n_knots = max(2, int(round(self.length / knot_spacing)) + 1)
        knots = np.linspace(0.0, self.length, n_knots)
        time_prior = None if wires.times is not None else site.get("time_s")
        if globals_ is None:
            globals_ = default_globals(mix, soil, site, time_prior)
        self.layout = Layout(knots, len(wires.angles), tuple(globals_))
        g = self.config.grid
        layer_depth = -(g.origin[2] + g.unit * np.arange(g.shape[2]))
        self.hat = jnp.asarray(hat_matrix(knots, layer_depth))
        self.base = {k: np.asarray(v, float) for k, v in self.scene.params.items()}
        self.segments = self._segments()
        self.geom = device_geometry(self.config, jnp.float64)
        self.sim = dshaft.make_simulator(self.config, self.scene.params)
        # Hydration is computed in the box the largest radius the prior allows
        # can fill (outside it no concrete: phi = 0).
        big = dict(self.base, radius=self.base["radius"] * math.exp(RADIUS_BOUND))
        self.box = hydration_box(self.config, big)

    # --- time stepping -------------------------------------------------------
    def _time_bounds(self) -> np.ndarray:
        if self.wires.times is not None:
            return np.asarray(self.wires.times, float)
        g = self.layout.globals[self.layout.index("time") - self.layout.n_radius]
        return np.array([g.mean * math.exp(2.5 * g.sd)])

    def _segments(self) -> tuple:
        """Steps per interval between record times, from the stability limit with
        the soil conductivity at its prior's +3 sd (the most demanding)."""
        p = dict(self.base)
        names = [g.name for g in self.layout.globals]
        if "soil_conductivity" in names:
            g = self.layout.globals[names.index("soil_conductivity")]
            p["soil_k"] = np.asarray(g.mean * math.exp(3 * g.sd))
        p["radius"] = self.base["radius"] * math.exp(RADIUS_BOUND)
        limit = SAFETY * critical_dt(self.config, p, np.float64)
        edges = np.concatenate([[0.0], self._time_bounds()])
        if np.any(np.diff(edges) <= 0):
            raise InputError("record times must be positive and increasing")
        return tuple(max(1, math.ceil(float(dt) / limit)) for dt in np.diff(edges))

    # --- parameters ----------------------------------------------------------
    def physical(self, z) -> dict:
        """The scene params, initial temperatures and times for a whitened ``z``."""
        r, v = self.layout.split(z)
        radius = self.radius * jnp.exp(self.hat @ r)
        p = {k: jnp.asarray(a) for k, a in self.base.items()}
        p["radius"] = radius
        p["H_u"] = p["H_u"] * v["heat_scale"]
        p["tau"] = p["tau"] * v["tau_scale"]
        p["beta"] = p["beta"] * v["beta_scale"]
        p["soil_k"] = p["soil_k"] * 0.0 + v["soil_conductivity"]
        return p, v

    def times(self, values) -> jnp.ndarray:
        if self.wires.times is not None:
            return jnp.asarray(self.wires.times, float)
        return jnp.reshape(values["time"], (1,))

    def wire_points(self, values) -> jnp.ndarray:
        """(n_depth * n_wires, 3) wire positions, m, depth-major."""
        a = np.radians(self.wires.angles)
        x = values["cage_dx"] + self.wires.radius * jnp.asarray(np.cos(a))
        y = values["cage_dy"] + self.wires.radius * jnp.asarray(np.sin(a))
        n, w = len(self.wires.depth), len(a)
        z = -jnp.asarray(self.wires.depth)
        return jnp.stack([jnp.broadcast_to(x, (n, w)), jnp.broadcast_to(y, (n, w)),
                          jnp.broadcast_to(z[:, None], (n, w))], -1).reshape(-1, 3)

    # --- the forward run -----------------------------------------------------
    def predict(self, z) -> jnp.ndarray:
        """(n_times, n_depth, n_wires) wire temperatures, degC."""
        params, v = self.physical(z)
        geom = self.geom
        phi = concrete_fraction(self.config, params, geom)
        temp0 = phi * v["placement_temperature"] + (1.0 - phi) * v["soil_temperature"]
        state = self.scene.state
        state = jax.tree_util.tree_map(jnp.asarray, state)
        state = state._replace(temperature=jnp.where(
            geom.node > 0, temp0, 0.0))
        # The chunk's fixed arrays (conductances, fields) stay outside the solve;
        # the solver carries the simulator's own state layout, and ``unpack``
        # gives the dense grid fields the wires read.
        carry = self.sim.pack(params, state, geom, self.box)
        fixed = carry.with_state(None)
        times = self.times(v)
        edges = jnp.concatenate([jnp.zeros(1), times])
        points = self.wire_points(v)
        shape = (len(self.wires.depth), len(self.wires.angles))
        out, y = [], carry.state
        for k, n in enumerate(self.segments):
            y = self._solve(params, fixed, y, edges[k], edges[k + 1], n)
            field = self.sim.unpack(params, fixed.with_state(y)).temperature
            out.append(sample(self.config, field, points).reshape(shape))
        return jnp.stack(out)

    def _solve(self, params, fixed, y0, t0, t1, n):
        """The state at ``t1`` from ``y0`` at ``t0``: ``n`` explicit network steps
        as diffrax's Euler on the step's increment over its dt (``StepTo``: each
        solver step is one network step, as in ``dshaft.run``), differentiated in
        forward mode (the Jacobian's tangents)."""
        dt = (t1 - t0) / n
        increment = make_increment(self.config, self.box)

        def vector_field(t, y, args):
            inc = increment(args[0], args[1].with_state(y), dt)
            return jax.tree_util.tree_map(lambda a: a / dt, inc)

        ts = t0 + dt * jnp.arange(n + 1)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field), diffrax.Euler(), t0=ts[0], t1=ts[-1],
            dt0=None, y0=y0, args=(params, fixed), saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.StepTo(ts=ts), max_steps=n,
            adjoint=diffrax.ForwardMode(), throw=False)
        return jax.tree_util.tree_map(lambda a: a[-1], sol.ys)

    # --- the Jacobian --------------------------------------------------------
    def colours(self) -> int:
        """Knot colours M: knots M apart share a tangent (module docstring)."""
        # Heat runs along the shaft in the concrete (k at alpha = 0, rho c of a
        # fresh mix about 2.4 MJ/(m^3 K)); the soil is slower.
        kappa = max(self.mix.k_u * 1.33 / 2.4e6,
                    self.soil.conductivity / self.soil.heat_capacity)
        t_max = float(self._time_bounds()[-1])
        reach = math.sqrt(COLOUR_DECAY * 4.0 * kappa * t_max)
        step = float(self.layout.knots[1] - self.layout.knots[0])
        return min(len(self.layout.knots), int(math.ceil(2 * (reach + step) / step)) + 1)

    def tangents(self) -> tuple[np.ndarray, list]:
        """(T, size) tangent directions and, per tangent, what it stands for:
        ("radius", colour, sector) or ("global", index)."""
        lay = self.layout
        m, k_n, s_n = self.colours(), len(lay.knots), lay.sectors
        rows, what = [], []
        for c in range(m):
            for s in range(s_n):
                v = np.zeros(lay.size)
                idx = np.arange(c, k_n, m) * s_n + s
                v[idx] = 1.0
                rows.append(v)
                what.append(("radius", c, s))
        for g in range(len(lay.globals)):
            v = np.zeros(lay.size)
            v[lay.n_radius + g] = 1.0
            rows.append(v)
            what.append(("global", g))
        return np.stack(rows), what

    def decompress(self, jt: np.ndarray, what: list) -> np.ndarray:
        """The (n_out, size) Jacobian from the (T, n_out) tangent products, n_out
        ordered as ``predict``'s flattened output (times, depths, wires)."""
        lay = self.layout
        n_t = len(self.segments)
        n_d, n_w = len(self.wires.depth), len(self.wires.angles)
        depth = np.broadcast_to(np.asarray(self.wires.depth)[None, :, None],
                                (n_t, n_d, n_w)).reshape(-1)
        m = self.colours()
        out = np.zeros((jt.shape[1], lay.size))
        for row, w in zip(jt, what):
            if w[0] == "global":
                out[:, lay.n_radius + w[1]] = row
                continue
            _, c, s = w
            ks = np.arange(c, len(lay.knots), m)
            near = ks[np.argmin(np.abs(depth[:, None] - lay.knots[ks][None]), axis=1)]
            out[np.arange(len(depth)), near * lay.sectors + s] = row
        return out

    def jacobian_fn(self):
        """jac(z) -> (predictions (n_out,), Jacobian (n_out, size)), the Jacobian
        by forward mode on the coloured tangents (jitted linearisation)."""
        tangents, what = self.tangents()
        tan = jnp.asarray(tangents)

        @jax.jit
        def products(z):
            # vmap over the tangents of one jvp: the primal is computed once
            # (it does not depend on the mapped tangent), the tangents batched.
            def one(t):
                return jax.jvp(lambda x: self.predict(x).reshape(-1), (z,), (t,))
            y, jt = jax.vmap(one, out_axes=(None, 0))(tan)
            return y, jt

        def jac(z):
            y, jt = products(jnp.asarray(z))
            return np.asarray(y), self.decompress(np.asarray(jt), what)

        return jac
