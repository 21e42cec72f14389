"""Figure 12: the actor's network beside the best reconstructed model."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..controller import forward
from ..runfolder import RunData
from ..worlds import World
from .common import PANEL, _new_figure, _ordered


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
