"""Run configuration: frozen dataclasses and the two scales.

``smoke`` runs in seconds and learns little: it exercises the plumbing.
``quick`` is sized to finish ``robotom run`` in about a minute on one core;
``paper`` uses the sizes of Section 4: actor population 20 for 50
generations, observer population 20 for 30000 generations (the cars, PhysX
in the paper) or 1000 (the e-puck, Enki in the paper), over 12 EEA cycles
(Figure 9 shows the models converged at eleven trajectories).

The generations are those of the ES strategies; the default ``"lm"``
strategy (Levenberg-Marquardt) counts iterations per cycle instead, and
gets five times as many at the paper's scale as at the quick one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from .actor_learning import ActorConfig
from .eea import ObserverConfig
from .errors import RobotomError
from .exploitation import ExploitConfig

SCALES = ("smoke", "quick", "paper")

#: observer generations (in all, over the EEA cycles) per scale and world
OBSERVER_GENERATIONS = {
    "smoke": {"default": 40},
    "quick": {"default": 3000},
    "paper": {"default": 30000, "epuck": 1000},
}

#: "lm" strategy: Levenberg-Marquardt iterations per EEA cycle, per scale
LM_ITERATIONS = {"smoke": 3, "quick": 40, "paper": 200}


@dataclass(frozen=True)
class RunConfig:
    """Everything one ``robotom run`` does, apart from the world and the seed."""

    actor: ActorConfig = field(default_factory=ActorConfig)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    exploit: ExploitConfig = field(default_factory=ExploitConfig)
    n_heldout: int = 20  #: held-out lights for prediction errors

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def scale_config(scale: str, env: str) -> RunConfig:
    """The configuration of ``scale`` ("quick" or "paper") for world ``env``."""
    if scale not in SCALES:
        raise RobotomError(f"unknown scale {scale!r} (known: {', '.join(SCALES)})")
    gens = OBSERVER_GENERATIONS[scale]
    generations = gens.get(env, gens["default"])
    if scale == "smoke":  # seconds: to try the plumbing, not to learn anything
        return RunConfig(
            actor=ActorConfig(attempts=1),
            observer=ObserverConfig(
                generations=generations, lm_iterations=LM_ITERATIONS[scale], trajectories=3, explore_generations=3
            ),
            exploit=ExploitConfig(n_traps=100, n_candidates=24),
            n_heldout=5,
        )
    return RunConfig(observer=ObserverConfig(generations=generations, lm_iterations=LM_ITERATIONS[scale]))
