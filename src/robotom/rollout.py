"""Batched rollouts of networks in a world, and trajectory distances.

:func:`rollout` is what the rest of robotom calls: it runs ``P`` networks on
``K`` scenes for ``T`` steps and returns poses ``(P, K, T + 1, 3)``. It uses
the Numba kernel when the world has one and the NumPy reference otherwise
(a user's world written only in NumPy still works, just slower).
:func:`rollout_reference` is the plain, slow version of the same thing that
the kernel is tested against. Both run lagged networks too (a model's
flat vector with two motor lags after its weights, and delayed networks, with
a sensor delay after them), and clipped networks (an architecture whose
outputs are linear and clipped: :class:`robotom.controller.Layers`).
"""

from __future__ import annotations

from typing import Sequence

import numba
import numpy as np

from . import kernels, precompile
from .controller import clips, delayed_inputs, delays, forward, is_delayed, is_lagged, lags, n_params, state_offsets
from .errors import RobotomError
from .worlds.base import Scene, World

METRICS = {"delta": 0, "position": 1, "blend": 2}
#: trajectory distances of free-running models (``METRICS``) plus the
#: one-step, teacher-forced distance of :func:`onestep_residuals`
ALL_METRICS = (*METRICS, "onestep")

#: cm per radian: how a heading error counts against a position error in the
#: one-step residuals (a 0.1 rad error weighs as much as 1 cm)
HEADING_SCALE = 10.0


def _kernel_spec(world: World) -> tuple[int, np.ndarray, np.ndarray, int] | None:
    """``world.kernel_spec()``, refused unless the kernels know its body code."""
    spec = world.kernel_spec()
    if spec is not None and spec[0] not in kernels.BODIES:
        known = ", ".join(f"{code} ({name})" for code, name in kernels.BODIES.items())
        raise RobotomError(
            f"world {world.name!r} asks for kernel body code {spec[0]!r}, which the kernels "
            f"do not know (known: {known}); set kernel_body = None to use the NumPy reference"
        )
    return spec


def rollout_reference(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, steps: int | None = None
) -> np.ndarray:
    """NumPy rollout, vectorised over (P, K), a Python loop over steps."""
    steps = world.steps if steps is None else int(steps)
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    n_p, n_k = params.shape[0], len(scene)
    out = np.empty((n_p, n_k, steps + 1, 3))
    pose = np.broadcast_to(scene.starts, (n_p, n_k, 3)).copy()
    lights = np.broadcast_to(scene.lights, (n_p, n_k, 2))
    traps = np.broadcast_to(scene.traps, (n_p, n_k, 2))
    w = params[:, None, : n_params(layers)]
    a = lags(params, layers)[:, None, :] if is_lagged(params.shape[1], layers) else None
    d = delays(params, layers)[:, None] if is_delayed(params.shape[1], layers) else None
    m = np.zeros((n_p, n_k, 2))
    out[:, :, 0] = pose
    past = []  # a delayed network's readings so far
    for t in range(steps):
        sensed = world.sense(pose, lights, traps)
        if d is not None:  # the readings of d steps before (robotom.controller.delayed_inputs)
            past = past[-kernels.DELAY_SLOTS + 1:] + [sensed]  # enough: no delay reaches further back
            sensed = delayed_inputs(np.stack(past, axis=-2), d)
        y = forward(w, layers, sensed)
        if a is not None:  # the motor lag: m <- a m + (1 - a) y
            m = a * m + (1.0 - a) * y
            y = m
        pose = world.move(pose, y)
        out[:, :, t + 1] = pose
    return out


def rollout(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, steps: int | None = None
) -> np.ndarray:
    """Poses ``(P, K, T + 1, 3)`` of networks ``params`` (``(P, N_w)``) on ``scene``.

    A world living in an engine (:mod:`robotom.engines`) runs them there.
    """
    engine = getattr(world, "run_networks", None)
    if engine is not None:
        return engine(params, layers, scene, steps)
    spec = _kernel_spec(world)
    if spec is None:
        return rollout_reference(world, params, layers, scene, steps)
    steps = world.steps if steps is None else int(steps)
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=np.float64)
    lag_off, delay_off = state_offsets(params.shape[1], layers)
    body, body_p, sensor_p, n_trap = spec
    out = np.empty((params.shape[0], len(scene), steps + 1, 3))
    precompile.wait("rollout")
    kernels.rollout_kernel(
        params,
        np.asarray(layers, dtype=np.int64),
        np.ascontiguousarray(scene.lights),
        np.ascontiguousarray(scene.traps),
        np.ascontiguousarray(scene.starts),
        body,
        body_p,
        sensor_p,
        n_trap,
        steps,
        out,
        lag_off,
        numba.get_num_threads(),
        delay_off,
        int(clips(layers)),
    )
    return out


def onestep_residuals_reference(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, traj: np.ndarray,
    heading_scale: float = HEADING_SCALE,
) -> np.ndarray:
    """One-step residuals ``(P, K, T, 3)``: each model put at each observed pose.

    For every step t of every observed trajectory, the model senses from the
    actor's pose at t, acts, and moves one step; the residual is its next
    pose minus the actor's, ``(dx, dy, heading_scale * dheading)``, heading
    wrapped to [-pi, pi). This is the prediction-error method of system
    identification, one reading of the paper's "compare per-step dx, dy"
    (Figure 3): errors do not compound along the path, so the landscape has
    none of the stand-still and circling traps of free-run distances.
    """
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    poses = traj[:, :-1]
    n_k, n_t = poses.shape[:2]
    lights = np.broadcast_to(scene.lights[:, None], (n_k, n_t, 2))
    traps = np.broadcast_to(scene.traps[:, None], (n_k, n_t, 2))
    sensed = world.sense(poses, lights, traps)[None]  # (1, K, T, n_in)
    if is_delayed(params.shape[1], layers):  # the readings of d steps before, at every step
        d = delays(params, layers)[:, None]
        sensed = np.stack([delayed_inputs(sensed[:, :, : t + 1], d) for t in range(n_t)], axis=2)
    y = forward(params[:, None, None, : n_params(layers)], layers, sensed)
    if is_lagged(params.shape[1], layers):  # the motor state, carried along the observed poses
        a = lags(params, layers)[:, None, :]
        m = np.zeros((params.shape[0], n_k, 2))
        for t in range(n_t):
            m = a * m + (1.0 - a) * y[:, :, t]
            y[:, :, t] = m
    d = world.move(np.broadcast_to(poses, (params.shape[0], n_k, n_t, 3)), y) - traj[None, :, 1:]
    d[..., 2] = heading_scale * (d[..., 2] - 2 * np.pi * np.floor(d[..., 2] / (2 * np.pi) + 0.5))
    return d


def onestep_residuals(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, traj: np.ndarray,
    heading_scale: float = HEADING_SCALE,
) -> np.ndarray:
    """Fast version of :func:`onestep_residuals_reference` (same arguments and result)."""
    spec = _kernel_spec(world)
    if spec is None:
        return onestep_residuals_reference(world, params, layers, scene, traj, heading_scale)
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=np.float64)
    lag_off, delay_off = state_offsets(params.shape[1], layers)
    body, body_p, sensor_p, n_trap = spec
    out = np.empty((params.shape[0], len(scene), traj.shape[1] - 1, 3))
    precompile.wait("onestep")
    kernels.onestep_kernel(
        params,
        np.asarray(layers, dtype=np.int64),
        np.ascontiguousarray(traj, dtype=np.float64),
        np.ascontiguousarray(scene.lights),
        np.ascontiguousarray(scene.traps),
        body,
        body_p,
        sensor_p,
        n_trap,
        float(heading_scale),
        out,
        lag_off,
        delay_off,
        int(clips(layers)),
    )
    return out


def bank_distance(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, traj: np.ndarray, metric: str
) -> np.ndarray:
    """Distance ``(P,)`` of models ``params`` to the observed ``traj`` on ``scene``.

    ``metric`` is one of :data:`METRICS` (free-run rollouts compared with
    :func:`distance`) or ``"onestep"`` (the sum of absolute one-step
    residuals, :func:`onestep_residuals`).
    """
    if metric == "onestep":
        from .observation import fill_track

        return np.abs(onestep_residuals(world, params, layers, scene, fill_track(traj))).sum(axis=(1, 2, 3))
    return distance(rollout(world, params, layers, scene), traj, metric)


def distance_reference(model: np.ndarray, actor: np.ndarray, metric: str) -> np.ndarray:
    """Trajectory distance of models ``(P, K, T+1, 3)`` to the actor ``(K, T+1, 3)``.

    ``"delta"`` compares per-step displacements dx, dy (the paper's Figure 3);
    ``"position"`` compares positions at equal times; ``"blend"`` adds the
    two. Returns ``(P,)``.
    """
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}")
    total = np.zeros(model.shape[0])
    seen = ~np.isnan(actor[..., 0])  # (K, T+1): frames the tracker reported (frame 0 always)
    for k in range(actor.shape[0]):
        t = np.flatnonzero(seen[k])
        t = t[t > 0] if t.size and t[0] == 0 else t
        prev = np.concatenate([[0], t[:-1]])
        if metric in ("delta", "blend"):
            dm = model[:, k, t, :2] - model[:, k, prev, :2]
            da = actor[k, t, :2] - actor[k, prev, :2]
            total += np.abs(dm - da).sum(axis=(-1, -2))
        if metric in ("position", "blend"):
            total += np.linalg.norm(model[:, k, t, :2] - actor[k, t, :2], axis=-1).sum(axis=-1)
    return total


def distance(model: np.ndarray, actor: np.ndarray, metric: str) -> np.ndarray:
    """Fast version of :func:`distance_reference` (same arguments and result)."""
    out = np.empty(model.shape[0])
    precompile.wait("distance")
    kernels.distance_kernel(
        np.ascontiguousarray(model), np.ascontiguousarray(actor), METRICS[metric], out
    )
    return out
