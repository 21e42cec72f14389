"""Steps 2 and 3: observer learning with the Estimation-Exploration Algorithm.

Section 3.2 and 3.3, Figure 4. The observer keeps a *bank* of the actor's
trajectories and alternates:

* **estimation**: evolve models (networks of the actor's world) whose
  trajectories, from the same start under the same light, match every
  trajectory in the bank; fitness is the trajectory distance of
  :mod:`robotom.rollout` (``"delta"``: per-step dx, dy as in Figure 3, or
  ``"position"``). Each phase starts from the population the last phase
  ended with, re-scored on the grown bank;
* **exploration**: evolve a placement (:mod:`robotom.placement`) that
  maximises the disagreement, by Euclidean distance of predicted positions,
  among the current best models; run the actor there and add that one
  trajectory to the bank (or, with ``exploration="random"``, place the light
  at random: the passive baseline).

After the last estimation phase the best ``n_models`` models (five in the
paper) are returned, best first.

The observer never reads the actor: it calls ``observe(scene)`` and gets
poses back. All randomness comes from the generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .controller import Controller, layer_sizes, n_params
from .es import ESConfig, ESState, SelfAdaptiveES
from .placement import decode, placement_dim, random_placements
from .prediction import ensemble_spread, prediction_error
from .rollout import METRICS, distance, rollout
from .worlds.base import Scene, World

ObserveFn = Callable[[Scene], np.ndarray]
Progress = Callable[[str, int, int], None]

EXPLORATIONS = ("eea", "random")


@dataclass(frozen=True)
class ObserverConfig:
    """Observer learning and EEA (Sections 3.2-3.3)."""

    es: ESConfig = field(default_factory=ESConfig)
    hidden: tuple[int, ...] = (4,)  #: the models' hidden layers
    metric: str = "position"  #: "delta" (Figure 3, per-step dx, dy) or "position"
    generations: int = 3000  #: estimation generations in all, split over the cycles
    trajectories: int = 12  #: trajectories in the bank at the end (EEA cycles)
    n_models: int = 5  #: models returned (the paper's ensemble of five)
    exploration: str = "eea"  #: "eea" (disagreement) or "random" (passive baseline)
    explore_es: ESConfig = field(default_factory=lambda: ESConfig(population=20, init_sigma=0.1))
    explore_generations: int = 20

    def validate(self) -> None:
        from .errors import RobotomError

        if self.metric not in METRICS:
            raise RobotomError(f"unknown metric {self.metric!r} (known: {', '.join(METRICS)})")
        if self.exploration not in EXPLORATIONS:
            raise RobotomError(f"unknown exploration {self.exploration!r} (known: eea, random)")
        if self.trajectories < 1:
            raise RobotomError("trajectories must be at least 1")
        if self.generations < self.trajectories:
            raise RobotomError("generations must be at least the number of trajectories")
        if not 1 <= self.n_models <= self.es.population:
            raise RobotomError("n_models must be between 1 and the population size")

    def generations_per_cycle(self) -> int:
        return self.generations // self.trajectories


@dataclass(frozen=True)
class EEAResult:
    models: np.ndarray  #: (n_models, N_w), best first
    fitness: np.ndarray  #: their distance on the whole bank
    layers: tuple[int, ...]
    placements: np.ndarray  #: (K, d) placements the observer chose
    scene: Scene  #: the bank's scenes
    trajectories: np.ndarray  #: the bank, (K, T + 1, 3)
    history: list[dict[str, Any]]  #: one entry per cycle
    trace: np.ndarray  #: best bank distance per trajectory, every generation

    def controllers(self, world: str) -> list[Controller]:
        return [Controller(world, self.layers, m) for m in self.models]


class Observer:
    """EEA over a world; holds static configuration only."""

    def __init__(self, world: World, config: ObserverConfig = ObserverConfig()) -> None:
        config.validate()
        self.world = world
        self.config = config
        self.layers = layer_sizes(world.n_inputs, config.hidden, world.n_outputs)
        self.es = SelfAdaptiveES(n_params(self.layers), config.es)
        self.explore_es = SelfAdaptiveES(placement_dim(world), config.explore_es)
        self.metric = config.metric

    # -- estimation ---------------------------------------------------------
    def bank_fitness(self, scene: Scene, traj: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        def fitness(params: np.ndarray) -> np.ndarray:
            return distance(rollout(self.world, params, self.layers, scene), traj, self.metric)

        return fitness

    def estimate(
        self, state: ESState, scene: Scene, traj: np.ndarray, generations: int, rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> ESState:
        fit = self.bank_fitness(scene, traj)
        state = self.es.evaluate(state, fit)
        k = len(scene)

        def record(s: ESState) -> None:
            if trace is not None:
                trace.append(float(s.fitness.min()) / k)

        return self.es.run(state, fit, generations, rng, callback=record)

    def top_models(self, state: ESState) -> np.ndarray:
        return state.weights[state.order()[: self.config.n_models]]

    # -- exploration --------------------------------------------------------
    def disagreement(self, models: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Disagreement of ``models`` at placements ``u``: mean distance to their mean (cm)."""
        pred = rollout(self.world, models, self.layers, decode(self.world, u))
        return ensemble_spread(pred)

    def explore(self, models: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """The placement that makes ``models`` disagree most (Section 3.3)."""
        c = self.config
        if c.exploration == "random":
            u = random_placements(self.world, 1, rng)
            return u[0], float(self.disagreement(models, u)[0])
        es = self.explore_es
        pop = c.explore_es.population
        w = random_placements(self.world, pop, rng)
        state = ESState(weights=w, sigmas=np.full_like(w, c.explore_es.init_sigma), fitness=np.full(pop, np.inf))
        state = es.run(state, lambda u: -self.disagreement(models, u), c.explore_generations, rng)
        return state.best.copy(), float(-state.fitness.min())

    # -- the loop -----------------------------------------------------------
    def run(
        self,
        observe: ObserveFn,
        rng: np.random.Generator,
        progress: Progress | None = None,
        heldout: tuple[Scene, np.ndarray] | None = None,
    ) -> EEAResult:
        """Run EEA against the actor behind ``observe``; see the module docstring.

        ``heldout`` (scenes and the actor's trajectories there, never shown
        to the estimation) only feeds the per-cycle history (Figure 8/9 data).
        """
        c = self.config
        per_cycle = c.generations_per_cycle()
        u = random_placements(self.world, 1, rng)  # the first light: no models yet
        scene = decode(self.world, u)
        traj = observe(scene)
        state = self.es.init(rng)
        history: list[dict[str, Any]] = []
        trace: list[float] = []
        for cycle in range(c.trajectories):
            state = self.estimate(state, scene, traj, per_cycle, rng, trace)
            models = self.top_models(state)
            entry: dict[str, Any] = {
                "trajectories": len(scene),
                "generation": state.generation,
                "best_distance": float(state.fitness.min()),
            }
            if heldout is not None:
                pred = rollout(self.world, models[:1], self.layers, heldout[0])[0]
                entry["heldout_best"] = float(prediction_error(pred, heldout[1]).mean())
            if cycle < c.trajectories - 1:
                new_u, dis = self.explore(models, rng)
                new_scene = decode(self.world, new_u[None])
                traj = np.concatenate([traj, observe(new_scene)])
                scene = scene.concat(new_scene)
                u = np.concatenate([u, new_u[None]])
                entry["disagreement"] = dis
            history.append(entry)
            if progress is not None:
                progress("observer", cycle + 1, c.trajectories)
        order = state.order()[: c.n_models]
        return EEAResult(
            models=state.weights[order].copy(),
            fitness=state.fitness[order].copy(),
            layers=self.layers,
            placements=u,
            scene=scene,
            trajectories=traj,
            history=history,
            trace=np.asarray(trace),
        )


def with_overrides(config: ObserverConfig, **kw: Any) -> ObserverConfig:
    """``config`` with the given fields replaced (``None`` values ignored)."""
    return replace(config, **{k: v for k, v in kw.items() if v is not None})
