"""TOML scene files: a builder and its arguments, then how to run it.

```toml
[scene]
builder = "ball_stack"       # any builder in dshaft.scenes.BUILDERS
n_balls = 9                  # that builder's keyword arguments
[run]
duration = 10.0              # the keyword arguments of dshaft.run
receivers = { velocity = [8] }
```
"""

from __future__ import annotations

import inspect

from dshaft import checks, scenes
from dshaft.errors import InputError
from dshaft.scenes import BUILDERS, simple, thermal
from dshaft.thermal.hydration import from_table


RUN_KEYS = ("duration", "n_steps", "dt", "receivers", "sample_every", "energy", "probes",
            "safety", "snapshots", "snapshot_path", "tol", "max_iterations")


def read_scene_file(path):
    """(scene, run kwargs) from a TOML file with [scene] builder = ... and [run]."""
    doc = checks.read_toml(path, f"scene file {str(path)!r}")
    return scene_from_dict(doc, where=str(path))


def scene_from_dict(doc: dict, where: str = "scene file"):
    """(scene, run kwargs) from a parsed scene file."""
    checks.unknown_keys(f"{where} (top level)", doc, ["scene", "run"])
    if "scene" not in doc or "builder" not in doc["scene"]:
        raise InputError(f"{where}: needs a [scene] table with builder = \"...\"")
    spec = dict(doc["scene"])
    name = spec.pop("builder")
    checks.choice(f"{where}: [scene] builder", name, BUILDERS)
    fn = getattr(simple, name, None) or getattr(thermal, name, None) or getattr(
        scenes, name)
    valid = [p for p in inspect.signature(fn).parameters]
    checks.unknown_keys(f"{where}: [scene] for {name}", spec, valid)
    spec = _build_nested(name, spec)
    try:
        scene = fn(**spec)
    except TypeError as exc:
        raise InputError(f"{where}: [scene] {exc}") from None
    run = dict(doc.get("run", {}))
    checks.unknown_keys(f"{where}: [run]", run, RUN_KEYS)
    return scene, run


def _build_nested(builder: str, spec: dict) -> dict:
    """Tables inside [scene] (e.g. [scene.mix], [scene.soil]) become their objects."""
    if builder in ("drilled_shaft", "curing_shaft"):
        for key, cls in (("mix", "Mix"), ("soil", "Soil")):
            if isinstance(spec.get(key), dict):
                spec[key] = from_table(cls, spec[key], where=f"[scene.{key}]")
    return spec
