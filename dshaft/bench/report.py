"""The bench's printed report: one table per section and sub-table, and the
accuracy plots (``--plots DIR``)."""

from __future__ import annotations

import os


def fmt(x, digits: int = 3) -> str:
    """A table cell: '-' for None, strings as they are, numbers to ``digits``."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def table(rows: list[dict], columns: list | None = None) -> str:
    """Rows as a right-aligned text table (columns: every key, in first-seen order,
    unless given)."""
    if columns is None:
        columns = list(dict.fromkeys(c for r in rows for c in r))
    cells = [[str(c) for c in columns]]
    cells += [[fmt(r.get(c)) for c in columns] for r in rows]
    widths = [max(len(row[k]) for row in cells) for k in range(len(columns))]
    lines = ["  ".join(v.rjust(w) for v, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _is_rows(value) -> bool:
    return isinstance(value, list) and bool(value) and isinstance(value[0], dict)


def _print_part(name: str, value) -> None:
    if isinstance(value, dict) and "results" in value:  # a registered sub-table
        value = value["results"]
    if _is_rows(value):
        print(f"-- {name}")
        print(table(value))
    elif isinstance(value, dict) and "rows" in value:
        print(f"-- {name}")
        for key, extra in value.items():
            if key != "rows":
                print(f"   {key}: {extra}")
        print(table(value["rows"]))
    else:
        print(f"-- {name}: {value}")


def print_section(key: str, title: str, res: dict) -> None:
    """Print one section's result: its method, its rows, then each named part."""
    print(f"\n== {key}. {title} ==")
    if "skipped" in res:
        print("skipped:", res["skipped"])
        return
    if "method" in res:
        print("method:", res["method"])
    if _is_rows(res.get("rows")):
        print(table(res["rows"]))
    for name, value in res.items():
        if name not in ("method", "rows"):
            _print_part(name, value)


def plots(results: dict, directory: str) -> list[str]:
    """Run time against error of the chain and P-wave sweeps (section 3), one PNG
    each in ``directory``; returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(directory, exist_ok=True)
    acc = results.get("3", {})
    written = []
    for case in ("chain", "pwave"):
        rows = acc.get(case)
        if not rows:
            continue
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.loglog([r["seconds"] for r in rows], [r["error"] for r in rows], "o-")
        for r in rows:
            ax.annotate(f"{r['safety']:g}", (r["seconds"], r["error"]), fontsize=7)
        ax.set_xlabel("run time, s")
        ax.set_ylabel("relative error")
        ax.set_title(f"{case}: dt sweep (labels: dt / h_crit)")
        path = os.path.join(directory, f"pareto_{case}.png")
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written
