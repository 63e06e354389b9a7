"""The sonic-echo inverse problem on the 1-D rod: its unknowns, their bounded
transforms, and the weighted residual of a set of records.

Unknowns (``Layout``), each a bounded transform of one unconstrained number
``theta`` (``lo + (hi - lo) sigma(theta)``, in log space for scales):

- the shaft: ``wave_speed`` and ``length`` (the prior's ranges), the soil's
  ``shaft_stiffness`` and ``shaft_damping`` (scales of the prior soil's Novak
  spring and dashpot, 1/4 to 4), the shear-wave speed of each prior layer
  below the first relative to the first's (``soil_speed_j``; with a single prior
  layer, of each of ``rod.SOIL_PARTS`` parts of the length, ``soil_part_j``,
  1/2 to 2: a change of soil
  reflects like a change of section, and a fit that could not move it would
  report it as a defect), and the toe's ``toe_ratio`` (its impedance over the
  shaft's) and ``toe_stiffness`` (its spring, ``inverse.rod``);
- per record without a measured force, the hammer pulse ``sin(pi t/T)^p`` from
  ``onset``: its width ``T`` (0.6 to 1.6 of the first arrival's), shape ``p``
  (0.6 to 2.5) and onset (within half a width of the first arrival's); its scale
  is not an unknown: the least-squares scale of each sensor's column is solved in
  closed form (variable projection), so the fit never depends on the sensor's
  calibration;
- per defect slot: ``top`` (from ``MIN_TOP`` to ``toe_guard`` above the toe),
  ``thickness`` and
  ``area_ratio`` (0.25 to 2: below one an impedance reduction, above a bulge).

A fit of order k uses the first k of ``max_defects`` slots; the others are masked
out (their defects have no effect), so every order runs the same compiled code.

The prior on each ``theta`` is normal with ``PRIOR_SD`` (1.6), nearly uniform over
the bounded range; it makes the posterior proper where the records say nothing
(the length and the wave speed enter a head record only through ``2 L / c``).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from inverse import rod

PRIOR_SD = 1.6
# Defects are sought below this depth, m (shallower, their echo is inside the pulse).
MIN_TOP = 0.5
THICKNESS_RANGE = (0.1, 3.0)
AREA_RANGE = (0.25, 2.0)
SCALE_RANGE = (0.25, 4.0)
LAYER_RANGE = (0.5, 2.0)
TOE_RANGE = (0.02, 2.0)
# The toe's spring over 2 pi rho c A / T: ~0.005 on soft soil, ~0.4 on rock.
TOE_STIFFNESS_RANGE = (1e-3, 3.0)
WIDTH_RANGE = (0.6, 1.6)  # of the first arrival's width
SHAPE_RANGE = (0.6, 2.5)
# Nominal toe impedance over the shaft's, by the prior's toe (starting values).
TOE_START = {"soil": 0.06, "rock": 0.5, "free": 0.01}
TOE_STIFFNESS_START = {"soil": 0.01, "rock": 0.3, "free": 0.002}


def logit(x):
    return math.log(x / (1.0 - x))


@dataclasses.dataclass(frozen=True)
class Bound:
    """``lo + (hi - lo) sigma(theta)``, in log space when ``log``."""

    lo: float
    hi: float
    log: bool = False

    def value(self, theta):
        if self.log:
            a, b = math.log(self.lo), math.log(self.hi)
            return jnp.exp(a + (b - a) * jax.nn.sigmoid(theta))
        return self.lo + (self.hi - self.lo) * jax.nn.sigmoid(theta)

    def theta(self, value: float) -> float:
        """The unconstrained number of ``value`` (clipped just inside the range)."""
        if self.log:
            x = (math.log(value) - math.log(self.lo)) / (math.log(self.hi) -
                                                         math.log(self.lo))
        else:
            x = (value - self.lo) / (self.hi - self.lo)
        return logit(min(max(x, 1e-3), 1.0 - 1e-3))


@dataclasses.dataclass(frozen=True)
class Data:
    """One record as the residual sees it: its window's times (n,) from the
    record's start, velocity (n, n_sensors), noise (n_sensors,), the first
    arrival's onset and width, and the measured force on the model's time grid
    (or None)."""

    times: np.ndarray
    velocity: np.ndarray
    noise: np.ndarray
    onset: float
    width: float
    force: np.ndarray | None


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """Where each unknown sits in ``theta`` and how it is bounded."""

    shared: dict  # name -> Bound: wave_speed, length, shaft_stiffness, ...
    pulses: tuple  # per record: dict name -> Bound (empty with a measured force)
    max_defects: int
    length_bound: Bound
    toe_guard: float = 0.0  # m: defects start at least this far above the toe
    thickness: Bound = Bound(*THICKNESS_RANGE, log=True)
    area_ratio: Bound = Bound(*AREA_RANGE, log=True)

    @property
    def n_shared(self) -> int:
        return len(self.shared) + sum(len(p) for p in self.pulses)

    @property
    def size(self) -> int:
        return self.n_shared + 3 * self.max_defects

    def defect_index(self, j: int) -> slice:
        start = self.n_shared + 3 * j
        return slice(start, start + 3)

    def active(self, order: int) -> np.ndarray:
        """(size,) bool: the entries a fit of ``order`` defects uses."""
        out = np.zeros(self.size, bool)
        out[: self.n_shared + 3 * order] = True
        return out

    def unpack(self, theta):
        """(shaft dict for ``rod.arrays``, list of per-record pulse dicts)."""
        k = 0
        shaft = {}
        for name, bound in self.shared.items():
            shaft[name] = bound.value(theta[k])
            k += 1
        pulses = []
        for bounds in self.pulses:
            pulse = {}
            for name, bound in bounds.items():
                pulse[name] = bound.value(theta[k])
                k += 1
            pulses.append(pulse)
        for key, prefix in (("soil_speed", "soil_speed_"), ("soil_parts", "soil_part_")):
            values = [shaft.pop(name) for name in list(shaft) if name.startswith(prefix)]
            if values:
                shaft[key] = [1.0] + values
        d = theta[k:].reshape(self.max_defects, 3)
        length = shaft["length"]
        thickness = self.thickness.value(d[:, 1])
        top = MIN_TOP + (length - self.toe_guard - MIN_TOP) * jax.nn.sigmoid(d[:, 0])
        shaft["defects"] = {"top": top, "thickness": thickness,
                            "area_ratio": self.area_ratio.value(d[:, 2])}
        return shaft, pulses

    def top_theta(self, top: float, length: float) -> float:
        x = (top - MIN_TOP) / (length - self.toe_guard - MIN_TOP)
        return logit(min(max(x, 1e-3), 1.0 - 1e-3))


def make_layout(prior, data: list, max_defects: int, toe_guard: float = 0.0) -> Layout:
    length = Bound(*prior.length_range)
    shared = {
        "wave_speed": Bound(*prior.wave_speed_range),
        "length": length,
        "shaft_stiffness": Bound(*SCALE_RANGE, log=True),
        "shaft_damping": Bound(*SCALE_RANGE, log=True),
        "toe_ratio": Bound(*TOE_RANGE, log=True),
    }
    shared["toe_stiffness"] = Bound(*TOE_STIFFNESS_RANGE, log=True)
    for j in range(1, len(prior.soil)):
        shared[f"soil_speed_{j}"] = Bound(*LAYER_RANGE, log=True)
    for j in range(1, rod.SOIL_PARTS if len(prior.soil) == 1 else 1):
        shared[f"soil_part_{j}"] = Bound(*LAYER_RANGE, log=True)
    pulses = []
    for d in data:
        if d.force is not None:
            pulses.append({})
            continue
        pulses.append({
            "width": Bound(WIDTH_RANGE[0] * d.width, WIDTH_RANGE[1] * d.width, log=True),
            "shape": Bound(*SHAPE_RANGE, log=True),
            "onset": Bound(d.onset - 0.5 * d.width, d.onset + 0.5 * d.width),
        })
    return Layout(shared=shared, pulses=tuple(pulses), max_defects=max_defects,
                  length_bound=length, toe_guard=float(toe_guard))


def start(layout: Layout, prior, data: list, wave_speed: float) -> np.ndarray:
    """A starting ``theta`` (no defects): the prior's length and soil, the given
    wave speed, the first arrivals' pulses."""
    values = {"wave_speed": wave_speed, "length": prior.length, "shaft_stiffness": 1.0,
              "shaft_damping": 1.0, "toe_ratio": TOE_START[prior.toe]}
    values.update({name: 1.0 for name in layout.shared if name.startswith("soil_")})
    values["toe_stiffness"] = TOE_STIFFNESS_START[prior.toe]
    theta = [b.theta(values[name]) for name, b in layout.shared.items()]
    for bounds, d in zip(layout.pulses, data):
        pulse = {"width": d.width, "shape": 1.0, "onset": d.onset}
        theta += [b.theta(pulse[name]) for name, b in bounds.items()]
    theta += [0.0] * (3 * layout.max_defects)
    return np.asarray(theta, float)


def gaussian_kernel(width, half: int, dt: float):
    """(2 half + 1,) normalised Gaussian of standard deviation ``width`` s (a
    delta when ``width`` is 0)."""
    k = jnp.arange(-half, half + 1) * dt
    sigma = jnp.maximum(width, 1e-3 * dt)
    w = jnp.exp(-0.5 * (k / sigma) ** 2)
    return w / jnp.sum(w)


def make_residual(layout: Layout, grid: rod.Grid, data: list, smooth_half: int):
    """``residual(theta, mask, smooth) -> r``: the records' residuals over their
    noise, concatenated (``mask`` (max_defects,) 0/1: the defect slots in use;
    ``smooth`` s: both model and data low-passed by a Gaussian of that standard
    deviation, for the continuation from low to high frequency)."""
    model_times = jnp.asarray(grid.times)

    def predict(theta, mask):
        shaft, pulses = layout.unpack(theta)
        d = shaft["defects"]
        shaft["defects"] = dict(d, area_ratio=1.0 + mask * (d["area_ratio"] - 1.0))
        heads = []
        for pulse, rec in zip(pulses, data):
            if rec.force is None:
                load = rod.half_sine(model_times, pulse["width"], pulse["shape"])
                shift = pulse["onset"]
            else:
                load, shift = jnp.asarray(rec.force), 0.0
            head = rod.head_velocity(grid, shaft, load)
            heads.append(jnp.interp(jnp.asarray(rec.times) - shift, model_times, head,
                                    left=0.0, right=0.0))
        return heads

    def residual(theta, mask, smooth):
        out = []
        for head, rec in zip(predict(theta, mask), data):
            kernel = gaussian_kernel(smooth, smooth_half, float(rec.times[1] -
                                                                rec.times[0]))
            m = jnp.convolve(head, kernel, mode="same")
            for s in range(rec.velocity.shape[1]):
                d = jnp.convolve(jnp.asarray(rec.velocity[:, s]), kernel, mode="same")
                scale = jnp.dot(d, m) / jnp.maximum(jnp.dot(m, m), 1e-300)
                out.append((d - scale * m) / rec.noise[s])
        return jnp.concatenate(out)

    return residual, predict


def fitted(predict, data: list, theta, mask):
    """Per record, the model's head velocity scaled to each sensor (n, n_sensors)
    as numpy, and the scales."""
    out, scales = [], []
    for head, rec in zip(predict(theta, mask), data):
        m = np.asarray(head)
        s = rec.velocity.T @ m / max(float(m @ m), 1e-300)
        out.append(m[:, None] * s[None, :])
        scales.append(s)
    return out, scales
