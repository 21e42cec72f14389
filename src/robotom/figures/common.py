"""What every figure shares: sizes, colours, markers, panels, checks, saving.

Everything is drawn on :class:`matplotlib.figure.Figure` objects rendered by
the Agg backend; pyplot's global state is never touched. Units: cm, s, rad.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import RobotomError
from ..io import atomic_write_bytes
from ..runfolder import RunData
from ..worlds import World, make_world

#: size of one panel (inches) and resolution of the PNG files
PANEL = 4.0
DPI = 110

STRATEGY_LABELS = {
    "straight_line": "straight line (SLE)",
    "tom_single": "ToM, best model",
    "tom_ensemble": "ToM, ensemble",
}
STRATEGY_COLORS = {"straight_line": "tab:orange", "tom_single": "tab:blue", "tom_ensemble": "tab:purple"}
#: widths and dashes such that paths drawn on top of each other stay visible
STRATEGY_STYLES = {
    "straight_line": dict(lw=3.0, ls="-"),
    "tom_single": dict(lw=1.8, ls="-"),
    "tom_ensemble": dict(lw=1.5, ls=(0, (4, 2))),
}
STRATEGY_MARKERS = {"straight_line": "o", "tom_single": "s", "tom_ensemble": "^"}
#: line colours; green is kept for traps
PALETTE = (
    "tab:blue", "tab:orange", "tab:red", "tab:purple", "tab:brown",
    "tab:pink", "tab:gray", "tab:olive", "tab:cyan", "navy",
)
TRAP_COLOR = "tab:green"


def _new_figure(rows: int, cols: int, width: float = PANEL, height: float = PANEL):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(cols * width, rows * height + 0.6), dpi=DPI, layout="constrained")
    axes = np.atleast_2d(fig.subplots(rows, cols, squeeze=False))
    return fig, axes


def _save(fig: Any, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _check_run(run: RunData, world: World) -> None:
    where = run.path if run.path is not None else run.env
    for what, layers in (("actor", run.actor_layers), ("models", run.model_layers)):
        if layers[0] != world.n_inputs or layers[-1] != world.n_outputs:
            raise RobotomError(
                f"{where}: {what} layers {list(layers)} do not fit world {world.name!r} "
                f"({world.n_inputs} inputs, {world.n_outputs} outputs)"
            )


def _square_limits(ax: Any, points: np.ndarray, margin: float = 0.12) -> None:
    """Equal-aspect square view containing ``points`` ``(n, 2)`` (non-finite ignored)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.size == 0:
        p = np.zeros((1, 2))
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = 0.5 * (lo + hi)
    half = max(0.5 * float((hi - lo).max()), 5.0) * (1.0 + margin)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal", adjustable="box")


def _xy_axes(ax: Any) -> None:
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.grid(True, alpha=0.3)


def _mark_light(ax: Any, xy: Sequence[float], label: str | None = "light") -> None:
    ax.plot([xy[0]], [xy[1]], "x", color="black", ms=10, mew=2.5, label=label, zorder=5)


def _mark_trap(ax: Any, xy: Sequence[float], radius: float | None, label: str | None = "trap") -> None:
    ax.plot([xy[0]], [xy[1]], "x", color=TRAP_COLOR, ms=10, mew=2.5, label=label, zorder=5)
    if radius is not None:
        from matplotlib.patches import Circle

        ax.add_patch(Circle(xy, radius, fill=False, ec=TRAP_COLOR, lw=1.2, zorder=4))


def _mark_start(ax: Any, pose: Sequence[float], label: str | None = "start", arrow: float = 0.0) -> None:
    ax.plot([pose[0]], [pose[1]], "o", mfc="black", mec="black", ms=6, label=label, zorder=6)
    if arrow > 0:
        ax.annotate(
            "", xy=(pose[0] + arrow * math.cos(pose[2]), pose[1] + arrow * math.sin(pose[2])),
            xytext=(pose[0], pose[1]), arrowprops=dict(arrowstyle="->", color="black", lw=1.0), zorder=6,
        )


def _ordered(runs: Mapping[str, list[RunData]]) -> list[tuple[str, list[RunData], World]]:
    out = []
    for env, rs in runs.items():
        if not rs:
            continue
        world = make_world(env)
        for r in rs:
            if r.env != env:
                where = r.path if r.path is not None else "a run"
                raise RobotomError(f"{where}: is a run of world {r.env!r}, listed under {env!r}")
            _check_run(r, world)
        out.append((env, list(rs), world))
    if not out:
        raise RobotomError("no runs to make figures from")
    return out


def _band(ax: Any, x: np.ndarray, ys: list[np.ndarray], color: str, label: str, **kw: Any) -> None:
    """Mean line and a min..max band of several equally long series."""
    y = np.vstack(ys)
    with np.errstate(all="ignore"):
        mean = np.nanmean(y, axis=0)
    ax.plot(x, mean, color=color, lw=2, label=label, **kw)
    if y.shape[0] > 1:
        ax.fill_between(x, np.nanmin(y, axis=0), np.nanmax(y, axis=0), color=color, alpha=0.2, lw=0)

