"""Site files: the shafts of a site, their records and the jobs to run on each.

```toml
[site]
name = "Pier 4"                         # optional

[[shafts]]
name = "P4-1"                           # letters, digits, '.', '-', '_' (no '__')
length = 9.0                            # m, head to toe
diameter = 0.5                          # m, nominal
wave_speed = 3950.0                     # m/s, the concrete's bar speed (4000)
density = 2400.0                        # kg/m^3 (2400)
toe = "soil"                            # soil, rock or free (soil)
cage_diameter = 0.35                    # m, the reinforcing cage (TIP)
soil = [{ top = 0.0, bottom = 4.0, shear_wave_speed = 180.0 }]  # dshaft.SoilLayer
mix = { binder = 400.0, w_cm = 0.42 }   # dshaft.thermal.Mix fields
ground = { conductivity = 1.5 }         # dshaft.thermal.Soil fields (curing, TIP)
pour = { placement_temperature = 25.0, air_temperature = 25.0, h_conv = 10.0 }
records = { sonic_echo = ["records/P4-1.csv"] }   # per record group, paths

[[shafts.jobs]]
kind = "sonic_echo"                     # dshaft.site.registry.kinds()
name = "quick"                          # optional: tells two jobs of a kind apart
max_defects = 1                         # the kind's options
```

Paths are relative to the site file. ``read_site`` checks everything it can
before anything runs: every error is an ``InputError`` that names the file and
the entry (``site.toml: shafts[2].jobs[0].kind='foo' is not one of ...``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from pathlib import Path
from typing import Any

from dshaft import checks, thermal
from dshaft._version import __version__
from dshaft.errors import InputError
from dshaft.scenes.piles import TOES, SoilLayer
from dshaft.site.jobs import JobKind, Option
from dshaft.site.registry import kinds

TOP_KEYS = ("site", "shafts")
SITE_KEYS = ("name", "description")
SHAFT_KEYS = ("name", "length", "diameter", "wave_speed", "density", "toe",
              "cage_diameter", "soil", "mix", "ground", "pour", "records", "jobs")
POUR_KEYS = ("placement_temperature", "air_temperature", "h_conv")
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclasses.dataclass(frozen=True)
class Job:
    """One job on one shaft: its ``kind`` (``handler`` runs it), an optional
    ``name``, its ``options`` (every option of the kind, defaults filled in,
    paths absolute) and ``where`` it stands in the site file."""

    shaft: str
    kind: str
    name: str
    options: dict
    where: str
    handler: JobKind

    @property
    def id(self) -> str:
        """``<shaft>__<kind>[__<name>]``: the name of the job's files."""
        return "__".join([self.shaft, self.kind] + ([self.name] if self.name else []))


@dataclasses.dataclass(frozen=True)
class Shaft:
    """One shaft (SI units; see the module docstring): ``soil`` the
    ``dshaft.SoilLayer`` log, ``mix`` a ``dshaft.thermal.Mix`` (or None for the
    default), ``ground`` a ``dshaft.thermal.Soil`` (or None), ``pour`` the
    placement conditions, ``records`` group -> absolute paths."""

    name: str
    length: float
    diameter: float
    wave_speed: float = 4000.0
    density: float = 2400.0
    toe: str = "soil"
    cage_diameter: float | None = None
    soil: tuple = ()
    mix: Any = None
    ground: Any = None
    pour: dict = dataclasses.field(default_factory=dict)
    records: dict = dataclasses.field(default_factory=dict)
    jobs: tuple = ()
    where: str = ""


@dataclasses.dataclass(frozen=True)
class Site:
    """A parsed site file: its ``name``, ``path`` and ``shafts``."""

    name: str
    path: str
    shafts: tuple

    def jobs(self) -> list[tuple[Shaft, Job]]:
        return [(shaft, job) for shaft in self.shafts for job in shaft.jobs]


def read_site(path, kinds_by_name: dict | None = None) -> Site:
    """The ``Site`` of a TOML site file (module docstring). ``kinds_by_name``:
    the job kinds it may name (default ``dshaft.site.registry.kinds()``)."""
    path = Path(path)
    doc = checks.read_toml(path, f"site file {str(path)!r}")
    reader = _Reader(path, kinds() if kinds_by_name is None else kinds_by_name)
    return reader.site(doc)


def digest(shaft: Shaft, job: Job) -> str:
    """sha256 of everything a job's result depends on: the dshaft version, the
    shaft (but its other jobs), the job's options and the contents of the files
    it reads (its records and path options)."""
    files = [*shaft.records.get(job.handler.records, ())] + [
        job.options[o.name] for o in job.handler.options
        if o.type == "path" and job.options[o.name] is not None]
    described = {f.name: getattr(shaft, f.name) for f in dataclasses.fields(shaft)
                 if f.name not in ("jobs", "records", "where")}
    # A path option counts by its contents (in "files"), not where the site lies.
    options = {name: Path(value).name if value in files else value
               for name, value in job.options.items()}
    doc = {"version": __version__, "shaft": _jsonable(described),
           "job": {"kind": job.kind, "name": job.name, "options": _jsonable(options)},
           "files": [_file_hash(p) for p in files]}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _file_hash(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _jsonable(value):
    if dataclasses.is_dataclass(value):
        return _jsonable(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


class _Reader:
    """Reads one site file; ``self.path`` prefixes every error."""

    def __init__(self, path: Path, kinds_by_name: dict):
        self.path, self.kinds = path, kinds_by_name
        self.groups = sorted({k.records for k in kinds_by_name.values() if k.records})

    def error(self, message: str) -> InputError:
        return InputError(f"{self.path}: {message}")

    def site(self, doc: dict) -> Site:
        self.keys("the top level", doc, TOP_KEYS)
        head = doc.get("site", {})
        if not isinstance(head, dict):
            raise self.error("[site] must be a table")
        self.keys("[site]", head, SITE_KEYS)
        shafts = doc.get("shafts")
        if not isinstance(shafts, list) or not shafts:
            raise self.error("needs at least one [[shafts]] table")
        built = tuple(self.shaft(table, f"shafts[{i}]")
                      for i, table in enumerate(shafts))
        self.unique([s.name for s in built], [s.where for s in built], "shaft name")
        name = head.get("name", self.path.stem)
        return Site(name=str(name), path=str(self.path), shafts=built)

    def keys(self, where: str, table: dict, valid) -> None:
        try:
            checks.unknown_keys(where, table, valid)
        except InputError as exc:
            raise self.error(str(exc)) from None

    def unique(self, names: list, wheres: list, what: str) -> None:
        seen = {}
        for name, where in zip(names, wheres):
            if name in seen:
                raise self.error(f"{where}: {what} {name!r} is also {seen[name]}'s")
            seen[name] = where

    def shaft(self, table, where: str) -> Shaft:
        if not isinstance(table, dict):
            raise self.error(f"{where} must be a table")
        self.keys(where, table, SHAFT_KEYS)
        name = self.name(table, where, required=True)
        numbers = {key: self.number(table, where, key, unit, default)
                   for key, unit, default in (("length", "m", None),
                                              ("diameter", "m", None),
                                              ("wave_speed", "m/s", 4000.0),
                                              ("density", "kg/m^3", 2400.0),
                                              ("cage_diameter", "m", False))}
        toe = self.text(table, where, "toe", "soil", TOES)
        partial = Shaft(name=name, toe=toe, where=where, **numbers)
        shaft = dataclasses.replace(
            partial, soil=self.soil(table.get("soil", []), f"{where}.soil"),
            mix=self.thermal_table(table, where, "mix", thermal.Mix),
            ground=self.thermal_table(table, where, "ground", thermal.Soil),
            pour=self.pour(table.get("pour", {}), f"{where}.pour"),
            records=self.records(table.get("records", {}), f"{where}.records"))
        jobs = table.get("jobs", [])
        if not isinstance(jobs, list) or not jobs:
            raise self.error(f"{where} ({name}) has no jobs: give [[shafts.jobs]] "
                             "tables")
        built = tuple(self.job(shaft, job, f"{where}.jobs[{j}]")
                      for j, job in enumerate(jobs))
        self.unique([j.id for j in built], [j.where for j in built], "job")
        return dataclasses.replace(shaft, jobs=built)

    def name(self, table: dict, where: str, required: bool) -> str:
        if "name" not in table:
            if required:
                raise self.error(f"{where}.name is missing (the shaft's name)")
            return ""
        name = table["name"]
        if not isinstance(name, str) or not NAME.match(name) or "__" in name:
            raise self.error(f"{where}.name={name!r} must be a string of letters, "
                             "digits, '.', '-' and '_' (no '__'), starting with a "
                             "letter or digit")
        return name

    def number(self, table: dict, where: str, key: str, unit: str, default):
        """A positive number; ``default`` None: required, False: optional."""
        if key not in table:
            if default is None:
                raise self.error(f"{where}.{key} is missing ({unit})")
            return None if default is False else default
        value = table[key]
        try:
            checks.scalars(**{key: value})
            checks.positive(key, value, unit)
        except InputError:
            raise self.error(f"{where}.{key}={value!r} must be a number > 0 "
                             f"({unit})") from None
        return float(value)

    def text(self, table: dict, where: str, key: str, default: str, options):
        value = table.get(key, default)
        try:
            checks.choice(f"{where}.{key}", value, options)
        except InputError as exc:
            raise self.error(str(exc)) from None
        return value

    def soil(self, layers, where: str) -> tuple:
        if not isinstance(layers, list):
            raise self.error(f"{where} must be a list of layer tables (top, bottom, "
                             "shear_wave_speed[, density, poisson])")
        fields = [f.name for f in dataclasses.fields(SoilLayer)]
        built = []
        for k, layer in enumerate(layers):
            at = f"{where}[{k}]"
            if not isinstance(layer, dict):
                raise self.error(f"{at} must be a table of {', '.join(fields)}")
            self.keys(at, layer, fields)
            built.append(self.construct(at, SoilLayer, layer))
        return tuple(built)

    def thermal_table(self, table: dict, where: str, key: str, cls):
        if key not in table:
            return None
        value, at = table[key], f"{where}.{key}"
        if not isinstance(value, dict):
            raise self.error(f"{at} must be a table of {cls.__name__} fields")
        self.keys(at, value, [f.name for f in dataclasses.fields(cls)])
        for name, number in value.items():
            if not isinstance(number, int | float) or isinstance(number, bool):
                raise self.error(f"{at}.{name}={number!r} must be a number")
        return self.construct(at, cls, value)

    def construct(self, where: str, cls, values: dict):
        try:
            return cls(**values)
        except TypeError as exc:  # a field missing
            raise self.error(f"{where}: {exc}") from None
        except InputError as exc:
            raise self.error(f"{where}: {exc}") from None

    def pour(self, table, where: str) -> dict:
        if not isinstance(table, dict):
            raise self.error(f"{where} must be a table of {', '.join(POUR_KEYS)}")
        self.keys(where, table, POUR_KEYS)
        for key, value in table.items():
            if key == "air_temperature" and isinstance(value, dict):
                continue  # a series {"times", "values"}: drilled_shaft checks it
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise self.error(f"{where}.{key}={value!r} must be a number")
        return dict(table)

    def records(self, table, where: str) -> dict:
        if not isinstance(table, dict):
            raise self.error(f"{where} must be a table of record groups "
                             f"({', '.join(self.groups)}) -> paths")
        self.keys(where, table, self.groups)
        out = {}
        for group, paths in table.items():
            paths = [paths] if isinstance(paths, str) else paths
            if not isinstance(paths, list) or not paths:
                raise self.error(f"{where}.{group} must be a path or a list of them")
            out[group] = tuple(self.file(p, f"{where}.{group}[{k}]")
                               for k, p in enumerate(paths))
        return out

    def file(self, value, where: str) -> str:
        if not isinstance(value, str):
            raise self.error(f"{where}={value!r} must be a path (a string)")
        path = Path(value)
        path = path if path.is_absolute() else self.path.parent / path
        if not path.is_file():
            raise self.error(f"{where}={value!r} does not exist ({path}; paths are "
                             "relative to the site file)")
        return str(path.resolve())

    def job(self, shaft: Shaft, table, where: str) -> Job:
        if not isinstance(table, dict):
            raise self.error(f"{where} must be a table")
        if "kind" not in table:
            raise self.error(f"{where}.kind is missing (one of "
                             f"{', '.join(map(repr, self.kinds))})")
        kind = self.text(table, where, "kind", None, list(self.kinds))
        handler = self.kinds[kind]
        valid = ["kind", "name"] + [o.name for o in handler.options]
        self.keys(f"{where} ({kind})", table, valid)
        if handler.records and not shaft.records.get(handler.records):
            raise self.error(f"{where}: a {kind!r} job needs the shaft's records."
                             f"{handler.records} (give {shaft.where}.records)")
        options = {o.name: self.option(o, table, f"{where}.{o.name}")
                   for o in handler.options}
        job = Job(shaft=shaft.name, kind=kind, name=self.name(table, where, False),
                  options=options, where=where, handler=handler)
        if handler.check is not None:
            try:
                handler.check(shaft, job)
            except InputError as exc:
                raise self.error(f"{where} ({kind}): {exc}") from None
        return job

    def option(self, option: Option, table: dict, where: str):
        if option.name not in table:
            if option.required:
                raise self.error(f"{where} is missing ({option.help})")
            return option.default
        value = table[option.name]
        _check_type(option, value, lambda message: self.error(f"{where}={value!r} "
                                                               f"{message}"))
        if option.choices and value not in option.choices:
            raise self.error(f"{where}={value!r} is not one of "
                             f"{', '.join(map(repr, option.choices))}")
        if option.type == "path":
            return self.file(value, where)
        if option.type == "float":
            return float(value)
        if option.type == "floats":
            return [float(v) for v in value]
        return value


def _number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


TYPE_TESTS = {
    "float": (_number, "must be a number"),
    "int": (lambda v: isinstance(v, int) and not isinstance(v, bool),
            "must be a whole number"),
    "bool": (lambda v: isinstance(v, bool), "must be true or false"),
    "str": (lambda v: isinstance(v, str), "must be a string"),
    "path": (lambda v: isinstance(v, str), "must be a path (a string)"),
    "floats": (lambda v: isinstance(v, list) and all(_number(x) for x in v),
               "must be a list of numbers"),
    "table": (lambda v: isinstance(v, dict), "must be a table"),
}


def _check_type(option: Option, value, error) -> None:
    test, message = TYPE_TESTS[option.type]
    if not test(value):
        raise error(f"{message} ({option.help})" if option.help else message)
