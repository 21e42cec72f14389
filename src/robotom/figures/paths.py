"""Paths in the plane: Figures 7 (the actors), 9 (EEA's progress) and 11 (exploitation).

Paths are re-simulated from the saved networks with the package's own
rollout, so a figure shows exactly the physics the run used.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..exploitation import STRATEGIES
from ..placement import ring_scene
from ..rollout import rollout
from ..runfolder import RunData
from ..worlds import Scene
from .common import (
    PALETTE,
    PANEL,
    STRATEGY_COLORS,
    STRATEGY_LABELS,
    STRATEGY_MARKERS,
    STRATEGY_STYLES,
    TRAP_COLOR,
    _mark_light,
    _mark_start,
    _mark_trap,
    _new_figure,
    _ordered,
    _square_limits,
    _xy_axes,
)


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
