"""What an observer strategy is: the interface every strategy implements.

An observer strategy is the search that fits models to the bank in the
estimation phase of EEA (Section 3.2). The EEA loop (:mod:`robotom.eea`)
knows nothing of any particular strategy: it keeps a list of *islands*
(independent searches, each with its own frozen state type) and asks the
strategy, through :class:`Strategy`, for

* how an island starts (:meth:`Strategy.init_island`),
* one estimation phase of every island on the bank for a budget
  (:meth:`Strategy.estimate`; the budget counts :attr:`Strategy.budget_unit`:
  ES generations, Levenberg-Marquardt iterations, ...),
* each island's candidate models and their bank distances, for ranking
  (:meth:`Strategy.candidates`),
* whether an island far behind the best starts afresh (:attr:`Strategy.restarts`),
* the island's state as plain arrays and back, for checkpoints
  (:meth:`Strategy.to_arrays`, :meth:`Strategy.from_arrays`), and
* what a run costs, for scheduling the longest runs first (:meth:`Strategy.cost`).

Every random draw comes from the generator passed in. Strategies are
registered by name in :mod:`robotom.strategies`; a user's strategy is a
subclass registered with :func:`robotom.strategies.register_strategy`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Sequence

import numpy as np

from ..controller import model_size
from ..es import ESConfig
from ..rollout import bank_distance
from ..worlds.base import Scene, World

if TYPE_CHECKING:  # pragma: no cover
    from ..observer_config import ObserverConfig

#: the observer's ES for the strategies other than "paper": the Section 3.1
#: operator with a larger initial step size (0.5 instead of 0.05), since the
#: actors' weights grow far beyond the initial range (see the README's study)
ROBUST_ES = ESConfig(init_sigma=0.5)


@dataclass(frozen=True)
class Bank:
    """The trajectories the observer has seen: scenes and the actor's poses there."""

    scene: Scene
    traj: np.ndarray  #: (K, T + 1, 3)

    def __len__(self) -> int:
        return len(self.scene)


@dataclass(frozen=True)
class Problem:
    """What a strategy fits: networks of ``layers`` in ``world``, compared by ``config.metric``."""

    world: World
    layers: tuple[int, ...]
    config: "ObserverConfig"

    @property
    def n_weights(self) -> int:
        """Numbers in one model: N_w, and two lags for the lagged network, one delay for the
        delayed network (``config.model``)."""
        return model_size(self.layers, self.config.model)

    def distance(self, bank: Bank) -> Callable[[np.ndarray], np.ndarray]:
        """Bank distance ``(P,)`` of models ``(P, N_w)`` (:func:`robotom.rollout.bank_distance`; NaN stays NaN)."""

        def fitness(params: np.ndarray) -> np.ndarray:
            return bank_distance(self.world, params, self.layers, bank.scene, bank.traj, self.config.metric)

        return fitness


def finite(f: np.ndarray) -> np.ndarray:
    """Distances with NaN (a model that blew up) counted as +inf."""
    return np.where(np.isnan(f), np.inf, f)


class Strategy(ABC):
    """One observer strategy; instances hold no state (islands do)."""

    #: the name the command line, presets and reports use
    name: ClassVar[str]
    #: one line for ``--help``
    description: ClassVar[str] = ""
    #: what the estimation budget counts: a history key and Figure 8's axis
    budget_unit: ClassVar[str] = "generation"
    #: restart islands whose best is ``restart_ratio`` times worse than the best island's
    restarts: ClassVar[bool] = False
    #: compiled kernels the search calls besides the rollout and the bank distance
    #: (:data:`robotom.precompile.DISPATCHERS`), compiled on a second core on a fresh machine
    kernels: ClassVar[tuple[str, ...]] = ()
    #: the model classes (:data:`robotom.controller.MODEL_CLASSES`) this strategy's own method fits;
    #: it fits any other class as the strategy it builds on does. ``None``: every class, and
    #: ``--model auto``. A world's ``noisy_strategy`` is the default only for the classes its
    #: strategy serves (:meth:`serves`, :func:`robotom.config.noisy_default`)
    model_classes: ClassVar[tuple[str, ...] | None] = None

    def fits_headings(self, config: "ObserverConfig") -> bool:
        """Whether the fit uses the track's headings after each start (a recorded track may report
        them, :mod:`robotom.tracks`): the ES strategies compare positions, and poses only under
        the one-step metric."""
        return config.metric == "onestep"

    # -- configuration -----------------------------------------------------
    def preset(self) -> dict[str, Any]:
        """ObserverConfig fields that make up this strategy (the gated ensemble, robust ES)."""
        return {"strategy": self.name, "es": ROBUST_ES, "ensemble_tolerance": 2.0}

    def draws_particles(self, world: "World", config: "ObserverConfig") -> bool:
        """Whether this strategy's warm fits start from draws of :mod:`robotom.particles`' smoother
        for ``world`` under ``config`` (so that ``redraw_particles`` changes a refit): none but
        ``oe-pf``'s."""
        return False

    def serves(self, model: str) -> bool:
        """Whether this strategy's own method fits models of class ``model`` (a name of
        :data:`robotom.controller.MODEL_CLASSES`, or ``auto``)."""
        return self.model_classes is None or model in self.model_classes

    def n_islands(self, config: "ObserverConfig") -> int:
        return config.islands

    @abstractmethod
    def island_size(self, config: "ObserverConfig") -> int:
        """Candidate models per island (what :meth:`candidates` returns)."""

    def budget_per_cycle(self, config: "ObserverConfig") -> int:
        """Budget of one estimation phase: by default the ES generations split over the cycles."""
        return config.generations // config.trajectories

    def check(self, config: "ObserverConfig") -> None:
        """Raise :class:`~robotom.errors.RobotomError` when this strategy cannot run ``config``."""

    def evaluations_per_unit(self, config: "ObserverConfig", n_weights: int) -> float:
        """Rollouts of one island per unit of budget (for :meth:`cost`)."""
        return float(self.island_size(config))

    def cost(self, config: "ObserverConfig", world: World, n_weights: int) -> float:
        """Expected work of a whole EEA run in model-steps (only ratios matter: scheduling)."""
        per_cycle = self.budget_per_cycle(config) * self.evaluations_per_unit(config, n_weights)
        return float(world.steps * per_cycle * config.trajectories * self.n_islands(config))

    # -- the search --------------------------------------------------------
    @abstractmethod
    def init_island(self, problem: Problem, rng: np.random.Generator) -> Any:
        """A fresh island's state."""

    @abstractmethod
    def estimate(
        self,
        problem: Problem,
        islands: Sequence[Any],
        bank: Bank,
        budget: int,
        rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> list[Any]:
        """One estimation phase of every island on ``bank`` for ``budget`` units.

        Appends the best bank distance per trajectory after every unit to
        ``trace`` (Figure 8's raw data) when given.
        """

    @abstractmethod
    def candidates(self, island: Any) -> tuple[np.ndarray, np.ndarray]:
        """The island's models ``(n, N_w)`` and their bank distances ``(n,)`` (inf: unknown)."""

    # -- checkpoints ---------------------------------------------------------
    @abstractmethod
    def to_arrays(self, island: Any) -> dict[str, np.ndarray]:
        """The island's state as named plain arrays (no pickle)."""

    @abstractmethod
    def from_arrays(self, arrays: dict[str, np.ndarray]) -> Any:
        """Inverse of :meth:`to_arrays`."""
