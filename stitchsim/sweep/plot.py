"""Sweep plots (matplotlib, imported lazily): exit error per axis, robot feasibility map.

* ``exit_error_vs_<field>.png`` for each swept field: the reference exit error (mm) of
  every finished variant against that field's value, one colour per planner, a faint line
  through the variants that share the other axes' values and, in bold, the mean over them.
* ``feasibility_map.png`` (when the spec runs the robot check and sweeps at least two
  fields): axis 1 against axis 2, one panel per planner, each variant coloured by its
  verdict (feasible, infeasible, or failed when the run or the check did not finish); with
  more than two axes the variants that differ only in the other axes share a square, and
  the last drawn (failed over infeasible over feasible) shows.

Rows come from the results CSV (strings); only those of the spec's variants are used.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from stitchsim.errors import InputError
from stitchsim.files import atomic_path
from stitchsim.sweep.spec import SweepSpec

VERDICT_COLOURS = {"feasible": "tab:green", "infeasible": "tab:red", "failed": "tab:gray"}


def check_matplotlib() -> None:
    """InputError unless matplotlib can be imported (checked before the sweep runs).

    Raises:
        InputError: matplotlib is not installed.
    """
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise InputError("check_matplotlib", None,
                         "plots need matplotlib: pip install 'stitchsim[plot]'") from None


def _figure(width_in: float, height_in: float):
    check_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _positions(spec: SweepSpec, field: str, rows: list[dict[str, str]]):
    """x positions of a field's cells: numbers, or category indices for text values."""
    cells = [r[field] for r in rows]
    try:
        return [float(c) for c in cells], None
    except ValueError:
        axis = next(a for a in spec.axes if a.field == field)
        labels = [str(v) for v in axis.values]
        return [labels.index(c) if c in labels else -1 for c in cells], labels


def _filename(field: str) -> str:
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in field)


def plot_sweep(spec: SweepSpec, rows: list[dict[str, str]], folder: str | Path) -> list[Path]:
    """Write the sweep's PNGs into ``folder`` (created); return their paths.

    Args:
        spec: the sweep spec.
        rows: the results CSV's rows (``table.read_rows``); rows of other variants are
            ignored.
        folder: where the PNGs go (module docstring).

    Returns:
        The PNG files written: one per swept field, then the feasibility map if drawn.

    Raises:
        InputError: matplotlib is not installed.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ids = {v.variant_id for v in spec.variants}
    rows = [r for r in rows if r.get("variant_id") in ids]
    written = [_plot_error(spec, rows, field, folder) for field in spec.fields]
    if spec.feasibility and len(spec.fields) >= 2:
        written.append(_plot_feasibility(spec, rows, folder))
    return written


def _plot_error(spec: SweepSpec, rows: list[dict[str, str]], field: str, folder: Path) -> Path:
    fig = _figure(6.0, 4.0)
    ax = fig.add_subplot()
    for k, planner in enumerate(spec.planners):
        mine = [r for r in rows if r["planner"] == planner and r["status"] == "ok"]
        if not mine:
            continue
        x, labels = _positions(spec, field, mine)
        y = [float(r["exit_error_mm"]) for r in mine]
        colour = f"C{k}"
        ax.scatter(x, y, s=18, color=colour, alpha=0.6, label=planner)
        if spec.axes[spec.fields.index(field)].kind != "uniform":
            # a faint line through each set of the other axes' values, the mean in bold
            others = [f for f in spec.fields if f != field]
            lines: dict[tuple[str, ...], list[tuple[float, float]]] = defaultdict(list)
            means: dict[float, list[float]] = defaultdict(list)
            for r, xi, yi in zip(mine, x, y, strict=True):
                lines[tuple(r[f] for f in others)].append((xi, yi))
                means[xi].append(yi)
            if others:
                for points in lines.values():
                    ax.plot(*zip(*sorted(points), strict=True), color=colour, lw=0.6,
                            alpha=0.35)
            xs = sorted(means)
            ax.plot(xs, [sum(means[v]) / len(means[v]) for v in xs], color=colour, lw=1.6)
        if labels is not None:
            ax.set_xticks(range(len(labels)), labels)
    failed = sum(1 for r in rows if r["status"] != "ok")
    ax.set_xlabel(field)
    ax.set_ylabel("exit error (mm, reference)")
    title = f"{spec.base.name}: exit error vs {field}"
    ax.set_title(title + (f" ({failed} failed not shown)" if failed else ""), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(title="planner", fontsize=8)
    path = folder / f"exit_error_vs_{_filename(field)}.png"
    with atomic_path(path) as temporary:
        fig.savefig(temporary, dpi=120, format="png")
    return path


def _plot_feasibility(spec: SweepSpec, rows: list[dict[str, str]], folder: Path) -> Path:
    fx, fy = spec.fields[0], spec.fields[1]
    fig = _figure(4.2 * len(spec.planners), 3.8)
    panels = fig.subplots(1, len(spec.planners), squeeze=False)[0]
    for ax, planner in zip(panels, spec.planners, strict=True):
        mine = [r for r in rows if r["planner"] == planner]
        if mine:
            x, xlabels = _positions(spec, fx, mine)
            y, ylabels = _positions(spec, fy, mine)
            verdicts = [(r.get("feasibility") or "failed") if r["status"] == "ok" else "failed"
                        for r in mine]
            for verdict, colour in VERDICT_COLOURS.items():
                pts = [(a, b) for a, b, v in zip(x, y, verdicts, strict=True) if v == verdict]
                if pts:
                    ax.scatter(*zip(*pts, strict=True), s=60, marker="s", color=colour,
                               label=verdict)
            if xlabels is not None:
                ax.set_xticks(range(len(xlabels)), xlabels)
            if ylabels is not None:
                ax.set_yticks(range(len(ylabels)), ylabels)
            ax.legend(fontsize=8)
        ax.set_title(f"robot feasibility, planner {planner}", fontsize=9)
        ax.set_xlabel(fx)
        ax.set_ylabel(fy)
        ax.grid(alpha=0.3)
    path = folder / "feasibility_map.png"
    with atomic_path(path) as temporary:
        fig.savefig(temporary, dpi=120, format="png")
    return path
