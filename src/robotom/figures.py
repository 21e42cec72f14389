"""The paper's figures (7, 8, 9, 11, 12 and EEA vs random) from saved runs.

A run is one folder written by the pipeline:

* ``report.json``: ``env`` (the world's name), ``world`` (its parameters,
  not used here: the figures use ``make_world(env)``), ``errors`` (per
  strategy ``mean`` and ``per_trap``), ``history`` (per EEA cycle
  ``trajectories`` and ``heldout_best``, cm) and ``random.history`` (the
  same for the random-placement observer);
* ``data.npz``: the actor's and the models' networks, the EEA traces, the
  best model after every cycle and the exploitation results (see
  :func:`load_run`).

:func:`load_run` reads one folder into a :class:`RunData` (any missing or
malformed file is a :class:`~robotom.errors.RobotomError` naming it);
:func:`make_figures` writes the PNG files. Paths are re-simulated from the
saved networks with the package's own rollout, so a figure shows exactly the
physics the run used.

Everything is drawn on :class:`matplotlib.figure.Figure` objects rendered by
the Agg backend; pyplot's global state is never touched. Units: cm, s, rad.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .controller import forward, n_params
from .errors import RobotomError
from .exploitation import STRATEGIES
from .io import atomic_write_bytes
from .placement import ring_scene
from .rollout import rollout
from .worlds import Scene, World, make_world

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

FIGURE_FILES = (
    "fig7_actor_trajectories.png",
    "fig8_observer_progress.png",
    "fig9_eea_progress.png",
    "fig11_exploitation.png",
    "fig12_network_comparison.png",
    "fig_eea_vs_random.png",
)

NPZ_ARRAYS = (
    "actor_params", "actor_layers", "model_params", "model_layers", "trace",
    "trace_random", "cycle_best", "exploit_trap_angles",
)


# ---------------------------------------------------------------------------
# loading runs
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RunData:
    """One finished run, as read from its folder by :func:`load_run`."""

    env: str  #: world name ("car", "car-trap", "epuck", ...)
    actor_params: np.ndarray  #: (N_w,) the actor's network
    actor_layers: tuple[int, ...]
    model_params: np.ndarray  #: (M, N_w) the observer's models, best first
    model_layers: tuple[int, ...]
    trace: np.ndarray  #: (G,) EEA best bank distance per trajectory, per generation
    trace_random: np.ndarray  #: (G,) the same for random light placement
    cycle_best: np.ndarray  #: (C, N_w) best model after each EEA cycle
    exploit_trap_angles: np.ndarray  #: (n_traps,) rad
    exploit_light_angles: dict[str, np.ndarray]  #: strategy -> (n_traps,) rad
    exploit_errors: dict[str, np.ndarray]  #: strategy -> (n_traps,) cm
    history: tuple[dict[str, Any], ...]  #: EEA per-cycle entries of report.json
    random_history: tuple[dict[str, Any], ...]  #: the random observer's entries
    report: dict[str, Any] = field(repr=False)  #: the whole report.json
    path: Path | None = None  #: the run folder, for messages

    @property
    def best_model(self) -> np.ndarray:
        return self.model_params[0]

    def cycle_trajectories(self) -> list[int]:
        """Bank size of each row of ``cycle_best`` (from the history when it fits)."""
        c = self.cycle_best.shape[0]
        if len(self.history) == c:
            return [int(h["trajectories"]) for h in self.history]
        return list(range(1, c + 1))

    def world(self) -> World:
        return make_world(self.env)


def _bad(path: Path, msg: str) -> RobotomError:
    return RobotomError(f"{path}: {msg}")


def _layers(arrays: Mapping[str, np.ndarray], key: str, path: Path) -> tuple[int, ...]:
    a = arrays[key]
    if a.ndim != 1 or a.size < 2 or not np.issubdtype(a.dtype, np.integer) or np.any(a < 1):
        raise _bad(path, f"'{key}' must be a list of at least two positive integers")
    return tuple(int(n) for n in a)


def _float_array(arrays: Mapping[str, np.ndarray], key: str, ndim: int, path: Path) -> np.ndarray:
    a = arrays[key]
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)) or a.ndim != ndim:
        raise _bad(path, f"'{key}' must be a {ndim}-d array of numbers, got shape {list(a.shape)} ({a.dtype})")
    return np.asarray(a, dtype=np.float64)


def _history(value: Any, where: str, path: Path) -> tuple[dict[str, Any], ...]:
    if not isinstance(value, list) or not all(isinstance(h, dict) for h in value):
        raise _bad(path, f"'{where}' must be a list of objects")
    for i, h in enumerate(value):
        t = h.get("trajectories")
        if not isinstance(t, int) or isinstance(t, bool):
            raise _bad(path, f"'{where}'[{i}] has no integer 'trajectories'")
        hb = h.get("heldout_best")
        if hb is not None and (isinstance(hb, bool) or not isinstance(hb, (int, float))):
            raise _bad(path, f"'{where}'[{i}]: 'heldout_best' must be a number")
    return tuple(value)


def _read_report(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "report.json"
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise RobotomError(f"{path}: missing (not a finished run folder?)") from None
    except OSError as exc:
        raise RobotomError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        report = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _bad(path, f"not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(report, dict):
        raise _bad(path, "expected a JSON object")
    if not isinstance(report.get("env"), str):
        raise _bad(path, "missing 'env' (the world's name)")
    if not isinstance(report.get("errors"), dict):
        raise _bad(path, "missing 'errors'")
    random = report.get("random")
    if not isinstance(random, dict):
        raise _bad(path, "missing 'random' (the random-placement observer)")
    report["history"] = list(_history(report.get("history"), "history", path))
    random["history"] = list(_history(random.get("history"), "random.history", path))
    return report


def _read_npz(run_dir: Path) -> dict[str, np.ndarray]:
    path = run_dir / "data.npz"
    if not path.is_file():
        raise RobotomError(f"{path}: missing (not a finished run folder?)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile, pickle or format errors of any kind
        raise _bad(path, f"not a readable .npz file ({type(exc).__name__}: {exc})") from None
    needed = list(NPZ_ARRAYS)
    for s in STRATEGIES:
        needed += [f"exploit_light_angles_{s}", f"exploit_errors_{s}"]
    missing = [k for k in needed if k not in arrays]
    if missing:
        raise _bad(path, f"missing array(s) {', '.join(missing)}")
    return arrays


def load_run(run_dir: str | Path) -> RunData:
    """Read one run folder (``report.json`` and ``data.npz``), checked.

    Raises :class:`RobotomError` with a one-line message naming the file for
    a missing or malformed file.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RobotomError(f"{run_dir}: not a run folder (no such directory)")
    report = _read_report(run_dir)
    arrays = _read_npz(run_dir)
    npz = run_dir / "data.npz"

    actor_layers = _layers(arrays, "actor_layers", npz)
    model_layers = _layers(arrays, "model_layers", npz)
    actor = _float_array(arrays, "actor_params", 1, npz)
    if actor.size != n_params(actor_layers):
        raise _bad(npz, f"'actor_params' has {actor.size} numbers, layers {list(actor_layers)} need {n_params(actor_layers)}")
    n_w = n_params(model_layers)
    models = _float_array(arrays, "model_params", 2, npz)
    cycle_best = _float_array(arrays, "cycle_best", 2, npz)
    for key, a in (("model_params", models), ("cycle_best", cycle_best)):
        if a.shape[0] < 1 or a.shape[1] != n_w:
            raise _bad(npz, f"'{key}' has shape {list(a.shape)}, layers {list(model_layers)} need (n, {n_w})")
    trace = _float_array(arrays, "trace", 1, npz)
    trace_random = _float_array(arrays, "trace_random", 1, npz)
    traps = _float_array(arrays, "exploit_trap_angles", 1, npz)
    lights, errors = {}, {}
    for s in STRATEGIES:
        for store, key in ((lights, f"exploit_light_angles_{s}"), (errors, f"exploit_errors_{s}")):
            a = _float_array(arrays, key, 1, npz)
            if a.shape != traps.shape:
                raise _bad(npz, f"'{key}' has {a.size} entries, 'exploit_trap_angles' {traps.size}")
            store[s] = a
    return RunData(
        env=report["env"],
        actor_params=actor,
        actor_layers=actor_layers,
        model_params=models,
        model_layers=model_layers,
        trace=trace,
        trace_random=trace_random,
        cycle_best=cycle_best,
        exploit_trap_angles=traps,
        exploit_light_angles=lights,
        exploit_errors=errors,
        history=tuple(report["history"]),
        random_history=tuple(report["random"]["history"]),
        report=report,
        path=run_dir,
    )


def load_runs(root: str | Path) -> dict[str, list[RunData]]:
    """Every run folder directly under ``root`` (those with a ``report.json``), by world.

    Runs are in folder-name order within a world.
    """
    root = Path(root)
    if not root.is_dir():
        raise RobotomError(f"{root}: no such directory")
    runs: dict[str, list[RunData]] = {}
    for d in sorted(p for p in root.iterdir() if (p / "report.json").is_file()):
        run = load_run(d)
        runs.setdefault(run.env, []).append(run)
    if not runs:
        raise RobotomError(f"{root}: no run folders (folders with a report.json) found")
    return runs


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------
# the figures
# ---------------------------------------------------------------------------


def fig7_actor_trajectories(runs: Mapping[str, list[RunData]], n_starts: int = 8, start_radius: float = 15.0) -> Any:
    """Figure 7: the run-0 actor of each world from ``n_starts`` starts.

    Starts lie on a circle of ``start_radius`` cm around the origin, each
    facing outwards (so some face the light and some away); one light at
    ``light_distance`` on the +x axis; in trap worlds the trap at
    ``trap_distance``, 0.3 rad off that axis.
    """
    worlds = _ordered(runs)
    fig, axes = _new_figure(1, len(worlds), PANEL + 0.4, PANEL + 0.4)
    ang = 2 * np.pi * np.arange(n_starts) / n_starts
    starts = np.c_[start_radius * np.cos(ang), start_radius * np.sin(ang), ang]
    for ax, (env, rs, world) in zip(axes[0], worlds):
        run = rs[0]
        light = np.array([world.light_distance, 0.0])
        trap = None
        if world.trap_sensors:
            trap = world.trap_distance * np.array([math.cos(0.3), math.sin(0.3)])
        scene = Scene.make(np.tile(light, (n_starts, 1)), None if trap is None else np.tile(trap, (n_starts, 1)), starts)
        traj = rollout(world, run.actor_params[None], run.actor_layers, scene)[0]
        for i in range(n_starts):
            ax.plot(traj[i, :, 0], traj[i, :, 1], color=PALETTE[i % len(PALETTE)], lw=1.4,
                    label="actor's paths" if i == 0 else None)
            _mark_start(ax, starts[i], "start (arrow: heading)" if i == 0 else None, arrow=6.0)
        _mark_light(ax, light)
        pts = [traj[..., :2].reshape(-1, 2), light[None]]
        if trap is not None:
            _mark_trap(ax, trap, world.trap_radius, f"trap (r = {world.trap_radius:g} cm)")
            pts.append(trap[None])
        _square_limits(ax, np.concatenate(pts))
        _xy_axes(ax)
        ax.set_title(f"{env}: {world.steps} steps of {world.dt:g} s", fontsize=10)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(
        "Figure 7. Behaviour of the learned actors (run 0) from different starting positions\n"
        "(black circle = start, black cross = light, green cross = trap)", fontsize=10,
    )
    return fig


def _normalised(trace: np.ndarray) -> np.ndarray:
    t = np.where(np.isfinite(trace), trace, np.nan)
    ok = np.flatnonzero(np.isfinite(t) & (t > 0))
    if ok.size == 0:
        return np.full_like(t, np.nan)
    return t / t[ok[0]]


def fig8_observer_progress(runs: Mapping[str, list[RunData]]) -> Any:
    """Figure 8: total error on a fixed set of lights against generation (LM iteration for "lm").

    The paper's total error is the trajectory distance between actor and
    model summed over all possible light positions, so it is measured on one
    fixed set: here the run's held-out lights (mean distance of the best
    model's paths to the actor's, after each EEA cycle), normalised by its
    value after the first cycle, mean over runs.
    """
    worlds = _ordered(runs)
    fig, axes = _new_figure(1, 1, PANEL * 1.6, PANEL)
    ax = axes[0, 0]
    log_ok = True
    units: set[str] = set()
    for i, (env, rs, _) in enumerate(worlds):
        n = min(len(r.history) for r in rs)
        if n == 0:
            continue
        unit = "iteration" if "iteration" in rs[0].history[0] else "generation"
        units.add(unit)
        x = np.array([float(h.get(unit, c + 1)) for c, h in enumerate(rs[0].history[:n])])
        ys = [_normalised(np.array([float(h["heldout_best"]) for h in r.history[:n]])) for r in rs]
        log_ok &= all(np.all(y[np.isfinite(y)] > 0) for y in ys)
        _band(ax, x, ys, PALETTE[i % len(PALETTE)], f"{env} (mean of {len(rs)} runs)", marker="o", ms=3)
    if log_ok:
        ax.set_yscale("log")
    ax.set_xlabel(" / ".join(sorted(units, key=len)) or "generation")
    ax.set_ylabel("total error / its value after cycle 1")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(
        "Figure 8. Progress of observer learning (EEA): best model's error on a fixed\n"
        "set of held-out lights after each cycle, normalised per run; band = min..max over runs", fontsize=10,
    )
    return fig


def _pick_cycles(n: int) -> list[int]:
    return sorted({c for c in (0, 1, 3, n - 1) if 0 <= c < n})


FIG9_LIGHT_ANGLES = (0.0, 2.1, 4.2)


def fig9_eea_progress(runs: Mapping[str, list[RunData]], light_angles: Sequence[float] = FIG9_LIGHT_ANGLES) -> Any:
    """Figure 9: actor (solid) vs that cycle's best model (dashed), rows = worlds."""
    worlds = _ordered(runs)
    cols = max(len(_pick_cycles(rs[0].cycle_best.shape[0])) for _, rs, _ in worlds)
    fig, axes = _new_figure(len(worlds), cols)
    la = np.asarray(light_angles, dtype=np.float64)
    for row, (env, rs, world) in enumerate(worlds):
        run = rs[0]
        scene = ring_scene(world, la)
        actual = rollout(world, run.actor_params[None], run.actor_layers, scene)[0]
        cycles = _pick_cycles(run.cycle_best.shape[0])
        pred = rollout(world, run.cycle_best[cycles], run.model_layers, scene)
        sizes = run.cycle_trajectories()
        pts = np.concatenate([actual[..., :2].reshape(-1, 2), scene.lights, np.zeros((1, 2))])
        for col in range(cols):
            ax = axes[row, col]
            if col >= len(cycles):
                ax.axis("off")
                continue
            c = cycles[col]
            for k in range(len(scene)):
                color = PALETTE[k % len(PALETTE)]
                ax.plot(actual[k, :, 0], actual[k, :, 1], color=color, lw=1.8,
                        label="actor" if k == 0 else None)
                ax.plot(pred[col, k, :, 0], pred[col, k, :, 1], color=color, lw=1.4, ls="--",
                        label="best model" if k == 0 else None)
                _mark_light(ax, scene.lights[k], "light" if k == 0 else None)
            _mark_start(ax, scene.starts[0], "start")
            _square_limits(ax, pts)
            _xy_axes(ax)
            n_traj = sizes[c]
            title = f"{env}: {n_traj} trajector{'y' if n_traj == 1 else 'ies'}"
            if c < len(run.history) and run.history[c].get("heldout_best") is not None:
                title += f"\nheld-out error {run.history[c]['heldout_best']:.1f} cm"
            ax.set_title(title, fontsize=9)
            if col == 0:
                ax.legend(fontsize=7, loc="best")
    fig.suptitle(
        "Figure 9. Progress of EEA (run 0): actor's paths (solid) and the best model's predictions (dashed)\n"
        f"for lights at angles {', '.join(f'{a:g}' for a in la)} rad; columns: trajectories in the bank",
        fontsize=10,
    )
    return fig


def _sample_traps(n: int) -> list[int]:
    return sorted({(n * j) // 3 for j in range(3)}) if n else []


def fig11_exploitation(runs: Mapping[str, list[RunData]]) -> Any:
    """Figure 11: real paths under the three strategies for 3 traps, and error per trap."""
    worlds = _ordered(runs)
    fig, axes = _new_figure(len(worlds), 4)
    for row, (env, rs, world) in enumerate(worlds):
        run = rs[0]
        theta = run.exploit_trap_angles
        samples = _sample_traps(theta.size)
        for col in range(3):
            ax = axes[row, col]
            if col >= len(samples):
                ax.axis("off")
                continue
            i = samples[col]
            la = np.array([run.exploit_light_angles[s][i] for s in STRATEGIES])
            scene = ring_scene(world, la, np.full(la.shape, theta[i]))
            traj = rollout(world, run.actor_params[None], run.actor_layers, scene)[0]
            for k, s in enumerate(STRATEGIES):
                color = STRATEGY_COLORS[s]
                ax.plot(traj[k, :, 0], traj[k, :, 1], color=color, **STRATEGY_STYLES[s],
                        label=f"{STRATEGY_LABELS[s]}: {run.exploit_errors[s][i]:.1f} cm")
                ax.plot([0, scene.lights[k, 0]], [0, scene.lights[k, 1]], color=color, lw=0.8, ls=":")
                _mark_light(ax, scene.lights[k], "light (dotted: its strategy)" if k == 0 else None)
            _mark_trap(ax, scene.traps[0], world.trap_radius, f"trap (r = {world.trap_radius:g} cm)")
            _mark_start(ax, (0.0, 0.0, 0.0), "start")
            pts = np.concatenate([traj[..., :2].reshape(-1, 2), scene.lights, scene.traps[:1]])
            _square_limits(ax, pts)
            _xy_axes(ax)
            ax.set_title(f"(a) {env}: trap at {theta[i]:.2f} rad", fontsize=9)
            ax.legend(fontsize=6.5, loc="best")
        ax = axes[row, 3]
        for s in STRATEGIES:
            e = run.exploit_errors[s]
            ax.plot(theta, e, marker=STRATEGY_MARKERS[s], ms=3.5, lw=1.2, color=STRATEGY_COLORS[s],
                    label=f"{STRATEGY_LABELS[s]} (mean {e.mean():.1f} cm)")
        ax.axhline(world.trap_radius, color=TRAP_COLOR, ls="--", lw=1, label="trap radius")
        ax.set_xlabel("trap angle (rad)")
        ax.set_ylabel("closest approach to the trap (cm)")
        ax.set_xlim(0, 2 * np.pi)
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.set_title(f"(b) {env}: error per trap", fontsize=9)
        ax.legend(fontsize=6.5, loc="best")
    fig.suptitle(
        "Figure 11. Exploitation (run 0): luring the actor into a trap by placing the light\n"
        "(a) the actor's real paths under each strategy; (b) error = closest approach to the trap",
        fontsize=10,
    )
    return fig


def _arrows(world: World, out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, str]:
    """Arrow components (up = straight ahead, tilted left = turning left) and a colour value.

    Car-like (``speed``, ``steering``): length = speed, angle = steering x pi/2.
    Differential drive (``left_wheel``, ``right_wheel``): length = (l + r)/2,
    angle = (r - l) x pi/4. Other worlds: output 0 as length, output 1 as turning.
    """
    names = tuple(world.output_names)
    if names[:2] == ("left_wheel", "right_wheel"):
        length = 0.5 * (out[..., 0] + out[..., 1])
        turn = 0.5 * (out[..., 1] - out[..., 0])  # in [-1, 1]
        return length, turn, turn, "speed (l + r)/2", "turning (r - l)/2"
    length, turn = out[..., 0], out[..., 1]
    return length, turn, turn, f"{names[0]} output", f"{names[1]} output"


def fig12_network_comparison(runs: Mapping[str, list[RunData]], n_grid: int = 15) -> Any:
    """Figure 12: actor's network vs the best reconstructed model over the light sensors."""
    worlds = _ordered(runs)
    env, rs, world = next((w for w in worlds if w[0] == "car"), worlds[0])
    run = rs[0]
    g = np.linspace(0.0, 1.0, n_grid)
    left, right = np.meshgrid(g, g, indexing="xy")  # x: left sensor, y: right sensor
    x = np.zeros(left.shape + (world.n_inputs,))
    x[..., 0], x[..., 1] = left, right  # trap sensors (if any) stay 0
    nets = (("actor's network", run.actor_params, run.actor_layers),
            ("reconstructed best model", run.best_model, run.model_layers))
    fig, axes = _new_figure(1, 2, PANEL + 0.8, PANEL + 0.4)
    from matplotlib.colors import Normalize

    spacing = 1.0 / (n_grid - 1)
    drawn = []
    for params, layers in ((run.actor_params, run.actor_layers), (run.best_model, run.model_layers)):
        drawn.append(_arrows(world, forward(np.asarray(params), layers, x)))
    # Colour by turning, on a symmetric scale that the larger of the two uses fully.
    vmax = max(0.05, max(float(np.abs(d[2]).max()) for d in drawn))
    norm = Normalize(-vmax, vmax)
    quiver = None
    for ax, (title, _, layers), (length, turn, color, len_name, turn_name) in zip(axes[0], nets, drawn):
        a = turn * (np.pi / 2)
        u, v = -length * np.sin(a), length * np.cos(a)
        quiver = ax.quiver(left, right, u, v, color, cmap="coolwarm", norm=norm, pivot="middle",
                           angles="xy", scale_units="xy", scale=1.0 / (0.9 * spacing), width=0.005,
                           headwidth=3.5, headlength=4.5, headaxislength=4, edgecolor="0.3", linewidth=0.3)
        ax.set_xlim(-0.6 * spacing, 1 + 0.6 * spacing)
        ax.set_ylim(-0.6 * spacing, 1 + 0.6 * spacing)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("left light sensor (0..1)")
        ax.set_ylabel("right light sensor (0..1)")
        ax.set_title(f"{env}: {title}\n(layers {'-'.join(map(str, layers))})", fontsize=9)
    if quiver is not None:
        cb = fig.colorbar(quiver, ax=list(axes[0]), shrink=0.8, pad=0.02)
        cb.set_label(f"{turn_name} (+ = left)")
    extra = " trap sensors at 0;" if world.trap_sensors else ""
    fig.suptitle(
        f"Figure 12. Actor's network vs reconstructed network (run 0 of {env}):{extra}\n"
        f"arrow length = {len_name}, tilt = {turn_name} x pi/2 (up = straight ahead, left = turn left)",
        fontsize=9,
    )
    return fig


def _heldout_curve(histories: list[Sequence[dict[str, Any]]]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Bank sizes seen in every run and each run's held-out error there."""
    per_run = []
    for h in histories:
        d = {int(e["trajectories"]): float(e["heldout_best"]) for e in h if e.get("heldout_best") is not None}
        per_run.append(d)
    per_run = [d for d in per_run if d]
    if not per_run:
        return np.zeros(0), []
    common = sorted(set.intersection(*(set(d) for d in per_run)))
    x = np.asarray(common, dtype=np.float64)
    return x, [np.array([d[n] for n in common]) for d in per_run]


def fig_eea_vs_random(runs: Mapping[str, list[RunData]]) -> Any:
    """Held-out error of the best model vs bank size, EEA vs random light placement."""
    worlds = _ordered(runs)
    fig, axes = _new_figure(1, len(worlds), PANEL + 0.4, PANEL)
    for ax, (env, rs, _) in zip(axes[0], worlds):
        drawn = False
        positive = True
        for label, hists, color in (
            ("EEA (most disagreement)", [r.history for r in rs], "tab:blue"),
            ("random light placement", [r.random_history for r in rs], "tab:orange"),
        ):
            x, ys = _heldout_curve(hists)
            if x.size == 0:
                continue
            _band(ax, x, ys, color, f"{label}, {len(ys)} run{'s' if len(ys) > 1 else ''}", marker="o", ms=4)
            drawn = True
            positive &= all(np.all(y[np.isfinite(y)] > 0) for y in ys)
        if not drawn:
            ax.text(0.5, 0.5, "no held-out errors in these runs", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel("trajectories in the bank")
        ax.set_ylabel("held-out prediction error (cm)")
        if drawn and positive:  # errors span decades once the models fit
            ax.set_yscale("log")
            ax.set_ylim(bottom=max(ax.get_ylim()[0], 1e-3))  # below 10 um is exact recovery
        else:
            ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.set_title(env, fontsize=10)
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if drawn:
            ax.legend(fontsize=7, loc="best")
    fig.suptitle(
        "Active vs passive observation: best model's error on held-out lights\n"
        "(mean over runs, band = min..max)", fontsize=10,
    )
    return fig


FIGURES: dict[str, Callable[[Mapping[str, list[RunData]]], Any]] = dict(
    zip(
        FIGURE_FILES,
        (fig7_actor_trajectories, fig8_observer_progress, fig9_eea_progress,
         fig11_exploitation, fig12_network_comparison, fig_eea_vs_random),
    )
)


def make_figures(runs: Mapping[str, list[RunData]], out_dir: str | Path) -> list[Path]:
    """Write the six figure PNGs under ``out_dir`` (created); returns their paths.

    ``runs`` maps a world name to its finished runs (any subset of worlds;
    worlds with no runs are left out). Each file is written atomically.
    """
    _ordered(runs)  # checks every run once, before anything is drawn
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RobotomError(f"cannot create {out_dir}: {exc.strerror}") from None
    paths = []
    for name, draw in FIGURES.items():
        paths.append(_save(draw(runs), out_dir / name))
    return paths


__all__ = [
    "FIGURE_FILES",
    "RunData",
    "fig11_exploitation",
    "fig12_network_comparison",
    "fig7_actor_trajectories",
    "fig8_observer_progress",
    "fig9_eea_progress",
    "fig_eea_vs_random",
    "load_run",
    "load_runs",
    "make_figures",
]
