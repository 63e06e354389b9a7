"""HDF5 result files (h5py). TOML scene files are read by ``dshaft.scenes.files``.

A result file holds:

- ``/times`` (n_samples,) s;
- ``/receivers/<quantity>`` (n_samples, n_receivers, 3) with attribute ``nodes`` and
  ``unit``; quantities position (m), velocity (m/s), acceleration (m/s^2), force (N);
- ``/energy/<term>`` (n_samples,) J;
- ``/probes/<field>`` (n_samples, n_probes) for thermal runs (temperature in degC,
  hydration dimensionless), with ``/probes/points`` (n_probes, 3) m;
- ``/final/position`` (N, 3) m and ``/final/velocity`` (N, 3) m/s (mechanics);
  ``/final/temperature`` (N,) degC (thermal);
- ``/fields/<group>/<name>``: a run's own arrays (a curing run's ``cracks`` list
  and ``cracking_index`` history), each with its unit as attribute;
- root attributes: ``builder``, ``builder_args`` (JSON), ``dt`` (s), ``critical_dt``,
  ``interrupted``, ``dshaft_version``, and ``summary`` (JSON); group ``/params``
  holds each scalar or array parameter, with the SI unit as attribute.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from dshaft._util import concrete
from dshaft._version import __version__
from dshaft.errors import InputError

UNITS = {
    "position": "m",
    "displacement": "m",
    "velocity": "m/s",
    "acceleration": "m/s^2",
    "force": "N",
    "temperature": "degC",
    "hydration": "1",
}
def _np(x):
    v = concrete(x)
    return np.asarray(v if v is not None else x)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.generic, np.ndarray)) or hasattr(obj, "shape"):
        arr = _np(obj)
        return arr.tolist()
    return obj


def _write_params(group, params, unit_of, prefix=""):
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            _write_params(group, value, unit_of, prefix=f"{name}.")
        elif isinstance(value, (list, tuple)):
            for k, item in enumerate(value):
                if isinstance(item, dict):
                    _write_params(group, item, unit_of, prefix=f"{name}[{k}].")
        elif value is not None and not isinstance(value, str):
            ds = group.create_dataset(name, data=_np(value))
            ds.attrs["unit"] = unit_of(name)


def save_result(result, path) -> None:
    """Write a ``dshaft.Result`` to HDF5 (layout in the module docstring)."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    config = result.scene.config
    with h5py.File(path, "w") as f:
        f.create_dataset("times", data=_np(result.times)).attrs["unit"] = "s"
        rec = f.create_group("receivers")
        for q, values in result.receivers.items():
            ds = rec.create_dataset(q, data=_np(values))
            ds.attrs["unit"] = UNITS.get(q, "")
            ds.attrs["nodes"] = np.asarray(result.receiver_nodes.get(q, []), np.int64)
        en = f.create_group("energy")
        for k, values in result.energy.items():
            en.create_dataset(k, data=_np(values)).attrs["unit"] = "J"
        if result.probes:
            pr = f.create_group("probes")
            for k, values in result.probes.items():
                ds = pr.create_dataset(k, data=_np(values))
                ds.attrs["unit"] = "m" if k == "points" else UNITS.get(k, "")
        fin = f.create_group("final")
        for name in ("position", "velocity", "temperature", "hydration"):
            value = getattr(result.final, name, None)
            if value is not None:
                fin.create_dataset(name, data=_np(value)).attrs["unit"] = UNITS.get(name, "")
        _write_params(f.create_group("params"), result.scene.params, config.param_unit)
        fields = f.create_group("fields")
        for group, arrays in getattr(result, "fields", {}).items():
            g = fields.create_group(group)
            for name, (value, unit_name) in arrays.items():
                g.create_dataset(name, data=_np(value)).attrs["unit"] = unit_name
        f.attrs["builder"] = config.builder
        f.attrs["builder_args"] = json.dumps(dict(config.builder_args))
        f.attrs["dt"] = float(result.dt)
        f.attrs["critical_dt"] = float(result.critical_dt)
        f.attrs["interrupted"] = bool(result.interrupted)
        f.attrs["dshaft_version"] = __version__
        f.attrs["summary"] = json.dumps(_jsonable(result.summary))


class LoadedResult:
    """A result read back from HDF5: the same field names as ``dshaft.Result``."""

    def __init__(self, **fields):
        self.__dict__.update(fields)

    def __repr__(self):
        return f"LoadedResult({self.builder}, {len(self.times)} samples)"


def load(path) -> LoadedResult:
    """Read a file written by ``Result.save``; a missing or foreign file raises."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"result file {str(path)!r} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"{str(path)!r} is not a readable HDF5 file ({exc})") from None
    with f:
        if "times" not in f or "builder" not in f.attrs:
            raise InputError(f"{str(path)!r} is not a dshaft result file (no /times)")
        groups = {}
        for g in ("receivers", "energy", "probes", "final", "params"):
            groups[g] = {k: np.asarray(v) for k, v in f[g].items()} if g in f else {}
        nodes = {k: list(f["receivers"][k].attrs["nodes"]) for k in groups["receivers"]}
        final = LoadedResult(**groups["final"])
        fields = ({g: {k: np.asarray(v) for k, v in f["fields"][g].items()}
                   for g in f["fields"]} if "fields" in f else {})
        return LoadedResult(
            times=np.asarray(f["times"]),
            receivers=groups["receivers"],
            receiver_nodes=nodes,
            energy=groups["energy"],
            probes=groups["probes"],
            final=final,
            params=groups["params"],
            builder=str(f.attrs["builder"]),
            builder_args=json.loads(f.attrs["builder_args"]),
            dt=float(f.attrs["dt"]),
            critical_dt=float(f.attrs["critical_dt"]),
            interrupted=bool(f.attrs["interrupted"]),
            summary=json.loads(f.attrs["summary"]),
            fields=fields,
            version=str(f.attrs["dshaft_version"]),
        )
