"""Errors in variables: a model's weights and every pose of the actor, fitted together.

A one-step fit (:mod:`robotom.strategies.lm`) puts the model at each pose
the observer has and compares its next pose with the next one. From a
camera's track the observer has no poses, only noisy positions: it puts the
model at poses reconstructed from them (:mod:`robotom.smoothing`), and the
reconstruction's errors (a heading off by a few tenths of a radian, or by
pi where the actor reverses or stands still) are errors in the model's
*inputs*, which bias the fit (errors in variables). The output-error fit
(:mod:`robotom.strategies.oe`) has no such bias but a landscape of local
minima.

:func:`eiv_fit` makes every pose an unknown beside the weights ``w`` and
minimises, by Levenberg-Marquardt,

    sum_t |p_t[x, y] - z_t|^2 / sigma^2  +  sum_t |S (f(p_t; w) - p_{t+1})|^2 / q^2

over the reported positions ``z_t`` (tracking noise ``sigma``) and every
step of every trajectory (``f`` the world's step under the model's outputs,
``S`` the one-step residual's scaling, heading in :data:`HEADING_SCALE` cm
per radian, :func:`robotom.rollout.onestep_residuals`), from the known start
``p_0``. The dynamics' noise ``q`` falls in stages (:data:`STAGES`, in units
of ``sigma``): with ``q`` large the poses follow the track and ``w`` is a
one-step fit to them; as ``q`` falls the poses are pulled onto paths the
model can drive, headings included, until the model must reproduce the
track nearly free-running (the output error, reached by continuation rather
than from a random start). On trap-car seeds whose headings the
reconstruction gets wrong, this recovers them to about 0.02 rad (README,
"Errors in variables").

The normal equations are sparse: each pose meets only its neighbours and
the weights. For every model and trajectory the poses' block is
block-tridiagonal (3 x 3 blocks), solved by block elimination
(:func:`block_tridiagonal_solve`, tested against a dense solve:
:func:`block_tridiagonal_solve_reference`), and the weights' step comes
from the Schur complement: one iteration costs a few one-step evaluations
and O(T) small solves per trajectory, not a dense system over thousands of
unknowns. All models are fitted at once, each with its own damping.

Only memoryless models are fitted so (``model="network"`` or ``"clip"``): a lagged or
delayed model's step depends on more than the pose.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .errors import RobotomError
from .observation import seen_frames
from .rollout import HEADING_SCALE, onestep_residuals
from .tangents import onestep_jacobian
from .worlds.base import Scene, World

#: the dynamics' noise ``q`` in units of the track's noise ``sigma``, stage by stage (:func:`eiv_fit`)
STAGES = (6.0, 2.0, 0.6, 0.2)
#: Levenberg-Marquardt iterations per stage
STAGE_ITERATIONS = 15
#: the one-step residual's scale per pose component (cm, cm, cm per radian)
SCALE = np.array([1.0, 1.0, HEADING_SCALE])
#: LM damping: the first, and the factors it is divided by on an accepted step and multiplied by otherwise
INIT_DAMPING, ACCEPT_FACTOR, REJECT_FACTOR = 1e-3, 3.0, 4.0
#: the damping's bounds (a model whose damping reaches the upper one has stopped)
MIN_DAMPING, MAX_DAMPING = 1e-9, 1e8
#: step for the differences of the step function with respect to the pose
POSE_STEP = 1e-6


def _inv3(m: np.ndarray) -> np.ndarray:
    """Inverses of 3 x 3 matrices ``(..., 3, 3)`` by cofactors (elementwise, vectorised)."""
    a, b, c = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    d, e, f = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    g, h, i = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    co = np.empty_like(m)
    co[..., 0, 0], co[..., 0, 1], co[..., 0, 2] = e * i - f * h, c * h - b * i, b * f - c * e
    co[..., 1, 0], co[..., 1, 1], co[..., 1, 2] = f * g - d * i, a * i - c * g, c * d - a * f
    co[..., 2, 0], co[..., 2, 1], co[..., 2, 2] = d * h - e * g, b * g - a * h, a * e - b * d
    det = a * co[..., 0, 0] + b * co[..., 1, 0] + c * co[..., 2, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return co / det[..., None, None]


def block_tridiagonal_solve(diag: np.ndarray, upper: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``A^-1 rhs`` for symmetric block-tridiagonal ``A``: diagonal blocks ``diag`` ``(..., T, 3, 3)``,
    the blocks above them ``upper`` ``(..., T - 1, 3, 3)`` (block ``(t, t + 1)``; block ``(t + 1, t)`` is
    its transpose), right-hand sides ``rhs`` ``(..., T, 3, M)``. Block elimination, forwards then
    back; every leading dimension is a separate system."""
    n_t = diag.shape[-3]
    d = diag.copy()
    y = rhs.copy()
    inv = np.empty_like(d)
    inv[..., 0, :, :] = _inv3(d[..., 0, :, :])
    for t in range(1, n_t):
        lower = np.swapaxes(upper[..., t - 1, :, :], -1, -2)  # block (t, t - 1)
        ell = lower @ inv[..., t - 1, :, :]
        d[..., t, :, :] -= ell @ upper[..., t - 1, :, :]
        y[..., t, :, :] -= ell @ y[..., t - 1, :, :]
        inv[..., t, :, :] = _inv3(d[..., t, :, :])
    x = np.empty_like(y)
    x[..., n_t - 1, :, :] = inv[..., n_t - 1, :, :] @ y[..., n_t - 1, :, :]
    for t in range(n_t - 2, -1, -1):
        x[..., t, :, :] = inv[..., t, :, :] @ (y[..., t, :, :] - upper[..., t, :, :] @ x[..., t + 1, :, :])
    return x


def block_tridiagonal_solve_reference(diag: np.ndarray, upper: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """:func:`block_tridiagonal_solve` by assembling each dense ``3T x 3T`` matrix and solving it."""
    lead, n_t, m = diag.shape[:-3], diag.shape[-3], rhs.shape[-1]
    dense = np.zeros((*lead, n_t, 3, n_t, 3))
    for t in range(n_t):
        dense[..., t, :, t, :] = diag[..., t, :, :]
        if t + 1 < n_t:
            dense[..., t, :, t + 1, :] = upper[..., t, :, :]
            dense[..., t + 1, :, t, :] = np.swapaxes(upper[..., t, :, :], -1, -2)
    sol = np.linalg.solve(dense.reshape(*lead, 3 * n_t, 3 * n_t), rhs.reshape(*lead, 3 * n_t, m))
    return sol.reshape(*lead, n_t, 3, m)


def _residuals(world: World, params: np.ndarray, layers: Sequence[int], scene: Scene,
               poses: np.ndarray) -> np.ndarray:
    """Scaled one-step residuals ``(P, K, T, 3)`` of each model at its own poses ``(P, K, T + 1, 3)``."""
    return np.stack([onestep_residuals(world, params[i:i + 1], layers, scene, poses[i])[0]
                     for i in range(params.shape[0])])


def _terms(world: World, params: np.ndarray, layers: Sequence[int], scene: Scene,
           poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each model at its own poses: the scaled one-step residuals ``r`` ``(P, K, T, 3)``, their
    derivatives with respect to the weights ``(P, K, T, 3, N)`` (the kernels' forward mode, or
    forward differences in a world without kernels) and with respect to the pose they start
    from, ``S df/dp`` ``(P, K, T, 3, 3)`` (forward differences)."""
    n_p, n_w = params.shape
    tiled = Scene(lights=np.tile(scene.lights, (3, 1)), traps=np.tile(scene.traps, (3, 1)),
                  starts=np.tile(scene.starts, (3, 1)))
    res, jw, jp = [], [], []
    for i in range(n_p):
        w, traj = params[i:i + 1], poses[i]
        got = onestep_jacobian(world, w, layers, scene, traj)
        if got is None:
            r = onestep_residuals(world, w, layers, scene, traj)[0]
            h = 1e-7 * (1.0 + np.abs(w[0]))
            probes = w + np.diag(h)
            jac = (onestep_residuals(world, probes, layers, scene, traj) - r[None]) / h[:, None, None, None]
            j = np.moveaxis(jac, 0, -1)
        else:
            r, j = got[0][0], got[1][0]
        # every pose moved along each component in turn, the three tracks side by side in one call;
        # moving every pose moves both ends of each residual: f(p_t) and the target p_{t+1}
        moved = np.broadcast_to(traj, (3, *traj.shape)).copy()
        for c in range(3):
            moved[c, :, :, c] += POSE_STEP
        far = onestep_residuals(world, w, layers, tiled, moved.reshape(-1, *traj.shape[1:]))[0]
        g = np.ascontiguousarray(np.moveaxis((far.reshape(3, *r.shape) - r) / POSE_STEP, 0, -1))
        g[..., np.arange(3), np.arange(3)] += SCALE
        res.append(r)
        jw.append(j)
        jp.append(g)
    return np.stack(res), np.stack(jw).reshape(n_p, *res[0].shape, n_w), np.stack(jp)


def _cost(r: np.ndarray, poses: np.ndarray, z: np.ndarray, seen: np.ndarray, q: float) -> np.ndarray:
    """Each model's objective ``(P,)`` times ``sigma^2`` (module docstring; ``q`` in units of
    ``sigma``); NaN becomes inf."""
    obs = (poses[:, :, 1:, :2] - z[None, :, 1:]) * seen[None, :, 1:, None]
    c = (r ** 2).sum(axis=(1, 2, 3)) / q ** 2 + (obs ** 2).sum(axis=(1, 2, 3))
    return np.where(np.isfinite(c), c, np.inf)


def lm_step(world: World, layers: Sequence[int], scene: Scene, params: np.ndarray, p: np.ndarray,
            z: np.ndarray, seen: np.ndarray, q: float, damping: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One damped Gauss-Newton (Levenberg-Marquardt) step of :func:`eiv_fit`'s objective for every
    model at its poses ``p`` ``(P, K, T + 1, 3)``: the weights' steps ``(P, N)``, the poses'
    ``(P, K, T, 3)`` (for ``p_1 .. p_T``) and whether each is finite. It solves ``(J'J + damping diag(J'J)) step = -J'r`` through the structure of
    ``J'J`` (module docstring): the same step as a dense solve (``tests/test_eiv.py``)."""
    n_p, n_w = params.shape
    scale = SCALE / q
    obs_w = seen[:, 1:].astype(np.float64)  # (K, T): an observation's weight at p_{t+1}
    r, jw, g = _terms(world, params, layers, scene, p)
    r, jw, g = r / q, jw / q, g / q
    with np.errstate(over="ignore", invalid="ignore"):
        # the unknowns of a trajectory are p_1 .. p_T (index j is p_{j+1}); residual t of the
        # dynamics depends on p_{t+1} (-scale), on p_t (g_t, for t >= 1) and on the weights
        diag = np.zeros((n_p, *r.shape[1:3], 3, 3))
        diag[..., 0, 0] += obs_w
        diag[..., 1, 1] += obs_w
        diag += np.diag(scale ** 2)
        g1 = g[:, :, 1:]  # derivatives of residual t >= 1 with respect to p_t (index t - 1)
        diag[:, :, :-1] += np.swapaxes(g1, -1, -2) @ g1
        upper = -np.swapaxes(g1, -1, -2) * scale  # block (p_t, p_{t+1}): g_t' (-scale)
        grad_p = -scale * r
        grad_p[..., :2] += (p[:, :, 1:, :2] - z[None, :, 1:]) * obs_w[None, ..., None]
        g1t = np.swapaxes(g1, -1, -2)
        grad_p[:, :, :-1] += (g1t @ r[:, :, 1:, :, None])[..., 0]
        cross = -scale[:, None] * jw  # (P, K, T, 3, N): d(grad_p)/dw
        cross[:, :, :-1] += g1t @ jw[:, :, 1:]
        flat = jw.reshape(n_p, -1, n_w)
        hww = np.swapaxes(flat, 1, 2) @ flat
        grad_w = (np.swapaxes(flat, 1, 2) @ r.reshape(n_p, -1, 1))[..., 0]
        mu = damping[:, None, None, None, None]
        damped = diag + mu * (np.eye(3) * np.diagonal(diag, axis1=-2, axis2=-1)[..., None, :])
        sol = block_tridiagonal_solve(damped, upper, np.concatenate([cross, grad_p[..., None]], axis=-1))
        schur = hww + damping[:, None, None] * np.eye(n_w) * np.diagonal(hww, axis1=1, axis2=2)[:, None, :]
        cross_t = np.swapaxes(cross.reshape(n_p, -1, n_w), 1, 2)  # (P, N, K T 3)
        solved = sol.reshape(n_p, -1, n_w + 1)
        schur = schur + 1e-12 * np.eye(n_w) - cross_t @ solved[..., :n_w]
        rhs_w = grad_w - (cross_t @ solved[..., n_w:])[..., 0]
        ok = np.all(np.isfinite(schur), axis=(1, 2)) & np.all(np.isfinite(rhs_w), axis=1)
        dw = np.zeros((n_p, n_w))
        if ok.any():
            dw[ok] = -np.linalg.solve(schur[ok], rhs_w[ok][..., None])[..., 0]
        dp = -(sol[..., n_w] + (sol[..., :n_w] @ dw[:, None, None, :, None])[..., 0])
    return dw, dp, ok


def eiv_fit(
    world: World,
    layers: Sequence[int],
    scene: Scene,
    params: np.ndarray,
    track: np.ndarray,
    poses: np.ndarray,
    stages: Sequence[float] = STAGES,
    iterations: int = STAGE_ITERATIONS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weights and poses fitted together (module docstring) for every model ``params`` ``(P, N)``.

    ``track`` ``(K, T + 1, 3)`` is what the observer saw (unreported frames NaN; headings not
    used), ``poses`` ``(K, T + 1, 3)`` the poses every model starts from (a reconstruction,
    :mod:`robotom.smoothing`), or ``(P, K, T + 1, 3)``, each model's own (step 0 is the known start
    and stays), ``stages`` the dynamics' noise
    stage by stage in units of the track's (which need not be known: scaling both leaves the
    minimum where it is). Returns the weights ``(P, N)``, each model's poses
    ``(P, K, T + 1, 3)`` and its objective at the last stage ``(P,)``. No randomness.
    """
    params = np.array(np.atleast_2d(params), dtype=np.float64)
    track = np.asarray(track, dtype=np.float64)
    n_p, n_w = params.shape
    if track.ndim != 3 or track.shape[2] != 3 or np.shape(poses) not in (track.shape, (n_p, *track.shape)):
        raise RobotomError("eiv_fit needs a (K, T + 1, 3) track and poses of its shape, or one such per model")
    seen = seen_frames(track)
    z = np.where(seen[..., None], track[:, :, :2], 0.0)
    p = np.broadcast_to(np.asarray(poses, dtype=np.float64), (n_p, *track.shape)).copy()
    p[:, :, 0] = scene.starts
    res = _residuals(world, params, layers, scene, p)  # each model's residuals where it stands
    cost = np.full(n_p, np.inf)
    for q in stages:
        cost = _cost(res, p, z, seen, q)
        damping = np.full(n_p, INIT_DAMPING)
        for _ in range(iterations):
            live = damping < MAX_DAMPING
            if not live.any():
                break
            dw, dp, ok = np.zeros_like(params), np.zeros_like(p[:, :, 1:]), live.copy()
            dw[live], dp[live], ok[live] = lm_step(world, layers, scene, params[live], p[live], z, seen, q, damping[live])
            trial_w = params[live] + dw[live]
            trial_p = p[live].copy()
            trial_p[:, :, 1:] += dp[live]
            trial_r = _residuals(world, trial_w, layers, scene, trial_p)  # only the models still moving
            new = cost.copy()
            new[live] = _cost(trial_r, trial_p, z, seen, q)
            accept = ok & (new < cost)
            took = accept[live]
            params[accept], p[accept], res[accept] = trial_w[took], trial_p[took], trial_r[took]
            cost = np.where(accept, new, cost)
            damping = np.where(accept, np.maximum(damping / ACCEPT_FACTOR, MIN_DAMPING),
                               np.where(live, damping * REJECT_FACTOR, damping))
            damping = np.minimum(damping, MAX_DAMPING)
    return params, p, cost
