"""The memory a scene needs, estimated from its dimensions before anything is
allocated, against the memory there is: one that cannot fit is refused with a
``MemoryLimitError`` (an ``InputError``: the CLI prints its one line and exits 2)
naming the estimate and what is available, instead of dying in numpy or XLA.

Where it is checked:

- ``lattice_bytes``: ``dshaft.lattice.fcc_box`` and ``chain``, before they lay out
  a lattice (the candidate grid, the nodes and the bond table), in host memory;
- ``run_bytes``: ``dshaft.run`` on a mechanics scene, before its arrays go to the
  device (state, kernel arrays, the compiled step's temporaries), in the memory of
  the device the run uses: an accelerator's own, or the host's on CPU.

The costs per candidate point, node and bond are calibrated on the peak resident
memory measured on CPU for FCC blocks of 55k to 864k nodes on each kernel
(stencil, generic, with and without rotations) in float64 and float32, the
critical time step's included: the estimates fall within about 25 % of the
measured peaks (hence the "~" in the messages); a fixed ``RUN_OVERHEAD`` stands
for the runtime and the compiler.
Available memory: ``MemAvailable`` of ``/proc/meminfo`` (or the cgroup's limit
less its use where that is smaller) for the host, ``bytes_limit - bytes_in_use``
of ``Device.memory_stats()`` for an accelerator; where neither can be read the
check passes.
"""

from __future__ import annotations

import os

import jax

from dshaft.errors import MemoryLimitError

GIB = 2**30

# What the process needs besides the scene's arrays to run one (the XLA runtime and
# the compiler's working memory).
RUN_OVERHEAD = 256 * 2**20


def lattice_bytes(n_candidates: int, n_nodes: int, n_bonds: int) -> int:
    """Peak host bytes of laying out a lattice: its integer candidate grid, the
    nodes kept and the bond table with its temporaries (``lattice.fcc_box``)."""
    return 64 * n_candidates + 48 * n_nodes + 96 * n_bonds


def run_bytes(n_particles: int, n_bonds: int, itemsize: int, *, stencil: bool,
              rotations: bool = False, shear: bool = False) -> int:
    """Peak bytes of one mechanics run besides the scene's own host arrays (the
    critical time step, state, parameters, kernel arrays and the step's
    temporaries), with ``itemsize`` the working float's bytes (8 or 4) and the
    kernel ("stencil" or not) and features the run compiles. (Unbonded contacts'
    neighbour lists are not counted.)"""
    node = 50 + 24 * itemsize * (2 if rotations else 1)
    if stencil:
        bond = 90 + 4 * itemsize
    elif rotations or shear:
        bond = 380 + 24 * itemsize
    else:
        bond = 150 + 8 * itemsize
    return RUN_OVERHEAD + n_particles * node + n_bonds * bond


def host_available() -> int | None:
    """Bytes of host memory available now, or None where it cannot be read."""
    found = []
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
                    break
    except (OSError, ValueError, IndexError):
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (OSError, ValueError, AttributeError):
            pass
    try:  # a container's own limit (cgroup v2)
        with open("/sys/fs/cgroup/memory.max") as f:
            limit = f.read().strip()
        if limit != "max":
            with open("/sys/fs/cgroup/memory.current") as f:
                found.append(int(limit) - int(f.read().strip()))
    except (OSError, ValueError):
        pass
    return min(found) if found else None


def device_available(device=None) -> tuple[int | None, str]:
    """(bytes available, where) on ``device`` (default: the first device, where
    ``dshaft.run`` runs): host memory for a CPU, the accelerator's own otherwise."""
    device = device or jax.devices()[0]
    if device.platform == "cpu":
        return host_available(), "host memory"
    try:
        stats = device.memory_stats() or {}
    except Exception:  # not every backend reports it
        stats = {}
    if "bytes_limit" not in stats:
        return None, f"{device.platform} memory"
    free = int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    return free, f"{device.platform} memory of {device.device_kind}"


def gib(n: float) -> str:
    """Bytes as GiB for a message: three figures, thousands separated above 1000."""
    value = n / GIB
    return f"{value:,.0f}" if value >= 1000 else f"{value:.3g}"


def require(what: str, need: int, available: int | None, where: str, hint: str) -> None:
    """Refuse (``MemoryLimitError``) when ``need`` bytes exceed ``available``."""
    if available is not None and need > available:
        raise MemoryLimitError(
            f"{what} needs ~{gib(need)} GiB of {where}, {gib(max(available, 0))} GiB "
            f"available; {hint}")
