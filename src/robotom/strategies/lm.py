"""``lm`` (the default): the prediction-error method, Levenberg-Marquardt on one-step residuals.

Each island is one random start, weights from U[-init_range, init_range],
that Levenberg-Marquardt (:func:`robotom.lm.lm_iterate`) fits to the bank's
*one-step* residuals: the model put at every observed pose of the actor,
its next pose compared with the actor's
(:func:`robotom.rollout.onestep_residuals`). Errors do not compound along
a path, so the landscape has none of the stand-still and circling traps
that stall the free-running fits. All islands' Jacobians and trial steps
go through one batched kernel call per iteration. Islands are ranked by the
free-running bank distance of ``metric``; islands far behind the best
restart (as in ``restarts``). The budget counts LM iterations per cycle
(``lm_iterations``), not ES generations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..controller import DELAY_MAX
from ..lm import JacobianFn, lm_iterate
from ..observation import fill_track
from ..rollout import onestep_residuals
from ..tangents import onestep_jacobian
from .base import Bank, Problem, Strategy, finite


@dataclass(frozen=True)
class LMIsland:
    """One Levenberg-Marquardt start."""

    weights: np.ndarray  #: (N_w,)
    damping: float  #: Marquardt's lambda after the last iteration
    fitness: float = np.inf  #: bank distance (inf until evaluated)
    phases: int = 0  #: estimation phases done


def onestep_residual_fn(problem: Problem, bank: Bank, traj: np.ndarray | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """One-step residuals ``(P, R)`` on the bank; a track that lacks poses is filled first
    (:func:`robotom.observation.fill_track`: interpolated frames, heading from the direction of
    travel), unless the filled track ``traj`` is given."""
    world, layers = problem.world, problem.layers
    traj = fill_track(bank.traj) if traj is None else traj

    def residuals(params: np.ndarray) -> np.ndarray:
        return onestep_residuals(world, params, layers, bank.scene, traj).reshape(params.shape[0], -1)

    return residuals


def exact_jacobians(problem: Problem) -> bool:
    """Whether the Jacobians come from the kernels' forward mode (:mod:`robotom.tangents`): when the
    configuration asks for it and the world has kernels; else forward differences."""
    return problem.config.lm.jacobian == "forward" and problem.world.kernel_spec() is not None


def onestep_jacobian_fn(problem: Problem, bank: Bank, traj: np.ndarray | None = None) -> JacobianFn | None:
    """The one-step residuals of :func:`onestep_residual_fn` with their exact Jacobian ``(P, R, N)``;
    ``None`` where :func:`exact_jacobians` says differences. ``traj`` as there."""
    if not exact_jacobians(problem):
        return None
    world, layers = problem.world, problem.layers
    traj = fill_track(bank.traj) if traj is None else traj

    def jacobian(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        got = onestep_jacobian(world, params, layers, bank.scene, traj)
        assert got is not None  # exact_jacobians checked the world has kernels
        res, jac = got
        n = params.shape[0]
        return res.reshape(n, -1), jac.reshape(n, -1, jac.shape[-1])

    return jacobian


def random_starts(problem: Problem, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` random starts ``(n, N_w)``, weights from U[-init_range, init_range]; a delayed
    network's delay from U[0, DELAY_MAX] (the same draws, scaled)."""
    c = problem.config.lm
    w = rng.uniform(-c.init_range, c.init_range, size=(n, problem.n_weights))
    if "delay" in problem.config.model and c.init_range > 0:
        w[:, -1] *= DELAY_MAX / c.init_range
    return w


def iterate(
    problem: Problem,
    bank: Bank,
    params: np.ndarray,
    damping: np.ndarray,
    residuals: Callable[[np.ndarray], np.ndarray],
    budget: int,
    trace: list[float] | None,
    jacobian: JacobianFn | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``budget`` LM iterations on ``residuals`` (Jacobian from ``jacobian``, else differences);
    returns parameters, dampings and bank distances.

    With ``trace``, the best bank distance per trajectory after every iteration is appended.
    """
    k = len(bank)
    fit = problem.distance(bank)
    last: list[np.ndarray] = []  # the bank distances after the latest iteration

    def record(p: np.ndarray, _cost: np.ndarray) -> None:
        if trace is not None:
            last[:] = [fit(p)]
            trace.append(float(np.nan_to_num(last[0], nan=np.inf).min()) / k)

    params, damping, _ = lm_iterate(params, damping, residuals, budget, problem.config.lm, record, jacobian)
    return params, damping, finite(last[0] if last else fit(params))


class LMStrategy(Strategy):
    name = "lm"
    kernels = ("onestep", "onestep_jacobian")
    description = "Levenberg-Marquardt on one-step residuals from five starts"
    budget_unit = "iteration"
    restarts = True

    def island_size(self, config: Any) -> int:
        return 1

    def budget_per_cycle(self, config: Any) -> int:
        return config.lm_iterations

    def fits_headings(self, config: Any) -> bool:
        return True  # one-step residuals of the reported poses, headings included

    def evaluations_per_unit(self, config: Any, n_weights: int) -> float:
        # the Jacobian (forward mode: about three rollouts' work, measured by ``robotom bench``;
        # forward differences: N_w + 1 residual evaluations) and the trial steps
        jacobian = 3.0 if config.lm.jacobian == "forward" else float(n_weights + 1)
        return jacobian + len(config.lm.trial_factors)

    def init_island(self, problem: Problem, rng: np.random.Generator) -> LMIsland:
        return LMIsland(weights=random_starts(problem, rng, 1)[0], damping=float(problem.config.lm.init_damping))

    def estimate(
        self,
        problem: Problem,
        islands: Sequence[LMIsland],
        bank: Bank,
        budget: int,
        rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> list[LMIsland]:
        """``budget`` LM iterations of every island on the bank (no randomness inside)."""
        params = np.stack([s.weights for s in islands])
        damping = np.array([s.damping for s in islands])
        traj = fill_track(bank.traj)  # once, for the residuals and their Jacobian
        params, damping, f = iterate(problem, bank, params, damping, onestep_residual_fn(problem, bank, traj), budget,
                                     trace, onestep_jacobian_fn(problem, bank, traj))
        return [LMIsland(params[i].copy(), float(damping[i]), float(f[i]), s.phases + 1) for i, s in enumerate(islands)]

    def candidates(self, island: LMIsland) -> tuple[np.ndarray, np.ndarray]:
        return island.weights[None], np.array([island.fitness])

    def to_arrays(self, island: LMIsland) -> dict[str, np.ndarray]:
        return {
            "weights": island.weights,
            "damping": np.asarray(island.damping),
            "fitness": np.asarray(island.fitness),
            "phases": np.asarray(island.phases),
        }

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> LMIsland:
        return LMIsland(
            weights=np.asarray(arrays["weights"], dtype=np.float64),
            damping=float(arrays["damping"]),
            fitness=float(arrays["fitness"]),
            phases=int(arrays["phases"]),
        )
