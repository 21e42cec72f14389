"""Batched rollouts of networks in a world, and trajectory distances.

:func:`rollout` is what the rest of robotom calls: it runs ``P`` networks on
``K`` scenes for ``T`` steps and returns poses ``(P, K, T + 1, 3)``. It uses
the Numba kernel when the world has one and the NumPy reference otherwise
(a user's world written only in NumPy still works, just slower).
:func:`rollout_reference` is the plain, slow version of the same thing that
the kernel is tested against.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from . import kernels
from .controller import forward
from .worlds.base import Scene, World

METRICS = {"delta": 0, "position": 1, "blend": 2}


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
    w = params[:, None, :]
    out[:, :, 0] = pose
    for t in range(steps):
        y = forward(w, layers, world.sense(pose, lights, traps))
        pose = world.move(pose, y)
        out[:, :, t + 1] = pose
    return out


def rollout(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, steps: int | None = None
) -> np.ndarray:
    """Poses ``(P, K, T + 1, 3)`` of networks ``params`` (``(P, N_w)``) on ``scene``."""
    spec = world.kernel_spec()
    if spec is None:
        return rollout_reference(world, params, layers, scene, steps)
    steps = world.steps if steps is None else int(steps)
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=np.float64)
    body, body_p, sensor_p, n_trap = spec
    out = np.empty((params.shape[0], len(scene), steps + 1, 3))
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
    )
    return out


def distance_reference(model: np.ndarray, actor: np.ndarray, metric: str) -> np.ndarray:
    """Trajectory distance of models ``(P, K, T+1, 3)`` to the actor ``(K, T+1, 3)``.

    ``"delta"`` compares per-step displacements dx, dy (the paper's Figure 3);
    ``"position"`` compares positions at equal times; ``"blend"`` adds the
    two. Returns ``(P,)``.
    """
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}")
    total = np.zeros(model.shape[0])
    if metric in ("delta", "blend"):
        dm = np.diff(model[..., :2], axis=-2)
        da = np.diff(actor[..., :2], axis=-2)
        total += np.abs(dm - da).sum(axis=(-1, -2, -3))
    if metric in ("position", "blend"):
        total += np.linalg.norm(model[..., 1:, :2] - actor[..., 1:, :2], axis=-1).sum(axis=(-1, -2))
    return total


def distance(model: np.ndarray, actor: np.ndarray, metric: str) -> np.ndarray:
    """Fast version of :func:`distance_reference` (same arguments and result)."""
    out = np.empty(model.shape[0])
    kernels.distance_kernel(
        np.ascontiguousarray(model), np.ascontiguousarray(actor), METRICS[metric], out
    )
    return out
