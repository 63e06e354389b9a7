"""dshaft.run(devices=N): one lattice sharded along z, identical to one device.

The device count is fixed when jax starts, so the multi-device checks run in a
subprocess with four CPU host devices (``dshaft.bench.sharding``'s ``agree`` and
``grad`` commands, which ``dshaft bench``'s "sharding" section shares); the
argument checks run here, on this process's one device."""

import dataclasses

import jax
import pytest

import dshaft
from dshaft import scenes
from dshaft.bench.sharding import run_with_devices
from dshaft.errors import InputError
from dshaft.mechanics import sharding


def test_sharded_run_matches_one_device():
    # A 4x4x6-cell block (384 particles, damped, random velocities), 200 steps on
    # the stencil's packed loop: nz = 6 splits evenly over 2 devices and unevenly
    # over 4 (the partitioner pads the last slab).
    out = run_with_devices(["agree", '{"cells": [4, 4, 6], "steps": 200}'], timeout=600)
    assert out["backend"] == "stencil/packed"
    scale = out["scale"]
    assert scale["final.displacement"] > 0 and scale["receivers.force"] > 0
    for n in ("2", "4"):
        for name, diff in out[n].items():
            # round-off of the reductions (energies) and of nothing else
            assert diff <= 1e-12 * scale[name], (n, name, diff, scale[name])


def test_sharded_gradient_matches_one_device():
    # jax.grad of a run through dshaft.run (a loaded block with shear springs: the
    # generic bond law on particle arrays split along the particle axis).
    out = run_with_devices(["grad", '{"cells": [2, 2, 4], "steps": 40}'], timeout=600)
    value, slope = out["1"]
    assert slope != 0.0
    for n in ("2", "4"):
        assert out[n][0] == pytest.approx(value, rel=1e-12, abs=0)
        assert out[n][1] == pytest.approx(slope, rel=1e-10, abs=0)


def _tiny():
    return scenes.fcc_block(cells=(1, 1, 2), spacing=0.1, kn=1e5)


@pytest.mark.parametrize("devices", [0, -1, len(jax.devices()) + 1, 1.5, "most", True])
def test_bad_device_counts_are_input_errors(devices):
    with pytest.raises(InputError, match="devices") as info:
        dshaft.run(_tiny(), n_steps=2, dt=1e-5, devices=devices)
    if isinstance(devices, int) and not isinstance(devices, bool):
        message = str(info.value)
        assert f"{len(jax.devices())} " in message
        assert "xla_force_host_platform_device_count" in message


def test_one_device_and_all_are_the_default_path():
    scene = _tiny()
    plain = dshaft.run(scene, n_steps=5, dt=1e-5)
    for devices in (1, "all"):  # (this process has one device)
        res = dshaft.run(scene, n_steps=5, dt=1e-5, devices=devices)
        assert (res.final.displacement == plain.final.displacement).all()


def test_unsupported_scenes_are_refused(monkeypatch):
    cfg = dataclasses.replace(_tiny().config, contact="linear")
    with pytest.raises(InputError, match="unbonded contacts"):
        sharding.check_scene(cfg, None, 2)
    sharding.check_scene(cfg, None, 1)
    # A thermal scene with several devices (pretend this process has two).
    monkeypatch.setattr(sharding, "device_count", lambda devices: 2)
    with pytest.raises(InputError, match="ThermalConfig scenes do not run sharded"):
        dshaft.run(scenes.thermal_slab(spacing=0.1), duration=3600.0, devices=2)


def test_collectives_are_counted_from_hlo_text():
    hlo = "\n".join([
        "  %cp.1 = f64[8,8,1]{2,1,0} collective-permute(%a), channel_id=1",
        "  %ag = f32[4,3]{1,0} all-gather(%b), dimensions={0}",
        "  %ar = (f64[], f64[2]) all-reduce(%c, %d), to_apply=%sum",
        "  %cp.2 = f64[8,8,1]{2,1,0} collective-permute(%e), channel_id=2",
        "  %add = f64[8]{0} add(%x, %y)",
    ])
    assert sharding.collectives(hlo) == {"collective-permute": (2, 2 * 512),
                                         "all-gather": (1, 48), "all-reduce": (1, 24)}


def test_host_device_environment():
    env = sharding.host_device_env(3, {"XLA_FLAGS": "--xla_force_host_platform_device_count=8 --foo"})
    assert env["XLA_FLAGS"] == "--foo --xla_force_host_platform_device_count=3"
    assert env["JAX_PLATFORMS"] == "cpu"
