"""Batched Levenberg-Marquardt for nonlinear least squares.

The ``"lm"`` observer strategy (:mod:`robotom.strategies.lm`) fits models to the bank
by minimising the sum of squared one-step residuals
(:func:`robotom.rollout.onestep_residuals`): the prediction-error method of
system identification, where the ES strategies evolve free-running models.
Several independent starts ("islands") are optimised side by side, and
every residual evaluation of an iteration (the Jacobians of all islands,
then the trial steps of all of them) goes through one batched call, so the
hot loop stays in the kernel. The Jacobian is exact, from the kernels'
forward-mode twins (:mod:`robotom.tangents`), where the world has kernels;
otherwise (or with ``jacobian="differences"``) it is forward differences.

One iteration, for every island with parameters ``p``, residuals ``r`` and
Jacobian ``J`` (Marquardt's scaling of the damping)::

    step(lam) = -(J'J + lam * (diag(J'J) + eps))^-1 J'r

tried for ``lam`` = ``damping * f`` for every ``f`` in ``trial_factors``;
the trial with the lowest cost ``|r|^2`` is taken if it lowers the cost,
and its ``lam`` becomes the island's damping; otherwise the island stays and
its damping grows by ``reject_factor``. Deterministic: there is no
randomness inside, only in the starting points the caller draws.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

#: maps parameters (P, N) to residual vectors (P, R); NaN residuals allowed
ResidualFn = Callable[[np.ndarray], np.ndarray]
#: maps parameters (P, N) to the residuals (P, R) and their Jacobian (P, R, N)
JacobianFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
#: how the Jacobian is taken: in forward mode inside the kernels (:mod:`robotom.tangents`), or by
#: forward differences (N + 1 residual evaluations; always, for a world without kernels)
JACOBIANS = ("forward", "differences")


@dataclass(frozen=True)
class LMConfig:
    init_range: float = 1.0  #: starting weights drawn from U[-init_range, init_range]
    init_damping: float = 1e-3
    trial_factors: tuple[float, ...] = (0.1, 1.0, 10.0, 100.0)
    reject_factor: float = 1000.0
    min_damping: float = 1e-12
    max_damping: float = 1e12
    fd_step: float = 1e-7  #: forward-difference step, relative to 1 + |p|
    ridge: float = 1e-9  #: eps above: keeps J'J invertible where a weight does nothing
    jacobian: str = "forward"  #: one of JACOBIANS

    def __post_init__(self) -> None:
        ok = (
            self.init_range >= 0 and self.init_damping > 0 and len(self.trial_factors) > 0
            and all(f > 0 for f in self.trial_factors) and self.reject_factor > 1
            and 0 < self.min_damping <= self.max_damping and self.fd_step > 0 and self.ridge >= 0
        )
        if not ok:
            from .errors import RobotomError

            raise RobotomError("lm: damping, trial factors, reject factor and step must be positive (reject factor above 1)")
        if self.jacobian not in JACOBIANS:
            from .errors import RobotomError

            raise RobotomError(f"lm: unknown jacobian {self.jacobian!r} (known: {', '.join(JACOBIANS)})")


def cost(residuals: np.ndarray) -> np.ndarray:
    """Sum of squared residuals per row; NaN or inf counts as +inf."""
    c = np.einsum("pr,pr->p", residuals, residuals)
    return np.where(np.isfinite(c), c, np.inf)


def _solve(system: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The steps ``-system^-1 g`` ``(I, F, N)``; NaN (a rejected trial) where a system is not finite
    or is singular, as when an exact Jacobian of an unstable model overflows."""
    finite = np.all(np.isfinite(system), axis=(2, 3)) & np.all(np.isfinite(g), axis=2)
    if not finite.all():
        system = np.where(finite[..., None, None], system, np.eye(system.shape[-1]))
        g = np.where(finite[..., None], g, 0.0)
    try:
        steps = -np.linalg.solve(system, g[..., None])[..., 0]
    except np.linalg.LinAlgError:  # some system is singular: solve one by one
        steps = np.full(g.shape, np.nan)
        for idx in np.ndindex(*g.shape[:-1]):
            try:
                steps[idx] = -np.linalg.solve(system[idx], g[idx])
            except np.linalg.LinAlgError:
                pass
    return np.where(finite[..., None], steps, np.nan)


def lm_iterate(
    params: np.ndarray,
    damping: np.ndarray,
    residual_fn: ResidualFn,
    iterations: int,
    config: LMConfig = LMConfig(),
    callback: Callable[[np.ndarray, np.ndarray], None] | None = None,
    jacobian_fn: JacobianFn | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``iterations`` LM iterations on every row of ``params`` ``(I, N)``.

    Returns the new parameters, dampings and costs. ``callback(params,
    cost)`` runs after every iteration. With ``jacobian_fn`` (residuals and
    their exact Jacobian, :mod:`robotom.tangents`) the Jacobian is that;
    otherwise forward differences of ``residual_fn``.
    """
    params = np.array(params, dtype=np.float64)
    damping = np.array(damping, dtype=np.float64)
    n_i, n = params.shape
    factors = np.asarray(config.trial_factors)
    eye = np.eye(n)
    current = cost(residual_fn(params))
    for _ in range(iterations):
        if jacobian_fn is not None:
            r0, jac_rn = jacobian_fn(params)  # (I, R), (I, R, N)
            with np.errstate(over="ignore", invalid="ignore"):  # an overflow is a rejected step (_solve)
                a = np.matmul(jac_rn.transpose(0, 2, 1), jac_rn)
                g = np.einsum("irn,ir->in", jac_rn, r0)
            # A NaN or inf in a row's Jacobian or residuals reaches its J'J (the diagonal sums the
            # squares) or its J'r (0 * inf is NaN), so checking the small products finds every such
            # row; one whose products overflow from finite values is rejected as before.
            ok = np.all(np.isfinite(a), axis=(1, 2)) & np.all(np.isfinite(g), axis=1)
            if not ok.all():
                a = np.where(ok[:, None, None], a, 0.0)
                g = np.where(ok[:, None], g, 0.0)
        else:
            h = config.fd_step * (1.0 + np.abs(params))  # (I, N)
            probes = np.concatenate([params[:, None, :], params[:, None, :] + h[:, :, None] * eye], axis=1)
            res = residual_fn(probes.reshape(n_i * (n + 1), n)).reshape(n_i, n + 1, -1)
            r0 = res[:, 0]
            jac = (res[:, 1:] - r0[:, None]) / h[:, :, None]  # (I, N, R)
            ok = np.all(np.isfinite(jac), axis=(1, 2)) & np.all(np.isfinite(r0), axis=1)
            jac = np.where(ok[:, None, None], jac, 0.0)
            r0 = np.where(ok[:, None], r0, 0.0)
            a = np.einsum("inr,imr->inm", jac, jac)
            g = np.einsum("inr,ir->in", jac, r0)
        diag = np.einsum("inn->in", a) + config.ridge
        lam = damping[:, None] * factors[None, :]  # (I, F)
        with np.errstate(over="ignore", invalid="ignore"):
            system = a[:, None] + lam[:, :, None, None] * (diag[:, None, :, None] * eye)
        steps = _solve(system, np.broadcast_to(g[:, None, :], system.shape[:-1]))
        trials = params[:, None, :] + steps  # (I, F, N)
        trial_cost = cost(residual_fn(trials.reshape(-1, n))).reshape(n_i, factors.size)
        best = np.argmin(trial_cost, axis=1)
        best_cost = trial_cost[np.arange(n_i), best]
        accept = ok & (best_cost < current)
        params = np.where(accept[:, None], trials[np.arange(n_i), best], params)
        current = np.where(accept, best_cost, current)
        damping = np.where(accept, lam[np.arange(n_i), best], damping * config.reject_factor)
        damping = np.clip(damping, config.min_damping, config.max_damping)
        if callback is not None:
            callback(params, current)
    return params, damping, current
