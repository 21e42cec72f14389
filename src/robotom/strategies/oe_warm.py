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

``oe-shrink`` (:class:`OEShrinkStrategy`) is ``oe-pf`` whose race fits the
output error with a ridge on the weights (:func:`robotom.strategies.oe.ridge_weight`)
whose weight against the actor's own output error halves with every
trajectory the bank gains, and which is gone from the ninth. The idea: while
the bank is small, a start cannot reach a fit of a few frames by growing one
weight without bound, so that the race commits later to an actor's large
weights. Measured, it moves which runs fail, and their number only within
chance of ``oe-pf``'s (README, "Sixty actors, and a ridge while the bank is
small").

``oe-eiv`` (:class:`OEEIVStrategy`) is ``oe-steps`` whose warm models, once
the bank holds :data:`EIV_FROM` trajectories, are fitted by errors in
variables (:mod:`robotom.eiv`): weights and every pose together, from the
reconstruction, so that the reconstruction's errors in the model's inputs
are fitted away instead of biasing it. Each warm model keeps the poses its
joint fit ended with (:attr:`OEWarmIsland.warm_poses`) and starts the next
phase's fit from them (:func:`carried_poses`, :data:`CARRIED_STAGES`).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .. import eiv
from ..errors import RobotomError
from ..lm import lm_iterate
from ..particles import particle_track
from ..seeding import digest
from ..smoothing import HALF_WINDOW, STEP_HALF_WINDOW, smooth_track, step_headings
from ..worlds.base import Kinematics, Scene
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
    #: (WARM, K, T + 1, 3): the poses of the bank's first K trajectories where each warm model's
    #: last joint fit left them (``oe-eiv``; empty for the others, and before the first joint fit)
    warm_poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0, 3)))
    #: (K, 7): the scenes of those K trajectories (:func:`scene_key`), so that poses are carried only
    #: to a bank that begins with them
    warm_scene: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))


#: for every warm model of a phase, whether it has poses from its last joint fit ``(W,)``, and
#: those poses ``(W, K, T + 1, 3)`` for the bank's first K trajectories (:func:`carried_poses`)
Carried = tuple[np.ndarray, np.ndarray]


def scene_key(scene: Scene) -> np.ndarray:
    """Each trajectory's light, trap and start side by side ``(K, 7)``."""
    return np.concatenate([scene.lights, scene.traps, scene.starts], axis=1)


def carried_poses(islands: Sequence[OEWarmIsland], bank: Bank) -> Carried | None:
    """The poses the islands' warm models (concatenated in island order) ended their last joint fit
    with, where they are the poses of the bank's first trajectories (a bank only grows); ``None``
    where no island has any. An island restarted since, or one whose poses are of another bank,
    has none."""
    key, n_t = scene_key(bank.scene), bank.traj.shape[1]

    def usable(s: OEWarmIsland) -> bool:
        k = s.warm_scene.shape[0]
        return (0 < k <= key.shape[0] and s.warm_poses.shape == (s.warm.shape[0], k, n_t, 3)
                and bool(np.array_equal(s.warm_scene, key[:k])))

    ok = [usable(s) for s in islands]
    if not any(ok):
        return None
    k = max(s.warm_scene.shape[0] for s, u in zip(islands, ok) if u)
    ok = [u and s.warm_scene.shape[0] == k for s, u in zip(islands, ok)]
    mask = np.concatenate([np.full(s.warm.shape[0], u) for s, u in zip(islands, ok)])
    poses = np.concatenate([s.warm_poses if u else np.zeros((s.warm.shape[0], k, n_t, 3)) for s, u in zip(islands, ok)])
    return mask, poses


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
        smoothed = self.warm_track(bank, problem) if budget > 0 and params.shape[0] else None
        cuts = np.cumsum([0, *sizes])
        fitted = None
        if smoothed is not None:
            params, damping, fitted = self.fit_warm(problem, bank, smoothed, params, damping, budget,
                                                    carried_poses(islands, bank))  # type: ignore[arg-type]
        warm = [params[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
        warm_d = [damping[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
        # an island whose warm models were not fitted this phase keeps the poses it had
        warm_p = ([fitted[a:b] for a, b in zip(cuts[:-1], cuts[1:])] if fitted is not None
                  else [s.warm_poses for s in islands])
        key = scene_key(bank.scene) if fitted is not None else None
        warm_s = [s.warm_scene if key is None else key for s in islands]
        init = float(problem.config.lm.init_damping)
        raced = []
        for s, w in zip(islands, warm):
            pool, pool_d = racers(s)
            raced.append(OEIsland(s.weights, s.damping, s.fitness, s.phases, pool=np.concatenate([pool, w]),
                                  pool_damping=np.concatenate([pool_d, np.full(w.shape[0], init)])))
        out = super().estimate(problem, raced, bank, budget, rng, trace)
        return [OEWarmIsland(o.weights, o.damping, o.fitness, o.phases, pool=o.pool, pool_damping=o.pool_damping,
                             warm=w, warm_damping=d, warm_poses=wp, warm_scene=ws)
                for o, w, d, wp, ws in zip(out, warm, warm_d, warm_p, warm_s)]

    def warm_track(self, bank: Bank, problem: Problem) -> np.ndarray | None:
        """The poses the warm models fit one step at a time (:func:`smoothable`)."""
        return smoothable(bank.traj)

    def fit_warm(self, problem: Problem, bank: Bank, poses: np.ndarray, params: np.ndarray, damping: np.ndarray,
                 budget: int, carried: Carried | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The warm models ``params`` ``(W, N)`` after one phase's fit to the reconstructed ``poses``:
        ``budget`` one-step Levenberg-Marquardt iterations; their weights, dampings, and the poses
        each fit ended with ``(W, K, T + 1, 3)`` where it fits poses too (here ``None``: the poses
        are the reconstruction's). ``carried`` is :func:`carried_poses` (unused here)."""
        params, damping, _ = lm_iterate(params, damping, onestep_residual_fn(problem, bank, poses), budget,
                                        problem.config.lm, jacobian_fn=onestep_jacobian_fn(problem, bank, poses))
        return params, damping, None

    def to_arrays(self, island: OEWarmIsland) -> dict[str, np.ndarray]:
        return {**super().to_arrays(island), "warm": island.warm, "warm_damping": island.warm_damping,
                "warm_poses": island.warm_poses, "warm_scene": island.warm_scene}

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> OEWarmIsland:
        base = super().from_arrays(arrays)
        warm = np.asarray(arrays.get("warm", np.zeros((0, 0))), dtype=np.float64)
        poses = np.asarray(arrays.get("warm_poses", np.zeros((0, 0, 0, 3))), dtype=np.float64)
        return OEWarmIsland(base.weights, base.damping, base.fitness, base.phases, pool=base.pool,
                            pool_damping=base.pool_damping,
                            warm=warm.reshape(-1, base.weights.size),
                            warm_damping=np.asarray(arrays.get("warm_damping", np.zeros(0)), dtype=np.float64),
                            warm_poses=poses if poses.ndim == 4 else np.zeros((0, 0, 0, 3)),
                            warm_scene=np.asarray(arrays.get("warm_scene", np.zeros((0, 7))), dtype=np.float64).reshape(-1, 7))


class OEStepsStrategy(OEWarmStrategy):
    name = "oe-steps"
    description = "oe-warm with warm fits on headings from the track's steps, kept continuous from the start"

    def warm_track(self, bank: Bank, problem: Problem) -> np.ndarray | None:
        smoothed = smoothable(bank.traj, STEP_HALF_WINDOW)
        return None if smoothed is None else step_headings(smoothed, bank.scene.starts[:, 2])


#: ``oe-eiv`` fits its warm models by errors in variables once the bank has this many trajectories
EIV_FROM = 3
#: the stages (:data:`robotom.eiv.STAGES`) of a warm model that starts from the poses its last joint
#: fit ended with
CARRIED_STAGES = eiv.STAGES[-2:]


class OEEIVStrategy(OEStepsStrategy):
    name = "oe-eiv"
    description = "oe-steps with warm models fitted by errors in variables (weights and every pose together)"
    #: a lagged or delayed model's step depends on more than the pose (:mod:`robotom.eiv`): such
    #: models are fitted as ``oe-steps`` fits them
    model_classes = ("network", "clip")

    def evaluations_per_unit(self, config: Any, n_weights: int) -> float:
        # the joint fit's iterations (each a one-step Jacobian and four one-step evaluations per
        # warm model; after the first joint fit, only the carried stages) on top of oe-steps' race
        stages = len(CARRIED_STAGES) * eiv.STAGE_ITERATIONS / max(1, config.lm_iterations)
        return super().evaluations_per_unit(config, n_weights) + WARM * 5 * stages

    def fit_warm(self, problem: Problem, bank: Bank, poses: np.ndarray, params: np.ndarray, damping: np.ndarray,
                 budget: int, carried: Carried | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Once the bank has :data:`EIV_FROM` trajectories, the warm models' weights and every pose
        fitted together (:func:`robotom.eiv.eiv_fit`, its stages in place of ``budget``); before
        that, and for a model with state (a lag or a delay: its step depends on more than the
        pose), ``oe-steps``' one-step fit.

        A warm model fitted so before (``carried``, :func:`carried_poses`) starts from the poses
        its last fit ended with, the new trajectories' from the reconstruction ``poses``, and
        takes only the last stages (:data:`CARRIED_STAGES`): its poses and weights already agree
        with each other, and starting it again from the reconstruction at a large ``q`` would pull
        its weights back to a one-step fit of the reconstruction's errors (from the actor's own
        weights that fit ends centimetres from the actor on the trap car, README "Errors in
        variables"). A fresh model (the first joint fit, or an island restarted) takes every
        stage from the reconstruction."""
        if len(bank) < EIV_FROM or not self.serves(problem.config.model):
            return super().fit_warm(problem, bank, poses, params, damping, budget)
        start = np.broadcast_to(poses, (params.shape[0], *poses.shape)).copy()
        old = np.zeros(params.shape[0], dtype=bool)
        if carried is not None:
            old, before = carried
            start[old, : before.shape[1]] = before[old]
        fitted = params.copy()
        for group, stages in ((~old, eiv.STAGES), (old, CARRIED_STAGES)):
            if group.any():
                fitted[group], start[group], _ = eiv.eiv_fit(problem.world, problem.layers, bank.scene, params[group],
                                                             bank.traj, start[group], stages)
        return fitted, damping, start


#: reconstructions already made, by trajectory (:func:`particle_poses`); the oldest go first
_PARTICLE_CACHE: OrderedDict[bytes, np.ndarray] = OrderedDict()
PARTICLE_CACHE_SIZE = 4096


def particle_poses(track: np.ndarray, starts: np.ndarray, kin: Kinematics, noise: float, draw: int = 0) -> np.ndarray:
    """:func:`robotom.particles.particle_track`'s poses (of draw ``draw``) for every trajectory of
    ``track``, each made once: the reconstruction is a function of the trajectory, the tracking
    ``noise`` and the draw alone, and a bank grows by one trajectory a phase."""
    out = np.empty_like(track)
    for k in range(track.shape[0]):
        # the particles' seed names the trajectory (its positions and start) and the draw; the key adds the body and noise
        key = digest(track[k, :, :2], starts[k], [kin.max_step, kin.max_turn, noise, draw])
        if key not in _PARTICLE_CACHE:
            _PARTICLE_CACHE[key] = particle_track(track[k:k + 1], starts[k:k + 1], kin, noise, draw=draw)[0]
            while len(_PARTICLE_CACHE) > PARTICLE_CACHE_SIZE:
                _PARTICLE_CACHE.popitem(last=False)
        out[k] = _PARTICLE_CACHE[key]
    return out


class OEPFStrategy(OEEIVStrategy):
    name = "oe-pf"
    description = "oe-eiv with its warm fits started from a particle smoother's poses (the car's kinematics)"

    def draws_particles(self, world: Any, config: Any) -> bool:
        # a body with the car's kinematics, the tracker's noise known, and a class this strategy fits
        # (another class's warm fits are one-step fits to oe-steps' reconstruction)
        return world.kinematics() is not None and config.track_noise is not None and self.serves(config.model)

    def warm_track(self, bank: Bank, problem: Problem) -> np.ndarray | None:
        """The poses of :mod:`robotom.particles` for a body with the car's kinematics, at every
        step (reported frames or not), under the tracking noise ``problem.config.track_noise``, of
        the particles' draw ``problem.config.particle_draw`` (a refit's own with ``--redraw-particles``);
        ``oe-steps``' reconstruction for any other body, or where the noise is not known."""
        kin = problem.world.kinematics()
        if kin is None or problem.config.track_noise is None:
            return super().warm_track(bank, problem)
        return particle_poses(np.asarray(bank.traj, dtype=np.float64), bank.scene.starts, kin, problem.config.track_noise,
                              problem.config.particle_draw)


class OEShrinkStrategy(OEPFStrategy):
    """``oe-pf`` whose race fits the output error with a ridge on the weights while the bank is small."""

    name = "oe-shrink"
    description = "oe-pf with a ridge on the race's weights, halving against the output error with every trajectory, gone from the ninth"
    #: :func:`robotom.strategies.oe.ridge_weight`'s strength: with 0.5 cm of noise a norm of 10 costs ten times
    #: the actor's own output error in the first phase, five times in the second, ..., nothing from the ninth
    race_ridge = 10.0
