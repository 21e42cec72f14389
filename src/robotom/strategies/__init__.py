"""Observer strategies behind one registry.

Each strategy is one module and one :class:`~robotom.strategies.base.Strategy`
subclass; the registry below drives the presets
(:func:`robotom.config.configure`), the command line's ``--strategy``
choices, scheduling cost estimates (``robotom reproduce``), Figure 8's axis
(:attr:`Strategy.budget_unit`) and the contract test every strategy passes
(``tests/test_strategies.py``). A user registers a strategy of their own as
they would a world::

    from robotom.strategies import register_strategy
    register_strategy(MyStrategy())   # then ObserverConfig(strategy="mine")

Built in: ``lm`` (the default), ``oe`` (output error), ``oe-warm`` (output error with warm
starts from the smoothed track), ``oe-steps`` (the same, with headings from
the track's steps), ``oe-eiv`` (``oe-steps`` whose warm models are fitted by
errors in variables, :mod:`robotom.eiv`), ``oe-pf`` (``oe-eiv`` started from the poses of
a particle smoother over the car's kinematics, :mod:`robotom.particles`), ``oe-shrink``
(``oe-pf`` with a ridge on the race's weights while the bank is small), ``paper``, ``islands``, ``restarts``, ``cmaes``.
"""

from __future__ import annotations

from ..errors import RobotomError
from .base import ROBUST_ES, Bank, Problem, Strategy
from .cmaes import CMAConfig, CMAStrategy
from .islands import IslandsStrategy
from .lm import LMStrategy
from .oe import OEStrategy
from .oe_warm import OEEIVStrategy, OEPFStrategy, OEShrinkStrategy, OEStepsStrategy, OEWarmStrategy
from .paper import PaperStrategy
from .restarts import RestartsStrategy

STRATEGIES: dict[str, Strategy] = {}

#: the default observer strategy
DEFAULT_STRATEGY = "lm"


def register_strategy(strategy: Strategy, *, overwrite: bool = False) -> None:
    """Make ``strategy`` (a :class:`Strategy` instance) known by its ``name``."""
    if not isinstance(strategy, Strategy):
        raise RobotomError(f"a strategy must be a robotom.strategies.Strategy instance, got {type(strategy).__name__}")
    name = getattr(strategy, "name", None)
    if not isinstance(name, str) or not name or "," in name:
        raise RobotomError("a strategy needs a non-empty name without commas")
    if name in STRATEGIES and not overwrite:
        raise RobotomError(f"strategy {name!r} is already registered")
    STRATEGIES[name] = strategy


def get_strategy(name: str) -> Strategy:
    """The registered strategy ``name``, or a one-line error listing the known ones."""
    try:
        return STRATEGIES[name]
    except (KeyError, TypeError):
        raise RobotomError(f"unknown strategy {name!r} (known: {', '.join(STRATEGIES)})") from None


def strategy_names() -> tuple[str, ...]:
    """Registered strategies, the default first."""
    return tuple(STRATEGIES)


for _s in (LMStrategy(), OEStrategy(), OEWarmStrategy(), OEStepsStrategy(), OEEIVStrategy(), OEPFStrategy(), OEShrinkStrategy(),
           RestartsStrategy(),
           IslandsStrategy(),
           PaperStrategy(), CMAStrategy()):
    register_strategy(_s)

__all__ = [
    "DEFAULT_STRATEGY",
    "OEPFStrategy",
    "ROBUST_ES",
    "STRATEGIES",
    "Bank",
    "CMAConfig",
    "Problem",
    "Strategy",
    "get_strategy",
    "register_strategy",
    "strategy_names",
]
