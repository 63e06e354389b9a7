"""The site's one-page summary: ``DIR/site_summary.html`` (the counts, a table of
every job with its status, seconds and one-line result or error, then one plot
per shaft) and ``DIR/plots/<shaft>.png``.

A shaft's plot is its elevation: depth down, the section over the nominal one
across, with each finished job's ``profiles`` (a line and its band) and
``bands`` (shaded depth ranges, e.g. a found defect), and under it each job's
``headline``. matplotlib draws without pyplot (no global backend is chosen).
"""

from __future__ import annotations

import html
import os
from pathlib import Path

PAGE = "site_summary.html"
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")
TOE_CLIP = 0.97  # profiles are drawn down to this fraction of the length
STATUS_COLOURS = {"done": "#d9f2d9", "skipped": "#e6eef7", "failed": "#f7d4d4"}


def plot_path(out_dir: Path, shaft_name: str) -> Path:
    return Path(out_dir) / "plots" / f"{shaft_name}.png"


def _cell(text) -> str:
    return f"<td>{html.escape('' if text is None else str(text))}</td>"


def _row(entry: dict) -> str:
    result = entry.get("result") or {}
    said = entry["error"] if entry["status"] == "failed" else result.get("headline", "")
    colour = STATUS_COLOURS.get(entry["status"], "#ffffff")
    job = entry["kind"] + (f" ({entry['name']})" if entry["name"] else "")
    seconds = f"{entry['seconds']:.1f}" if entry.get("seconds") is not None else ""
    return (f'<tr style="background:{colour}">' + _cell(entry["shaft"]) + _cell(job)
            + _cell(entry["status"]) + _cell(seconds) + _cell(said) + "</tr>")


def write_page(out_dir: Path, site, doc: dict) -> Path:
    """The summary page of the report ``doc`` (written atomically)."""
    out_dir = Path(out_dir)
    c = doc["counts"]
    left = doc["seconds_left"]
    state = ("complete" if doc["complete"] else "interrupted" if doc["interrupted"]
             else "running")
    counts = ", ".join(f"{k} {v}" for k, v in c.items())
    if left is not None and state == "running":
        counts += f"; about {left:.0f} s left"
    rows = "\n".join(_row(entry) for entry in doc["jobs"])
    figures = "\n".join(
        f'<figure><img src="plots/{html.escape(s.name)}.png" alt="{html.escape(s.name)}">'
        f"</figure>" for s in site.shafts if plot_path(out_dir, s.name).exists())
    text = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(site.name)}: site summary</title>
<style>body{{font-family:sans-serif;margin:1em}} table{{border-collapse:collapse;
font-size:90%}} td,th{{border:1px solid #bbb;padding:2px 6px;text-align:left}}
figure{{display:inline-block;margin:4px}} img{{width:300px}}</style></head><body>
<h2>{html.escape(site.name)}</h2>
<p>{html.escape(state)} ({html.escape(doc['updated'])}): {html.escape(counts)}.
Executor {html.escape(str(doc['executor']))}, {doc['workers']} workers.</p>
<table><tr><th>shaft</th><th>job</th><th>status</th><th>s</th><th>result</th></tr>
{rows}
</table>
{figures}
</body></html>
"""
    path = out_dir / PAGE
    tmp = path.with_name(f".{PAGE}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def draw_shaft(out_dir: Path, shaft, entries: list[dict]) -> Path:
    """``DIR/plots/<shaft>.png`` from the shaft's finished jobs' entries."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 5.0), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.16, 0.3, 0.8, 0.62))
    ax.axvline(1.0, color="0.6", lw=0.8)
    ax.axhline(shaft.length, color="0.3", lw=0.8, ls="--")
    k = 0
    for entry in entries:
        result = entry.get("result") or {}
        for profile in result.get("profiles", []):
            _profile(ax, profile, COLOURS[k % len(COLOURS)], shaft.length)
            k += 1
        for band in result.get("bands", []):
            ax.axhspan(band["top"], band["bottom"], color="tab:red", alpha=0.15)
            ax.text(ax.get_xlim()[0], band["top"], f" {band['label']}", fontsize=7,
                    va="top", color="tab:red")
    ax.set_ylim(shaft.length * 1.1, 0.0)
    ax.set_xlabel("section / nominal")
    ax.set_ylabel("depth (m)")
    ax.set_title(f"{shaft.name}: {shaft.length:g} m x {shaft.diameter:g} m",
                 fontsize=10)
    if k:
        ax.legend(fontsize=6, loc="lower left")
    fig.text(0.02, 0.2, "\n".join(_headline(e) for e in entries), fontsize=6,
             va="top", family="monospace", wrap=True)
    path = plot_path(out_dir, shaft.name)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp)
    os.replace(tmp, path)
    return path


def _profile(ax, profile: dict, colour: str, length: float) -> None:
    """A profile down to just above the toe (below it, a sonic-echo profile falls
    to the toe's impedance and would squeeze the shaft's)."""
    depth, value = profile["depth"], profile["value"]
    shown = [d is not None and d <= TOE_CLIP * length for d in depth]
    pairs = [(d, v) for d, v, s in zip(depth, value, shown) if v is not None and s]
    if not pairs:
        return
    ax.plot([v for _, v in pairs], [d for d, _ in pairs], color=colour, lw=1.2,
            label=profile.get("label", ""))
    if profile.get("low") and profile.get("high"):
        band = [(d, lo, hi) for d, lo, hi, s in zip(depth, profile["low"],
                                                    profile["high"], shown)
                if lo is not None and hi is not None and s]
        ax.fill_betweenx([b[0] for b in band], [b[1] for b in band],
                         [b[2] for b in band], color=colour, alpha=0.2, lw=0)


def _headline(entry: dict, width: int = 62) -> str:
    said = (entry.get("error") if entry["status"] == "failed"
            else (entry.get("result") or {}).get("headline", ""))
    text = f"{entry['kind']}: {entry['status']}: {said or ''}"
    return text if len(text) <= width else text[:width - 3] + "..."
