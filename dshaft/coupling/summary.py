"""What a curing-stress run records and how it sums up (``Recorder``).

Per interval: the thermal peak temperature and centre-to-surface difference, the
cracking index of the centre, cage and surface regions (their largest node) and
their mean stresses (radial, hoop, axial), the bonds that broke, the CG work; per
node: the peak index over time and when it occurred, and the whole index field at
the moment of the overall peak (the section plot's).

The summary's keys (issue 13): ``peak_cracking_index`` {``value``, ``time_h``,
``position``} (over the concrete's nodes), ``cracked``, ``first_crack_time_h``
(None without a crack), ``broken_bonds`` (concrete bonds), ``max_temperature_
difference_C`` (centre to surface, the thermal model's pairs) and
``rule_20C_passed`` (that difference at most 20 C); besides them
``first_crack_position``, ``interface_debonded_bonds``, ``peak_temperature_C``,
the verdicts' disagreement (``rule_and_mechanics_agree``), and the cost.
"""

from __future__ import annotations

import numpy as np

from dshaft.coupling import curing as cc
from dshaft.result import Result, ThermalFinal
from dshaft.thermal.run import LIMIT_DIFFERENCE_C

HOUR = 3600.0
# Keep the whole (intervals x nodes) index history when it is at most this many
# values (float32); beyond, the groups' histories and the per-node peaks only.
HISTORY_LIMIT = 20_000_000


class Recorder:
    """Collects a run's intervals on the host (``add``) and makes its ``Result``."""

    def __init__(self, config, time0: float):
        self.config = config
        self.times = [time0]
        n = config.n_particles
        self.peak = np.zeros(n)
        self.peak_time = np.zeros(n)
        self.best = (0.0, 0, time0)  # (value, node, time) over the concrete
        self.field_at_peak = np.zeros(n)
        self.group_index = {g: [0.0] for g in cc.GROUPS}
        self.stress = {g: [np.zeros(3)] for g in cc.GROUPS}
        self.peak_temperature, self.difference = [], []
        self.cracks = []  # (time, bond)
        self.iterations, self.residual = [0], 0.0
        self.history = [np.zeros(n, np.float32)] if n <= HISTORY_LIMIT else None

    def add(self, time: float, obs_t: dict, obs_m: dict, temperature) -> None:
        self.times.append(time)
        index = np.asarray(obs_m["index"], float)
        concrete = self.config.concrete
        higher = index > self.peak
        self.peak = np.where(higher, index, self.peak)
        self.peak_time = np.where(higher, time, self.peak_time)
        masked = np.where(concrete, index, -np.inf)
        k = int(np.argmax(masked))
        if masked[k] > self.best[0]:
            self.best = (float(masked[k]), k, time)
            self.field_at_peak = index
        for g in cc.GROUPS:
            self.group_index[g].append(float(obs_m["group_index"][g]))
            self.stress[g].append(np.asarray(obs_m["stress"][g], float))
        self.peak_temperature.append(float(np.max(obs_t["peak"])))
        if "difference" in obs_t:
            self.difference.append(float(np.max(obs_t["difference"])))
        for b in np.flatnonzero(np.asarray(obs_m["newly_broken"])):
            self.cracks.append((time, int(b)))
        self.iterations.append(int(obs_m["iterations"]))
        self.residual = max(self.residual, float(obs_m["residual"]))
        if self.history is not None:
            if (len(self.history) + 1) * index.size > HISTORY_LIMIT:
                self.history = None
            else:
                self.history.append(index.astype(np.float32))

    def crack_table(self) -> dict:
        """The crack list: time (s), the bond, its ends, its midpoint (m), its kind
        (1 concrete, 2 shaft-soil interface)."""
        frame = self.config.frame
        bonds = np.array([b for _, b in self.cracks], np.int64)
        i, j = frame.bond_i[bonds], frame.bond_j[bonds]
        pos = self.config.position
        return {"time": (np.array([t for t, _ in self.cracks], float), "s"),
                "bond": (bonds, ""), "node_i": (i.astype(np.int64), ""),
                "node_j": (j.astype(np.int64), ""),
                "position": (0.5 * (pos[i] + pos[j]).reshape(-1, 3), "m"),
                "kind": (self.config.kind[bonds].astype(np.int64), "")}

    def summary(self, seconds: dict, interrupted: bool) -> dict:
        value, node, when = self.best
        kinds = self.config.kind[[b for _, b in self.cracks]] if self.cracks else []
        concrete = [(t, b) for (t, b), k in zip(self.cracks, kinds) if k == cc.CONCRETE]
        first = concrete[0] if concrete else None
        pos = self.config.position
        diff = max(self.difference) if self.difference else float("nan")
        rule = bool(diff <= LIMIT_DIFFERENCE_C)
        cracked = bool(concrete)
        frame = self.config.frame
        return {
            "peak_cracking_index": {"value": value, "time_h": when / HOUR,
                                    "position": pos[node].tolist()},
            "cracked": cracked,
            "first_crack_time_h": None if first is None else first[0] / HOUR,
            "first_crack_position": None if first is None else (0.5 * (
                pos[frame.bond_i[first[1]]] + pos[frame.bond_j[first[1]]])).tolist(),
            "broken_bonds": len(concrete),
            "interface_debonded_bonds": int(sum(k == cc.INTERFACE for k in kinds)),
            "max_temperature_difference_C": diff,
            "rule_20C_passed": rule,
            "rule_and_mechanics_agree": rule == (not cracked),
            "peak_temperature_C": max(self.peak_temperature, default=float("nan")),
            "n_intervals": len(self.times) - 1,
            "cg_iterations": int(sum(self.iterations)),
            "cg_worst_residual": self.residual,
            "thermal_seconds": seconds["thermal"],
            "mechanics_seconds": seconds["mechanics"],
            "n_particles": self.config.n_particles, "n_bonds": self.config.n_bonds,
            "interrupted": bool(interrupted),
        }

    def index_table(self) -> dict:
        out = {"times": (np.array(self.times), "s"),
               "node_peak": (self.peak, ""), "node_peak_time": (self.peak_time, "s"),
               "field_at_peak": (self.field_at_peak, ""),
               "section_nodes": (self.config.section, ""),
               "cg_iterations": (np.array(self.iterations), ""),
               "position": (self.config.position, "m")}
        for g in cc.GROUPS:
            out[g] = (np.array(self.group_index[g]), "")
            out[f"{g}_stress"] = (np.array(self.stress[g]), "Pa")
        if self.history is not None:
            out["history"] = (np.stack(self.history), "")
        return out

    def result(self, scene, state, carry, coupled, seconds: dict,
               interrupted: bool) -> Result:
        temp, alpha = (np.asarray(a) for a in coupled.node_fields(state))
        final = ThermalFinal(temperature=temp, hydration=alpha,
                             position=self.config.position, state=(state, carry))
        return Result(times=np.array(self.times), receivers={}, energy={}, final=final,
                      dt=coupled.dt, critical_dt=float(coupled.h_crit or float("nan")),
                      scene=scene, receiver_nodes={},
                      summary=self.summary(seconds, interrupted),
                      interrupted=interrupted,
                      fields={"cracks": self.crack_table(),
                              "cracking_index": self.index_table()})
