"""CMA-ES islands through pycma, the ``"cmaes"`` observer strategy.

An optional extra (``pip install 'robotom[cma]'``): pycma is imported only
when the strategy is used, with a clear message when it is missing. Each
island is one ``cma.CMAEvolutionStrategy`` (Hansen's CMA-ES) started at a
random point of the paper's initial box with step size ``sigma0``; an
island whose CMA-ES reports a stop condition starts afresh. pycma draws its
samples through the ``randn`` option, here a generator spawned from the
observer's own, so runs are reproducible and a checkpointed run resumes
exactly: the island's whole optimiser (generator included) is kept,
serialised, in :attr:`robotom.es.ESState.opaque`.
"""

from __future__ import annotations

import pickle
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


def _cma() -> Any:
    try:
        import cma
    except ImportError:
        raise RobotomError("strategy 'cmaes' needs pycma: pip install 'robotom[cma]'") from None
    return cma


def new_es(n: int, config: CMAConfig, rng: np.random.Generator) -> Any:
    """A fresh CMA-ES at a random start, sampling from a child of ``rng``."""
    cma = _cma()
    x0 = rng.uniform(-config.init_range, config.init_range, n)
    child = np.random.default_rng(rng.integers(2**63))
    opts = {
        "popsize": config.popsize,
        "randn": GeneratorRandn(child),
        "seed": np.nan,
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
    }
    return cma.CMAEvolutionStrategy(x0, config.sigma0, opts)


def dumps(es: Any) -> bytes:
    return pickle.dumps(es)


def loads(data: bytes) -> Any:
    _cma()
    return pickle.loads(data)


def stopped(es: Any) -> bool:
    return bool(es.stop())


def ask(es: Any) -> np.ndarray:
    return np.asarray(es.ask(), dtype=np.float64)


def tell(es: Any, x: np.ndarray, f: np.ndarray) -> None:
    # pycma wants finite values: NaN/inf (a model that blew up) ranks last.
    es.tell(list(x), list(np.where(np.isfinite(f), f, 1e30)))
