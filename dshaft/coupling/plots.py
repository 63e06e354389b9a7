"""Figures of a curing-stress run (issue 13): the cracking index against time at the
centre, the cage and the surface; a vertical section of the index at its peak; the
crack map. Drawn from ``Result.fields`` (a run's or a loaded file's), on
``matplotlib.figure.Figure`` objects (no pyplot state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dshaft.coupling.curing import GROUPS

DPI = 120
HOUR = 3600.0


def _axes(figsize):
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="tight")
    return fig, fig.add_subplot()


def _fields(result) -> tuple[dict, dict]:
    fields = result.fields
    index = {k: v[0] if isinstance(v, tuple) else v
             for k, v in fields["cracking_index"].items()}
    cracks = {k: v[0] if isinstance(v, tuple) else v for k, v in fields["cracks"].items()}
    return index, cracks


def index_history(path: Path, result) -> None:
    """The largest cracking index of the centre, cage and surface regions (middle
    third of the length) against time, with the cracking line at 1."""
    index, _ = _fields(result)
    fig, ax = _axes((6, 3.5))
    t = index["times"] / HOUR
    for g in GROUPS:
        ax.plot(t, index[g], label=g)
    ax.axhline(1.0, color="k", lw=0.7, ls="--", label="cracks")
    ax.set(xlabel="time (h)", ylabel="cracking index (stress / strength)",
           title="Cracking index, middle third of the shaft")
    ax.legend()
    fig.savefig(path, dpi=DPI)


def index_section(path: Path, result) -> None:
    """The cracking index on the vertical section y = 0 at the moment of its peak."""
    index, _ = _fields(result)
    nodes = index["section_nodes"].astype(int)
    pos = index["position"][nodes]
    value = index["field_at_peak"][nodes]
    fig, ax = _axes((4, 7))
    sc = ax.scatter(pos[:, 0], pos[:, 2], c=value, s=12, cmap="magma", vmin=0.0,
                    vmax=max(1.0, float(np.max(value, initial=0.0))))
    fig.colorbar(sc, ax=ax, label="cracking index")
    when = result.summary.get("peak_cracking_index", {}).get("time_h", float("nan"))
    ax.set(xlabel="x (m)", ylabel="z (m)", aspect="equal",
           title=f"Section y = 0 at the peak ({when:.1f} h)")
    fig.savefig(path, dpi=DPI)


def crack_map(path: Path, result) -> None:
    """Broken bonds, radius against depth, coloured by the hour they broke
    (concrete cracks dots, shaft-soil debonding crosses)."""
    _, cracks = _fields(result)
    fig, ax = _axes((4, 7))
    pos = np.asarray(cracks["position"]).reshape(-1, 3)
    r = np.hypot(pos[:, 0], pos[:, 1])
    kind = np.asarray(cracks["kind"])
    hours = np.asarray(cracks["time"]) / HOUR
    if len(r):
        for k, marker, label in ((1, "o", "concrete"), (2, "x", "interface")):
            sel = kind == k
            if sel.any():
                sc = ax.scatter(r[sel], pos[sel, 2], c=hours[sel], marker=marker, s=10,
                                cmap="viridis", label=label, vmin=hours.min(),
                                vmax=hours.max())
        fig.colorbar(sc, ax=ax, label="time (h)")
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no cracks", transform=ax.transAxes, ha="center")
    ax.set(xlabel="r (m)", ylabel="z (m)", title="Crack map")
    fig.savefig(path, dpi=DPI)


def save_all(result, stem) -> list[Path]:
    """The three figures as ``<stem>_index.png``, ``_section.png``, ``_cracks.png``."""
    stem = Path(stem)
    paths = [stem.with_name(stem.name + f"_{s}.png") for s in ("index", "section",
                                                                "cracks")]
    for draw, p in zip((index_history, index_section, crack_map), paths):
        draw(p, result)
    return paths
