"""The observer's configuration (Sections 3.2-3.3): one frozen dataclass, validated when built.

The strategy-specific sections (``es``, ``lm``, ``cma``) sit beside the
EEA settings; which of them a run uses is the strategy's business
(:mod:`robotom.strategies`). :func:`robotom.config.configure` applies a
strategy's preset and a user's overrides in one step, and
:func:`robotom.config.from_dict` rebuilds a configuration from the dict a
report holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .controller import MODEL_CLASSES, model_output
from .errors import RobotomError
from .es import ESConfig
from .lm import LMConfig
from .observation import noise_checked
from .rollout import ALL_METRICS
from .strategies import DEFAULT_STRATEGY, ROBUST_ES, CMAConfig, Strategy, get_strategy

#: how the next light is chosen: where the models disagree most, or at random (the passive baseline)
EXPLORATIONS = ("eea", "random")
#: the model classes: the plain network (memoryless, the actor's own class), the lagged network
#: (the same with a first-order lag on each output: state, for actors whose motors lag) and the
#: delayed network (the same reading its sensors a fitted number of steps late), both, and the
#: clipped network (linear output neurons clipped at the motors' limits: robotom.controller)
MODELS = MODEL_CLASSES
#: ``--model auto``: the EEA with the plain network, then each of these classes fitted to the final
#: bank and the one that follows it most closely kept (:mod:`robotom.selection`)
AUTO_MODEL = "auto"
AUTO_CLASSES = ("network", "lag", "delay")
#: ``--model auto+clip``: ``auto``, then the chosen class's clipped twin (``clip``, ``clip+lag``,
#: ``clip+delay``) fitted to the final bank too, and kept where it follows the bank more closely
AUTO_CLIP_MODEL = "auto+clip"


def eea_class(model: str) -> str:
    """The class whose EEA a ``--model`` value runs: the plain network (:data:`AUTO_CLASSES`'
    first) for ``auto`` and ``auto+clip``, which choose among the classes after it; else ``model``."""
    return AUTO_CLASSES[0] if model in (AUTO_MODEL, AUTO_CLIP_MODEL) else model


@dataclass(frozen=True)
class ObserverConfig:
    """Observer learning and EEA; defaults: the default strategy (``lm``) with its preset."""

    es: ESConfig = ROBUST_ES  #: the ES strategies' Section 3.1 settings
    hidden: tuple[int, ...] = (4,)  #: the models' hidden layers
    model: str = "network"  #: the model class, one of MODELS (robotom.controller: lagged networks)
    metric: str = "position"  #: bank distance: "delta" (Figure 3, per-step dx, dy), "position", "blend", "onestep"
    generations: int = 3000  #: ES strategies: estimation generations in all, split over the cycles
    trajectories: int = 12  #: trajectories in the bank at the end (EEA cycles)
    n_models: int = 5  #: models returned (the paper's ensemble of five)
    exploration: str = "eea"  #: "eea" (disagreement) or "random" (passive baseline)
    explore_es: ESConfig = field(default_factory=lambda: ESConfig(population=20, init_sigma=0.1))
    explore_generations: int = 20
    strategy: str = DEFAULT_STRATEGY  #: a registered strategy (robotom.strategies)
    islands: int = 5  #: independent searches (not "paper": one population)
    restart_ratio: float = 3.0  #: restarting strategies: restart an island this much worse than the best
    #: members within this ratio of the best model's bank distance form the
    #: ensemble; None: all n_models (the paper's plain ensemble of five)
    ensemble_tolerance: float | None = 2.0
    #: cm: a model whose mean bank distance per step is below this always
    #: joins the ensemble (ratios mean little when the best fits exactly)
    ensemble_floor: float = 0.1
    lm: LMConfig = LMConfig()  #: "lm": the Levenberg-Marquardt settings
    lm_iterations: int = 40  #: "lm", "oe": iterations per estimation phase
    oe_starts: int = 32  #: "oe": random starts racing in each island, halved after each phase
    cma: CMAConfig = CMAConfig()  #: "cmaes": the CMA-ES settings
    #: model classes fitted to the final bank besides ``model``'s EEA, the one whose best model
    #: follows the bank most closely kept (:mod:`robotom.selection`; ``--model auto``); () none
    select_models: tuple[str, ...] = ()
    #: more fits to the final bank from fresh starts, of ``model`` or the class chosen among
    #: ``select_models`` (and ``model`` in turn with it), kept where one follows the bank more
    #: closely than the EEA's models (and the other classes'): a second search (``--refits``)
    refits: int = 0
    #: with ``refits``: no more refits once the kept fit follows the bank within this many times the
    #: tracker's noise floor (:func:`robotom.prediction.noise_floor` of ``track_noise``, which must be
    #: known): a run whose search reached what the data allow pays for no second search; None: every
    #: refit (``--refit-until``)
    refit_until: float | None = None
    #: with ``refits``: each refit's warm fits start from poses of its own draw of ``oe-pf``'s
    #: particle smoother (the ``i``-th refit: draw ``i``; :mod:`robotom.particles`), not the EEA's:
    #: a second search from a second reconstruction (``--redraw-particles``); where the observer draws
    #: no particles (:meth:`~robotom.strategies.base.Strategy.draws_particles`) a run refuses it
    #: before any work (:func:`robotom.pipeline.refits_checked`)
    redraw_particles: bool = False
    #: the draw of the particle smoother's random numbers ``oe-pf``'s reconstruction takes: 0 for the
    #: EEA; set on a refit's configuration by :func:`robotom.selection.select_class`
    particle_draw: int = 0
    #: after the class is chosen (``select_models``, ``refits``), fit its clipped twin (linear outputs
    #: clipped at the motors' limits: ``network`` -> ``clip``, ``lag`` -> ``clip+lag``) to the final
    #: bank too, and keep it by the same rule (:mod:`robotom.selection`; ``--model auto+clip``)
    select_clipped: bool = False
    #: the tracking noise (cm, on x and y) that ``oe-pf``'s particle smoother assumes
    #: (:mod:`robotom.particles`); None: the run's simulated tracking noise where it has one
    #: (:func:`robotom.pipeline.knowing_its_tracker`), else unknown (``oe-pf`` is then ``oe-eiv``)
    track_noise: float | None = None

    def __post_init__(self) -> None:
        strategy = get_strategy(self.strategy)  # an unknown name fails here
        if self.metric not in ALL_METRICS:
            raise RobotomError(f"unknown metric {self.metric!r} (known: {', '.join(ALL_METRICS)})")
        if self.model not in MODELS:
            raise RobotomError(f"unknown model class {self.model!r} (known: {', '.join(MODELS)})")
        bad = [m for m in self.select_models if m not in MODELS]
        if bad:
            raise RobotomError(f"unknown model class {bad[0]!r} to select among (known: {', '.join(MODELS)})")
        if self.select_models and self.model not in self.select_models:
            raise RobotomError(f"the model classes to select among ({', '.join(self.select_models)}) must include the EEA's, {self.model!r}")
        if self.select_clipped and model_output(self.model) == "clip":
            raise RobotomError(f"the clipped twin of {self.model!r} is itself: select_clipped needs an arctan class")
        if self.track_noise is not None:
            noise_checked(self.track_noise, "track_noise (None: not known)", zero=False)
        if self.refits < 0:
            raise RobotomError("refits must be at least 0")
        if self.refit_until is not None:
            if isinstance(self.refit_until, bool) or not (isinstance(self.refit_until, (int, float)) and 1 <= self.refit_until < float("inf")):
                raise RobotomError(f"refit_until must be a number of at least 1 (times the tracker's noise floor), or None (got {self.refit_until!r})")
            if self.refits < 1:
                raise RobotomError("refit_until says when to stop refitting: it needs refits (--refits N)")
        if not isinstance(self.redraw_particles, bool):
            raise RobotomError(f"redraw_particles must be true or false (got {self.redraw_particles!r})")
        if self.redraw_particles and self.refits < 1:
            raise RobotomError("redraw_particles draws the particles afresh for each refit: it needs refits (--refits N)")
        if isinstance(self.particle_draw, bool) or not isinstance(self.particle_draw, int) or self.particle_draw < 0:
            raise RobotomError(f"particle_draw must be a whole number of at least 0 (got {self.particle_draw!r})")
        if self.exploration not in EXPLORATIONS:
            raise RobotomError(f"unknown exploration {self.exploration!r} (known: {', '.join(EXPLORATIONS)})")
        if self.trajectories < 1:
            raise RobotomError("trajectories must be at least 1")
        if strategy.budget_unit == "generation" and self.generations < self.trajectories:
            raise RobotomError(
                f"generations ({self.generations}) must be at least the number of trajectories "
                f"({self.trajectories}): each EEA cycle needs one"
            )
        if self.islands < 1:
            raise RobotomError("islands must be at least 1")
        if self.lm_iterations < 1:
            raise RobotomError("lm_iterations must be at least 1")
        if self.oe_starts < 1:
            raise RobotomError("oe_starts must be at least 1")
        if self.explore_generations < 0:
            raise RobotomError("explore_generations must be at least 0")
        if any(h < 1 for h in self.hidden):
            raise RobotomError("hidden layers must have at least one neuron each")
        if not self.restart_ratio >= 1:
            raise RobotomError("restart_ratio must be at least 1")
        if self.ensemble_tolerance is not None and not self.ensemble_tolerance >= 1:
            raise RobotomError("ensemble_tolerance must be at least 1 (or None: every model votes)")
        if not 1 <= self.n_models <= strategy.island_size(self) * strategy.n_islands(self):
            raise RobotomError("n_models must be between 1 and the number of individuals")
        strategy.check(self)

    @property
    def search(self) -> Strategy:
        """The strategy object behind :attr:`strategy`."""
        return get_strategy(self.strategy)

    def n_islands(self) -> int:
        return self.search.n_islands(self)

    def island_size(self) -> int:
        return self.search.island_size(self)

    def budget_per_cycle(self) -> int:
        """Budget of one estimation phase, in the strategy's unit (ES generations, LM iterations)."""
        return self.search.budget_per_cycle(self)
