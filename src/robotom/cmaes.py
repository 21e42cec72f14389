"""CMA-ES islands through pycma, the ``"cmaes"`` observer strategy.

An optional extra (``pip install 'robotom[cma]'``): pycma is imported only
when the strategy is used, with a clear message when it is missing. Each
island runs one ``cma.CMAEvolutionStrategy`` (Hansen's CMA-ES) per EEA
estimation phase, started at the island's best model with the step size
the island's last phase ended with (the first at a random point of the
paper's initial box, with ``sigma0``): the bank, and so the landscape,
changes between phases, and the covariance is learnt anew on it. An island
whose CMA-ES reports a stop condition starts afresh at a random point.
pycma draws its samples through the ``randn`` option, here a generator
spawned from the observer's own, so runs are reproducible; an island's
state between phases is plain arrays (its best models and step size), so
checkpoints need no pickle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import RobotomError


@dataclass(frozen=True)
class CMAConfig:
    popsize: int = 20  #: offspring per generation (the paper's population size)
    sigma0: float = 0.5  #: initial step size
    init_range: float = 0.2  #: the start is drawn from U[-init_range, init_range]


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
    """A CMA-ES at ``x0`` with step size ``sigma``, sampling from a child of ``rng``."""
    cma = require()
    child = np.random.default_rng(rng.integers(2**63))
    opts = {
        "popsize": popsize,
        "randn": GeneratorRandn(child),
        "seed": np.nan,
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
    }
    return cma.CMAEvolutionStrategy(np.asarray(x0, dtype=np.float64), float(sigma), opts)


def random_start(n: int, config: CMAConfig, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-config.init_range, config.init_range, n)


def stopped(es: Any) -> bool:
    return bool(es.stop())


def ask(es: Any) -> np.ndarray:
    return np.asarray(es.ask(), dtype=np.float64)


def tell(es: Any, x: np.ndarray, f: np.ndarray) -> None:
    # pycma wants finite values: NaN/inf (a model that blew up) ranks last.
    es.tell(list(x), list(np.where(np.isfinite(f), f, 1e30)))
