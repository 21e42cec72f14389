"""``oe-warm``: ``oe``'s race of random starts, joined by warm starts fitted to the smoothed track.

``oe`` (:mod:`robotom.strategies.oe`) fits free-running positions to the
track from random starts, and where no start reaches the basin of a good
model it fails although one exists. The hand-written e-puck seeker
(:func:`robotom.braitenberg.epuck_seeker`) seen at 0.5 cm is the clearest
case: ``lm`` fits it to 0.18 cm from exact poses, and that model fits the
noisy track at the noise's level (0.67 cm per frame), where the best of
``oe``'s races ends at 6.3 cm (seed 0; 5 of 20 seeds succeed).

Each island here also carries :data:`WARM` models that Levenberg-Marquardt
fits to *one-step* residuals on the bank's track smoothed by
:func:`robotom.smoothing.smooth_track` (poses and headings from a quadratic
fitted over a few steps): the one-step landscape has none of the free
run's local minima, and smoothing removes most of the noise that biases a
one-step fit. Every estimation phase the warm models take ``budget``
one-step iterations on the grown bank, and a copy of each joins the
island's race on the island's horizon; the race keeps its better half as
in ``oe``, so a warm start that does not fit the positions (the smoother
is poor where an actor turns fast or drives backwards) is dropped like any
random one.

``oe-steps`` (:class:`OEStepsStrategy`) is the same with the warm models
fitted to another reconstruction of the poses: the positions smoothed over
five frames (:data:`robotom.smoothing.STEP_HALF_WINDOW`), and each heading
the direction of the step to the next position, kept continuous from the
start's heading, forwards or backwards (:func:`robotom.smoothing.step_headings`).
A learned car-trap actor with large weights turns fast and reverses; with
the exact poses in its warm fit ``oe-warm`` identifies those it otherwise
fails on, and this reconstruction comes nearer them (README, "What a camera
would see").

``oe-eiv`` (:class:`OEEIVStrategy`) is ``oe-steps`` whose warm models, once
the bank holds :data:`EIV_FROM` trajectories, are fitted by errors in
variables (:mod:`robotom.eiv`): weights and every pose together, from the
reconstruction, so that the reconstruction's errors in the model's inputs
are fitted away instead of biasing it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .. import eiv
from ..errors import RobotomError
from ..lm import lm_iterate
from ..smoothing import HALF_WINDOW, STEP_HALF_WINDOW, smooth_track, step_headings
from .base import Bank, Problem
from .lm import LMIsland, onestep_jacobian_fn, onestep_residual_fn, random_starts
from .oe import OEIsland, OEStrategy, racers

#: warm models per island
WARM = 4


@dataclass(frozen=True)
class OEWarmIsland(OEIsland):
    """An ``oe`` island and its warm models (fitted one step at a time to the smoothed track)."""

    warm: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  #: (WARM, N_w)
    warm_damping: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: (WARM,)


def smoothable(track: np.ndarray, half: int = HALF_WINDOW) -> np.ndarray | None:
    """The smoothed track (over ``half`` steps either side), or ``None`` where a trajectory has too
    few reported frames to smooth (then the warm models wait for the next phase and race as they
    are)."""
    try:
        return smooth_track(track, half)
    except RobotomError:
        return None


class OEWarmStrategy(OEStrategy):
    name = "oe-warm"
    kernels = ("onestep", "onestep_jacobian", "rollout_jacobian")
    description = "oe's race joined by warm starts fitted one step at a time to the smoothed track"

    def evaluations_per_unit(self, config: Any, n_weights: int) -> float:
        # the race with its warm copies, and the warm models' one-step fits (cheaper than free runs)
        return super().evaluations_per_unit(config, n_weights) * (1.0 + WARM / max(1, config.oe_starts)) + WARM

    def init_island(self, problem: Problem, rng: np.random.Generator) -> OEWarmIsland:
        base = super().init_island(problem, rng)
        damping = float(problem.config.lm.init_damping)
        return OEWarmIsland(base.weights, base.damping, pool=base.pool, pool_damping=base.pool_damping,
                            warm=random_starts(problem, rng, WARM), warm_damping=np.full(WARM, damping))

    def estimate(
        self,
        problem: Problem,
        islands: Sequence[LMIsland],
        bank: Bank,
        budget: int,
        rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> list[LMIsland]:
        """One-step iterations of the warm models on the smoothed bank, then ``oe``'s race with a
        copy of them in it (no randomness inside)."""
        sizes = [s.warm.shape[0] for s in islands]  # (every island of this strategy is an OEWarmIsland)
        params, damping = np.concatenate([s.warm for s in islands]), np.concatenate([s.warm_damping for s in islands])
        smoothed = self.warm_track(bank) if budget > 0 and params.shape[0] else None
        if smoothed is not None:
            params, damping = self.fit_warm(problem, bank, smoothed, params, damping, budget)
        cuts = np.cumsum([0, *sizes])
        warm = [params[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
        warm_d = [damping[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
        init = float(problem.config.lm.init_damping)
        raced = []
        for s, w in zip(islands, warm):
            pool, pool_d = racers(s)
            raced.append(OEIsland(s.weights, s.damping, s.fitness, s.phases, pool=np.concatenate([pool, w]),
                                  pool_damping=np.concatenate([pool_d, np.full(w.shape[0], init)])))
        out = super().estimate(problem, raced, bank, budget, rng, trace)
        return [OEWarmIsland(o.weights, o.damping, o.fitness, o.phases, pool=o.pool, pool_damping=o.pool_damping,
                             warm=w, warm_damping=d) for o, w, d in zip(out, warm, warm_d)]

    def warm_track(self, bank: Bank) -> np.ndarray | None:
        """The poses the warm models fit one step at a time (:func:`smoothable`)."""
        return smoothable(bank.traj)

    def fit_warm(self, problem: Problem, bank: Bank, poses: np.ndarray, params: np.ndarray, damping: np.ndarray,
                 budget: int) -> tuple[np.ndarray, np.ndarray]:
        """The warm models ``params`` ``(W, N)`` after one phase's fit to the reconstructed ``poses``:
        ``budget`` one-step Levenberg-Marquardt iterations; their weights and dampings."""
        params, damping, _ = lm_iterate(params, damping, onestep_residual_fn(problem, bank, poses), budget,
                                        problem.config.lm, jacobian_fn=onestep_jacobian_fn(problem, bank, poses))
        return params, damping

    def to_arrays(self, island: OEWarmIsland) -> dict[str, np.ndarray]:
        return {**super().to_arrays(island), "warm": island.warm, "warm_damping": island.warm_damping}

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> OEWarmIsland:
        base = super().from_arrays(arrays)
        warm = np.asarray(arrays.get("warm", np.zeros((0, 0))), dtype=np.float64)
        return OEWarmIsland(base.weights, base.damping, base.fitness, base.phases, pool=base.pool,
                            pool_damping=base.pool_damping,
                            warm=warm.reshape(-1, base.weights.size),
                            warm_damping=np.asarray(arrays.get("warm_damping", np.zeros(0)), dtype=np.float64))


class OEStepsStrategy(OEWarmStrategy):
    name = "oe-steps"
    description = "oe-warm with warm fits on headings from the track's steps, kept continuous from the start"

    def warm_track(self, bank: Bank) -> np.ndarray | None:
        smoothed = smoothable(bank.traj, STEP_HALF_WINDOW)
        return None if smoothed is None else step_headings(smoothed, bank.scene.starts[:, 2])


#: ``oe-eiv`` fits its warm models by errors in variables once the bank has this many trajectories
EIV_FROM = 3


class OEEIVStrategy(OEStepsStrategy):
    name = "oe-eiv"
    description = "oe-steps with warm models fitted by errors in variables (weights and every pose together)"

    def evaluations_per_unit(self, config: Any, n_weights: int) -> float:
        # the joint fit's iterations (each a one-step Jacobian and four one-step evaluations per
        # warm model) on top of oe-steps' race
        stages = len(eiv.STAGES) * eiv.STAGE_ITERATIONS / max(1, config.lm_iterations)
        return super().evaluations_per_unit(config, n_weights) + WARM * 5 * stages

    def fit_warm(self, problem: Problem, bank: Bank, poses: np.ndarray, params: np.ndarray, damping: np.ndarray,
                 budget: int) -> tuple[np.ndarray, np.ndarray]:
        """Once the bank has :data:`EIV_FROM` trajectories, the warm models' weights and every pose
        fitted together (:func:`robotom.eiv.eiv_fit`, from the reconstruction ``poses``, its stages
        in place of ``budget``); before that, and for a model with state (a lag or a delay: its step
        depends on more than the pose), ``oe-steps``' one-step fit."""
        if len(bank) < EIV_FROM or problem.config.model != "network":
            return super().fit_warm(problem, bank, poses, params, damping, budget)
        fitted, _, _ = eiv.eiv_fit(problem.world, problem.layers, bank.scene, params, bank.traj, poses)
        return fitted, damping
