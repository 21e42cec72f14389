"""``cmaes``: CMA-ES islands through pycma (``pip install 'robotom[cma]'``).

pycma is imported only when the strategy is used, with a clear message
when it is missing. Each island runs one ``cma.CMAEvolutionStrategy``
(Hansen's CMA-ES) per EEA estimation phase, started at the island's best
model with the step size the island's last phase ended with (the first at a
random point of the paper's initial box, with ``sigma0``): the bank, and so
the landscape, changes between phases, and the covariance is learnt anew on
it. An island whose CMA-ES reports a stop condition starts afresh at a
random point; islands far behind the best restart as in ``restarts``.
pycma draws its samples through the ``randn`` option, from a generator
spawned from the observer's own (``Generator.spawn``), so runs are
reproducible; an island's state between phases is plain arrays (its best
models and step size), so checkpoints need no pickle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import RobotomError
from .base import Bank, Problem, Strategy, finite


@dataclass(frozen=True)
class CMAConfig:
    popsize: int = 20  #: offspring per generation (the paper's population size)
    sigma0: float = 0.5  #: initial step size
    init_range: float = 0.2  #: the start is drawn from U[-init_range, init_range]

    def __post_init__(self) -> None:
        if self.popsize < 2 or not self.sigma0 > 0 or not self.init_range >= 0:
            raise RobotomError("cma: popsize must be at least 2, sigma0 positive, init_range non-negative")


@dataclass(frozen=True)
class CMAIsland:
    """The best ``popsize`` models an island has sampled, and its step size."""

    weights: np.ndarray  #: (popsize, N_w), best first
    fitness: np.ndarray  #: (popsize,) their bank distances
    sigma: float
    generation: int = 0


class GeneratorRandn:
    """``randn(*shape)`` from a ``numpy.random.Generator``: pycma's sampler."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


def require() -> Any:
    """The ``cma`` module, or a one-line error saying how to install it."""
    try:
        import cma
    except ImportError:
        raise RobotomError("strategy 'cmaes' needs pycma: pip install 'robotom[cma]'") from None
    return cma


def new_es(x0: np.ndarray, sigma: float, popsize: int, rng: np.random.Generator) -> Any:
    """A CMA-ES at ``x0`` with step size ``sigma``, sampling from a child spawned from ``rng``."""
    cma = require()
    opts = {
        "popsize": popsize,
        "randn": GeneratorRandn(rng.spawn(1)[0]),
        "seed": np.nan,
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
    }
    return cma.CMAEvolutionStrategy(np.asarray(x0, dtype=np.float64), float(sigma), opts)


def random_start(n: int, config: CMAConfig, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-config.init_range, config.init_range, n)


def tell(es: Any, x: np.ndarray, f: np.ndarray) -> None:
    # pycma wants finite values: NaN/inf (a model that blew up) ranks last.
    es.tell(list(x), list(np.where(np.isfinite(f), f, 1e30)))


class CMAStrategy(Strategy):
    name = "cmaes"
    description = "five CMA-ES islands (pip install 'robotom[cma]')"
    budget_unit = "generation"
    restarts = True

    def island_size(self, config: Any) -> int:
        return config.cma.popsize

    def check(self, config: Any) -> None:
        require()  # fail before any work when pycma is missing

    def init_island(self, problem: Problem, rng: np.random.Generator) -> CMAIsland:
        c = problem.config.cma
        w = np.tile(random_start(problem.n_weights, c, rng), (c.popsize, 1))
        return CMAIsland(weights=w, fitness=np.full(c.popsize, np.inf), sigma=float(c.sigma0))

    def estimate(
        self,
        problem: Problem,
        islands: Sequence[CMAIsland],
        bank: Bank,
        budget: int,
        rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> list[CMAIsland]:
        """Every island's CMA-ES for ``budget`` generations, all candidates in one kernel call.

        An island's elite is re-scored on the grown bank at the start of a
        phase; the phase's CMA-ES starts at the best of it.
        """
        fit = problem.distance(bank)
        c, n, k = problem.config.cma, len(islands), len(bank)
        pop = c.popsize
        elite_w = [s.weights for s in islands]
        elite_f = [finite(f) for f in np.split(fit(np.concatenate(elite_w)), n)]
        opt = [new_es(w[int(np.argmin(f))], s.sigma, pop, rng) for w, f, s in zip(elite_w, elite_f, islands)]
        for _ in range(budget):
            for i in range(n):
                if bool(opt[i].stop()):
                    opt[i] = new_es(random_start(problem.n_weights, c, rng), c.sigma0, pop, rng)
            xs = [np.asarray(o.ask(), dtype=np.float64) for o in opt]
            scores = np.split(fit(np.concatenate(xs)), n)
            for i in range(n):
                f = finite(scores[i])
                tell(opt[i], xs[i], f)
                allw = np.concatenate([elite_w[i], xs[i]])
                allf = np.concatenate([elite_f[i], f])
                keep = np.argsort(allf, kind="stable")[:pop]
                elite_w[i], elite_f[i] = allw[keep], allf[keep]
            if trace is not None:
                trace.append(min(float(f.min()) for f in elite_f) / k)
        return [CMAIsland(elite_w[i], elite_f[i], float(opt[i].sigma), islands[i].generation + budget) for i in range(n)]

    def candidates(self, island: CMAIsland) -> tuple[np.ndarray, np.ndarray]:
        return island.weights, island.fitness

    def to_arrays(self, island: CMAIsland) -> dict[str, np.ndarray]:
        return {
            "weights": island.weights,
            "fitness": island.fitness,
            "sigma": np.asarray(island.sigma),
            "generation": np.asarray(island.generation),
        }

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> CMAIsland:
        return CMAIsland(
            weights=np.asarray(arrays["weights"], dtype=np.float64),
            fitness=np.asarray(arrays["fitness"], dtype=np.float64),
            sigma=float(arrays["sigma"]),
            generation=int(arrays["generation"]),
        )
