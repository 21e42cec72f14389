"""The paper's self-adaptive (mu + mu) evolution strategy (Section 3.1).

Exactly as written there:

* P networks; every weight (biases included) drawn from U[-0.2, 0.2], each
  with its own self-adaptive step size initialised to 0.05;
* mutation, one offspring per parent, with fresh N(0, 1) for every weight j::

      sigma'_i(j) = sigma_i(j) * exp(tau * N_j(0, 1))
      w'_i(j)     = w_i(j) + sigma'_i(j) * N_j(0, 1)
      tau         = 1 / sqrt(2 * sqrt(N_w))

* parents and offspring together (2P) are ranked and the fittest P survive.

The optimiser is ask/tell over explicit state (as in evosax): the state is a
frozen dataclass of plain arrays, every random draw comes from a
``numpy.random.Generator`` passed in, so a state can be saved to ``.npz`` and
a run resumed exactly. Fitness is *minimised* (a distance or an error);
NaN counts as +inf. Ties keep parents before offspring and lower indices
first (a stable sort), so selection is deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class ESConfig:
    """Parameters of the Section 3.1 strategy (the paper's values by default)."""

    population: int = 20  #: P, parents per generation
    init_range: float = 0.2  #: weights start in U[-init_range, init_range]
    init_sigma: float = 0.05  #: initial self-adaptive step size

    def __post_init__(self) -> None:
        if self.population < 1 or not self.init_range >= 0 or not self.init_sigma > 0:
            from .errors import RobotomError

            raise RobotomError("es: population must be at least 1, init_range non-negative, init_sigma positive")

    def tau(self, n_weights: int) -> float:
        """tau = 1 / sqrt(2 sqrt(N_w)) (Section 3.1)."""
        return 1.0 / math.sqrt(2.0 * math.sqrt(n_weights))


@dataclass(frozen=True)
class ESState:
    """Parents, their step sizes and fitness (inf until evaluated)."""

    weights: np.ndarray  #: (P, N_w)
    sigmas: np.ndarray  #: (P, N_w)
    fitness: np.ndarray  #: (P,)
    generation: int = 0

    @property
    def best(self) -> np.ndarray:
        return self.weights[int(np.argmin(self.fitness))]

    def order(self) -> np.ndarray:
        """Parent indices, best first."""
        return np.argsort(self.fitness, kind="stable")


@dataclass(frozen=True)
class Offspring:
    weights: np.ndarray  #: (P, N_w)
    sigmas: np.ndarray  #: (P, N_w)


def _clean(f: np.ndarray) -> np.ndarray:
    f = np.asarray(f, dtype=np.float64)
    return np.where(np.isnan(f), np.inf, f)


class SelfAdaptiveES:
    """Ask/tell (mu + mu) ES; holds only static configuration."""

    def __init__(self, n_weights: int, config: ESConfig = ESConfig()) -> None:
        self.n_weights = int(n_weights)
        self.config = config
        self.tau = config.tau(self.n_weights)

    def init(self, rng: np.random.Generator) -> ESState:
        c = self.config
        shape = (c.population, self.n_weights)
        w = rng.uniform(-c.init_range, c.init_range, size=shape)
        return ESState(weights=w, sigmas=np.full(shape, c.init_sigma), fitness=np.full(c.population, np.inf))

    def evaluate(self, state: ESState, fitness_fn: Callable[[np.ndarray], np.ndarray]) -> ESState:
        """Re-score the parents (needed when the fitness function changes, as in EEA)."""
        return replace(state, fitness=_clean(fitness_fn(state.weights)))

    def ask(self, state: ESState, rng: np.random.Generator) -> Offspring:
        """One offspring per parent by the Section 3.1 mutation."""
        shape = state.weights.shape
        sig = state.sigmas * np.exp(self.tau * rng.standard_normal(shape))
        w = state.weights + sig * rng.standard_normal(shape)
        return Offspring(weights=w, sigmas=sig)

    def tell(self, state: ESState, offspring: Offspring, fitness: np.ndarray) -> ESState:
        """Keep the fittest P of parents + offspring."""
        p = state.weights.shape[0]
        allf = np.concatenate([state.fitness, _clean(fitness)])
        keep = np.argsort(allf, kind="stable")[:p]
        allw = np.concatenate([state.weights, offspring.weights])
        alls = np.concatenate([state.sigmas, offspring.sigmas])
        return ESState(weights=allw[keep], sigmas=alls[keep], fitness=allf[keep], generation=state.generation + 1)

    def run(
        self,
        state: ESState,
        fitness_fn: Callable[[np.ndarray], np.ndarray],
        generations: int,
        rng: np.random.Generator,
        callback: Callable[[ESState], None] | None = None,
    ) -> ESState:
        """``generations`` rounds of ask/evaluate/tell; parents scored first if needed."""
        if not np.all(np.isfinite(state.fitness)):
            state = self.evaluate(state, fitness_fn)
        for _ in range(generations):
            off = self.ask(state, rng)
            state = self.tell(state, off, fitness_fn(off.weights))
            if callback is not None:
                callback(state)
        return state


def state_to_arrays(state: ESState, prefix: str = "") -> dict[str, np.ndarray]:
    return {
        prefix + "weights": state.weights,
        prefix + "sigmas": state.sigmas,
        prefix + "fitness": state.fitness,
        prefix + "generation": np.asarray(state.generation),
    }


def state_from_arrays(arrays: dict[str, np.ndarray], prefix: str = "") -> ESState:
    return ESState(
        weights=np.asarray(arrays[prefix + "weights"], dtype=np.float64),
        sigmas=np.asarray(arrays[prefix + "sigmas"], dtype=np.float64),
        fitness=np.asarray(arrays[prefix + "fitness"], dtype=np.float64),
        generation=int(arrays[prefix + "generation"]),
    )
