"""Islands of the paper's self-adaptive ES (Section 3.1), shared by ``paper``, ``islands`` and ``restarts``.

An island is one ES population (:class:`robotom.es.ESState`). Each
estimation phase re-scores every island's parents on the grown bank (the
fitness function changed) and then runs ``budget`` generations of ask,
evaluate, tell; all islands' candidates go through the kernel in one batch
per generation. Fitness is the bank distance of ``metric`` (Figure 3).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Sequence

import numpy as np

from ..es import ESState, SelfAdaptiveES, state_from_arrays, state_to_arrays
from .base import Bank, Problem, Strategy, finite


class EvolutionStrategy(Strategy):
    """ES islands; subclasses choose the preset, the number of islands and restarts."""

    budget_unit = "generation"

    def island_size(self, config: Any) -> int:
        return config.es.population

    def _es(self, problem: Problem) -> SelfAdaptiveES:
        return SelfAdaptiveES(problem.n_weights, problem.config.es)

    def init_island(self, problem: Problem, rng: np.random.Generator) -> ESState:
        return self._es(problem).init(rng)

    def estimate(
        self,
        problem: Problem,
        islands: Sequence[ESState],
        bank: Bank,
        budget: int,
        rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> list[ESState]:
        es = self._es(problem)
        fit = problem.distance(bank)
        n, k = len(islands), len(bank)
        scores = np.split(fit(np.concatenate([s.weights for s in islands])), n)
        states = [replace(s, fitness=finite(f)) for s, f in zip(islands, scores)]
        for _ in range(budget):
            offspring = [es.ask(s, rng) for s in states]
            scores = np.split(fit(np.concatenate([o.weights for o in offspring])), n)
            states = [es.tell(s, o, f) for s, o, f in zip(states, offspring, scores)]
            if trace is not None:
                trace.append(min(float(s.fitness.min()) for s in states) / k)
        return states

    def candidates(self, island: ESState) -> tuple[np.ndarray, np.ndarray]:
        return island.weights, island.fitness

    def to_arrays(self, island: ESState) -> dict[str, np.ndarray]:
        return state_to_arrays(island)

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> ESState:
        return state_from_arrays(arrays)
