"""How well the fast worlds model the engines: agreement and calibration.

* :func:`agreement`: the same controllers under the same lights, free
  running in the engine and in the fast world; the per-step position gap
  (cm) between the two paths, with the engine's noise off and on.
* :func:`calibrate`: the fast world's body parameters fitted to the
  engine's transitions. For every step of every engine trajectory the
  network's outputs are known (they are a function of the engine's pose,
  robotom's sensors and the network), so the fast world's ``move`` can be
  put at the engine's pose with those outputs; Gauss-Newton (central
  differences, a few parameters) minimises the squared one-step gap of
  position and heading (heading in cm at :data:`robotom.rollout.HEADING_SCALE`).
  The fit says which values the engine behaves as; the fast world's defaults
  are the engine's own constants (Enki's e-puck: 12.8 cm/s and 5.1 cm) or the
  values the engine's car was built to realise (:mod:`robotom.engines.physx`).

``robotom compare-worlds --env ENV`` prints both; ``tests/test_engines.py``
holds the engines to the tolerances the README states.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controller import forward, layer_sizes, n_params
from ..rollout import HEADING_SCALE, rollout
from ..worlds.base import Scene, World
from . import engine_world

#: the body parameters fitted per world (the rest are sizes the engine fixes or robotom's sensors)
CALIBRATED = {"car": ("max_speed", "max_steering"), "car-trap": ("max_speed", "max_steering"),
              "epuck": ("max_wheel_speed", "axle")}


@dataclass(frozen=True)
class Probe:
    """Controllers and lights to compare the worlds on: random 2-4-2 (or 4-4-2) networks
    with weights drawn from N(0, ``scale``^2), lights at random angles in the world's range."""

    controllers: int = 20
    lights: int = 8
    scale: float = 1.0
    seed: int = 0

    def make(self, world: World) -> tuple[np.ndarray, tuple[int, ...], Scene]:
        rng = np.random.default_rng(self.seed)
        layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
        params = rng.normal(0.0, self.scale, (self.controllers, n_params(layers)))
        angle = rng.uniform(-np.pi, np.pi, self.lights)
        dist = rng.uniform(*world.light_distance_range, self.lights)
        lights = dist[:, None] * np.c_[np.cos(angle), np.sin(angle)]
        traps = world.trap_distance * np.c_[np.cos(angle), np.sin(angle)]
        return params, layers, Scene.make(lights, traps)


def _gaps(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Per-step position gaps (cm) between paths ``a`` and ``b`` (``(..., T + 1, 3)``)."""
    d = np.linalg.norm(a[..., 1:, :2] - b[..., 1:, :2], axis=-1)
    return {
        "mean_cm": float(d.mean()),
        "median_cm": float(np.median(d)),
        "p90_cm": float(np.quantile(d, 0.9)),
        "max_cm": float(d.max()),
        "final_mean_cm": float(d[..., -1].mean()),
    }


def agreement(world: World, engine: str, probe: Probe = Probe()) -> dict[str, Any]:
    """Free-running paths of the probe's controllers in the fast world and in ``engine``."""
    params, layers, scene = probe.make(world)
    fast = rollout(world, params, layers, scene)
    from . import ENGINES

    quiet = rollout(engine_world(world, engine, False), params, layers, scene)
    out: dict[str, Any] = {"noise_off": _gaps(quiet, fast)}
    if ENGINES[engine].noisy:
        out["noise_on"] = _gaps(rollout(engine_world(world, engine, True), params, layers, scene), fast)
    out["onestep"] = onestep_gap(world, params, layers, scene, quiet)
    out["path_extent_cm"] = float(
        np.linalg.norm(fast[..., :2] - fast[..., :1, :2], axis=-1).max(axis=-1).mean()
    )
    return out


def _transitions(
    world: World, params: np.ndarray, layers: tuple[int, ...], scene: Scene, traj: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses at t, the outputs the networks gave there, and the poses at t + 1 (flattened)."""
    n_p, n_k = traj.shape[:2]
    pose = traj[:, :, :-1]
    lights = np.broadcast_to(scene.lights[None, :, None], pose.shape[:-1] + (2,))
    traps = np.broadcast_to(scene.traps[None, :, None], pose.shape[:-1] + (2,))
    y = np.clip(forward(params[:, None, None], layers, world.sense(pose, lights, traps)), -1.0, 1.0)
    return pose.reshape(-1, 3), y.reshape(-1, y.shape[-1]), traj[:, :, 1:].reshape(-1, 3)


def _residual(world: World, pose: np.ndarray, y: np.ndarray, nxt: np.ndarray) -> np.ndarray:
    d = world.move(pose, y) - nxt
    d[:, 2] = HEADING_SCALE * (d[:, 2] - 2 * np.pi * np.round(d[:, 2] / (2 * np.pi)))
    return d.reshape(-1)


def onestep_gap(world: World, params: np.ndarray, layers: tuple[int, ...], scene: Scene, traj: np.ndarray) -> dict[str, float]:
    """The fast world's one-step position error (cm) from the engine's poses."""
    pose, y, nxt = _transitions(world, params, layers, scene, traj)
    d = np.linalg.norm(world.move(pose, y)[:, :2] - nxt[:, :2], axis=-1)
    return {"mean_cm": float(d.mean()), "max_cm": float(d.max())}


def calibrate(world: World, engine: str, probe: Probe = Probe(), iterations: int = 8) -> dict[str, Any]:
    """The fast world's body parameters (:data:`CALIBRATED`) fitted to ``engine``'s transitions
    (noise off), by Gauss-Newton; returns the defaults, the fit and the one-step gaps."""
    params, layers, scene = probe.make(world)
    traj = rollout(engine_world(world, engine, False), params, layers, scene)
    pose, y, nxt = _transitions(world, params, layers, scene, traj)
    names = CALIBRATED[world.name]
    theta = np.array([float(getattr(world, n)) for n in names])

    def at(th: np.ndarray) -> World:
        return dataclasses.replace(world, **dict(zip(names, (float(v) for v in th))))

    def cost(th: np.ndarray) -> float:
        r = _residual(at(th), pose, y, nxt)
        return float(r @ r)

    start = cost(theta)
    for _ in range(iterations):
        r = _residual(at(theta), pose, y, nxt)
        jac = np.empty((r.size, theta.size))
        for j in range(theta.size):
            h = 1e-6 * max(1.0, abs(theta[j]))
            up, down = theta.copy(), theta.copy()
            up[j] += h
            down[j] -= h
            jac[:, j] = (_residual(at(up), pose, y, nxt) - _residual(at(down), pose, y, nxt)) / (2 * h)
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        if not cost(theta + step) < cost(theta):
            break
        theta = theta + step
    n = pose.shape[0]
    return {
        "parameters": list(names),
        "default": {k: float(getattr(world, k)) for k in names},
        "fitted": {k: float(v) for k, v in zip(names, theta)},
        "rms_onestep_default": float(np.sqrt(start / n)),
        "rms_onestep_fitted": float(np.sqrt(cost(theta) / n)),
        "transitions": int(n),
    }
