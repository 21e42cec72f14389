"""Step 1, actor learning (Section 3.1): evolve an "innate" network.

The actor learns to move towards the light: fitness is the distance to the
light, averaged over every step of trajectories towards lights placed at
equal angles all around it (so it must reach the light from every
direction, and the sooner the better). In a world with trap sensors the trap
sits on the straight line to the light and the actor is also penalised for
coming near it, so it learns to go round the trap (Section 4, second
experiment). The search is the paper's ES (population 20, 50 generations).

**Reach check.** From weights in [-0.2, 0.2], 50 generations do not always
give an actor that reaches the light from every direction (about 60 % of
seeds do in the default car world, see :mod:`robotom.worlds.car`; with a
trap on the way, about 7 %). An actor is accepted when, for
``check_directions`` lights equally spaced around it, its path comes within
``reach_radius`` of the light (with trap sensors: for 90 % of them, while
entering the trap for at most a quarter); otherwise the
paper's 50 generations are run again from a fresh population, up to
``attempts`` times: the first attempt that passes is the actor (if none
does, the best-scoring one, and ``reach_check.passed`` is false; the
command line says so). The report says how many attempts it took and what
the check found.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .controller import Controller, layer_sizes, n_params
from .errors import RobotomError
from .es import ESConfig, SelfAdaptiveES
from .rollout import rollout
from .worlds.base import Scene, World


@dataclass(frozen=True)
class ActorConfig:
    """Actor learning; the paper's population and generations by default."""

    es: ESConfig = field(default_factory=ESConfig)
    generations: int = 50
    hidden: tuple[int, ...] = (4,)
    n_lights: int = 8  #: training lights at equal angles around the start
    trap_weight: float = 1.0  #: weight of the trap penalty (trap worlds)
    trap_margin: float = 2.0  #: penalty starts at this many trap radii
    attempts: int = 40  #: fresh 50-generation runs until the reach check passes
    check_directions: int = 36  #: light directions of the reach check
    reach_radius: float = 5.0  #: cm, "reached the light"

    def __post_init__(self) -> None:
        if self.generations < 1 or self.attempts < 1 or self.n_lights < 1 or self.check_directions < 1:
            raise RobotomError("actor: generations, attempts, n_lights and check_directions must be at least 1")
        if any(h < 1 for h in self.hidden) or not self.reach_radius > 0:
            raise RobotomError("actor: hidden layers need at least one neuron each, reach_radius must be positive")


def training_scene(world: World, n_lights: int) -> Scene:
    """Lights at equal angles (offset by half a step) at ``light_distance``."""
    ang = 2 * np.pi * (np.arange(n_lights) + 0.5) / n_lights
    unit = np.c_[np.cos(ang), np.sin(ang)]
    lights = world.light_distance * unit
    # The trap (felt only in trap worlds) on the straight path to the light.
    traps = world.trap_distance * unit
    return Scene.make(lights, traps)


def actor_fitness(world: World, traj: np.ndarray, scene: Scene, config: ActorConfig) -> np.ndarray:
    """Mean distance to the light over steps and lights, in light distances.

    ``traj`` is ``(P, K, T + 1, 3)``; returns ``(P,)``, lower is better.
    """
    pos = traj[..., 1:, :2]
    d_light = np.linalg.norm(pos - scene.lights[None, :, None, :], axis=-1)
    f = d_light.mean(axis=(1, 2)) / world.light_distance
    if world.trap_sensors:
        d_trap = np.linalg.norm(pos - scene.traps[None, :, None, :], axis=-1)
        zone = config.trap_margin * world.trap_radius
        f = f + config.trap_weight * np.clip(1.0 - d_trap / zone, 0.0, None).mean(axis=(1, 2))
    return f


@dataclass(frozen=True)
class ReachCheck:
    """How an actor does from every direction (lights on a ring, trap half-way)."""

    reached: float  #: fraction of directions where it comes within reach_radius
    trapped: float  #: fraction where it enters the trap (trap worlds; else 0)
    mean_closest: float  #: cm, mean closest approach to the light

    trap_world: bool = False

    @property
    def passed(self) -> bool:
        if self.trap_world:  # reach the light round a trap on the way: 90 % of directions
            return self.reached >= 0.9 and self.trapped <= 0.25
        return self.reached >= 1.0

    def score(self) -> float:
        return self.reached - self.trapped

    def to_dict(self) -> dict[str, float]:
        return {"reached": self.reached, "trapped": self.trapped, "mean_closest_cm": self.mean_closest}


def reach_check(world: World, controller: Controller, config: ActorConfig = ActorConfig()) -> ReachCheck:
    scene = training_scene(world, config.check_directions)
    traj = rollout(world, controller.params[None], controller.layers, scene)[0]
    closest = np.linalg.norm(traj[..., :2] - scene.lights[:, None], axis=-1).min(axis=1)
    trapped = 0.0
    if world.trap_sensors:
        d_trap = np.linalg.norm(traj[..., :2] - scene.traps[:, None], axis=-1).min(axis=1)
        trapped = float((d_trap < world.trap_radius).mean())
    return ReachCheck(
        float((closest < config.reach_radius).mean()), trapped, float(closest.mean()), world.trap_sensors
    )


def learn_actor(
    world: World,
    rng: np.random.Generator,
    config: ActorConfig = ActorConfig(),
    progress: Callable[[int, int, float], None] | None = None,
    check_world: World | None = None,
) -> tuple[Controller, dict]:
    """Evolve an actor that passes the reach check (see the module docstring).

    The network is evolved in ``world``; the reach check runs in
    ``check_world`` (default ``world``): the world the actor will live in,
    an engine's for instance (:mod:`robotom.engines`), so that an accepted
    actor reaches the light where it lives.

    Returns the actor and a record: attempts used, the reach check, and the
    best fitness per generation of the accepted attempt.
    """
    check_world = world if check_world is None else check_world
    if config.attempts < 1:
        raise ValueError("attempts must be at least 1")
    best: tuple[float, Controller, ReachCheck, np.ndarray] | None = None
    attempt = 0
    for attempt in range(1, config.attempts + 1):
        ctrl, history = evolve_actor(world, rng, config, progress)
        check = reach_check(check_world, ctrl, config)
        if check.passed:  # the first attempt that passes is the actor, whatever failed ones scored
            best = (check.score(), ctrl, check, history)
            break
        if best is None or check.score() > best[0]:
            best = (check.score(), ctrl, check, history)
    _, ctrl, check, history = best  # type: ignore[misc]
    record = {
        "attempts": attempt,
        "reach_check": {**check.to_dict(), "passed": check.passed},
        "fitness_history": [float(v) for v in history],
    }
    return ctrl, record


def evolve_actor(
    world: World,
    rng: np.random.Generator,
    config: ActorConfig = ActorConfig(),
    progress: Callable[[int, int, float], None] | None = None,
) -> tuple[Controller, np.ndarray]:
    """Evolve an actor; returns it and the best fitness per generation."""
    layers = layer_sizes(world.n_inputs, config.hidden, world.n_outputs)
    scene = training_scene(world, config.n_lights)
    es = SelfAdaptiveES(n_params(layers), config.es)

    def fitness(params: np.ndarray) -> np.ndarray:
        return actor_fitness(world, rollout(world, params, layers, scene), scene, config)

    history: list[float] = []

    def record(state) -> None:
        history.append(float(state.fitness.min()))
        if progress is not None:
            progress(state.generation, config.generations, history[-1])

    state = es.run(es.init(rng), fitness, config.generations, rng, callback=record)
    return Controller(world.name, layers, state.best.copy()), np.asarray(history)
