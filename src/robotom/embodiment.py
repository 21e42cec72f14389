"""The actor as it lives: its own body, and noise on its motors.

The observer models the actor with the world it knows (the fast simulator
with the world's parameters). The actor need not share it:

* ``body``: world parameters in which the actor's body differs from the
  one the observer assumes, for instance ``max_speed`` (car), ``max_steering``
  (the car's turn gain), ``axle_length`` (e-puck), so that model mismatch can
  be studied (``--actor-body KEY=VALUE,...``). Any numeric parameter of
  the world's body (``robotom info --env ENV`` lists them; not the clock or
  where lights and traps are put) can be given, its sensors' as
  ``sensors.angle``, ``sensors.light_reference``, ``sensors.trap_reference``;
* ``actuator_noise``: Gaussian noise of this standard deviation (in output
  units, where the motors' range is [-1, 1]) added to each of the actor's
  outputs at every step, then clipped to [-1, 1], as Enki adds noise to an
  e-puck's wheel speeds (``--actuator-noise F``);
* ``engine``: where the actor lives, robotom's fast simulator (``fast``) or
  the engine the paper used, Enki for the e-puck and PhysX for the cars
  (``--world enki|physx``, :mod:`robotom.engines`), with the engine's own
  noise on unless ``engine_noise`` is false (``--no-engine-noise``).

The actor is learned (``robotom run``) and runs in its own body, in its own
world (an engine's, when it lives in one: it is then evolved in the fast world
with its body and accepted by its reach check in the engine,
:func:`robotom.pipeline.actor_phase`). Its
actuator noise is drawn per trajectory from a generator seeded by one draw
of the run's and the trajectory's scene (:func:`robotom.placement.scene_generator`),
so a resumed run sees the same noise. Held-out errors and the oracle of
exploitation use the actor in its own body and world without actuator
noise or the engine's noise: what can be predicted of it. The defaults (the observer's body, no noise) leave
every result as it was.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .errors import RobotomError
from .placement import scene_generator
from .worlds.base import Scene, World


@dataclass(frozen=True)
class EmbodimentConfig:
    """How the actor differs from what the observer assumes (see the module docstring)."""

    actuator_noise: float = 0.0  #: standard deviation on each output (output units, range [-1, 1])
    body: tuple[tuple[str, float], ...] = ()  #: (world parameter, value) pairs of the actor's body
    engine: str = "fast"  #: where the actor lives: robotom's fast simulator or an engine (:mod:`robotom.engines`)
    engine_noise: bool = True  #: the engine's own noise (Enki's wheel speeds) on

    def __post_init__(self) -> None:
        v = self.actuator_noise
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise RobotomError(f"actuator_noise must be a finite number at least 0 (got {v!r})")
        names = [k for k, _ in self.body]
        twice = sorted({k for k in names if names.count(k) > 1})
        if twice:
            raise RobotomError(f"actor body: {', '.join(twice)} given more than once")
        for k, x in self.body:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise RobotomError(f"actor body: {k} must be a finite number (got {x!r})")
        from .engines import ENGINES, check_name

        check_name(self.engine)
        if not isinstance(self.engine_noise, bool):
            raise RobotomError(f"engine_noise must be true or false (got {self.engine_noise!r})")
        if not self.engine_noise and not (self.engine in ENGINES and ENGINES[self.engine].noisy):
            raise RobotomError(f"--no-engine-noise: the {self.engine} world has no noise of its own to turn off")

    @property
    def exact(self) -> bool:
        """The actor is what the observer assumes: its body, in the fast world, no noise."""
        return self.actuator_noise == 0 and not self.body and self.engine == "fast"


def parse_body(text: str) -> tuple[tuple[str, float], ...]:
    """``"max_speed=30,max_steering=2.5"`` as ``(("max_speed", 30.0), ("max_steering", 2.5))``."""
    out = []
    for item in (p.strip() for p in text.split(",")):
        if not item:
            continue
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise RobotomError(f"actor body: {item!r} is not KEY=VALUE")
        try:
            x = float(value)
        except ValueError:
            raise RobotomError(f"actor body: {key}={value.strip()!r} is not a number") from None
        if not math.isfinite(x):
            raise RobotomError(f"actor body: {key} must be finite")
        out.append((key, x))
    if not out:
        raise RobotomError("actor body: give KEY=VALUE pairs, comma-separated")
    return tuple(out)


#: world parameters that belong to the experiment (the clock, where things are put), not to the body
NOT_BODY = ("dt", "steps", "light_distance", "trap_distance", "trap_radius")


def body_fields(world: World) -> list[str]:
    """The world's numeric parameters an actor's body may change, its sensors' as ``sensors.NAME``."""
    def numeric(obj: Any) -> list[str]:
        return [
            f.name
            for f in dataclasses.fields(obj)
            if isinstance(getattr(obj, f.name), (int, float)) and not isinstance(getattr(obj, f.name), bool)
        ]

    return [k for k in numeric(world) if k not in NOT_BODY] + [f"sensors.{k}" for k in numeric(world.sensors)]


def actor_world(world: World, config: EmbodimentConfig, exact: bool = False) -> World:
    """The world the actor lives in: ``world`` with the body's parameters replaced (checked),
    in the engine ``config.engine`` (:func:`robotom.engines.engine_world`), with the engine's
    noise as configured, or off when ``exact`` (held-out lights, the oracle: what can be
    predicted of the actor)."""
    from .engines import engine_world

    body = _body_world(world, config)
    return engine_world(body, config.engine, config.engine_noise and not exact)


#: how far (a factor either way) an actor's body parameter may be from the world's own
BODY_FACTOR = 1000.0


def _body_world(world: World, config: EmbodimentConfig) -> World:
    if not config.body:
        return world
    known = body_fields(world)
    changes: dict[str, Any] = {}
    sensors: dict[str, Any] = {}
    for key, value in config.body:
        if key not in known:
            raise RobotomError(f"actor body: {world.name} has no body parameter {key!r} (known: {', '.join(known)})")
        if value <= 0 and key != "sensors.angle":
            raise RobotomError(f"actor body: {key} must be positive (got {value:g})")
        own = float(getattr(world.sensors if key.startswith("sensors.") else world, key.split(".", 1)[-1]))
        if key == "sensors.angle" and abs(value) > math.pi:
            raise RobotomError(f"actor body: sensors.angle must be within pi of the heading (got {value:g})")
        if key != "sensors.angle" and own > 0 and not 1.0 / BODY_FACTOR <= value / own <= BODY_FACTOR:
            raise RobotomError(f"actor body: {key}={value:g} is more than {BODY_FACTOR:g} times from "
                               f"{world.name}'s {own:g}: no body that far from the observer's is a mismatch to study")
        if key.startswith("sensors."):
            sensors[key.split(".", 1)[1]] = value
        else:
            changes[key] = value
    if sensors:
        changes["sensors"] = dataclasses.replace(world.sensors, **sensors)
    return dataclasses.replace(world, **changes)


class NoisyMotors:
    """``actor`` with Gaussian noise added to its (clipped) outputs at every step.

    Carries the actor's ``name`` and ``timeout``, so the protected call
    (:class:`robotom.guard.GuardedCalls`) reports the actor's own errors.
    An actor factory stays one: :meth:`fresh` wraps a fresh actor.
    """

    def __init__(self, actor: Any, sigma: float, rng: np.random.Generator) -> None:
        self.actor, self.sigma, self.rng = actor, float(sigma), rng
        self.name = getattr(actor, "name", "actor")
        self.timeout = getattr(actor, "timeout", None)
        if hasattr(actor, "fresh"):
            self.fresh = lambda: NoisyMotors(actor.fresh(), sigma, rng)

    def __call__(self, sensors: np.ndarray) -> np.ndarray:
        command = np.clip(np.asarray(self.actor(sensors), dtype=np.float64).reshape(-1), -1.0, 1.0)
        return command + self.rng.normal(0.0, self.sigma, size=command.shape)


def noisy_runner(
    world: World, actor: Any, sigma: float, rng: np.random.Generator
) -> Callable[[Scene], np.ndarray]:
    """Run ``actor`` in ``world`` with actuator noise ``sigma``: scene -> poses ``(K, T + 1, 3)``.

    Each trajectory's noise comes from :func:`scene_generator` (one draw of
    ``rng`` and the scene), so the same scene gets the same noise, whenever
    it is run.
    """
    base = [int(x) for x in rng.integers(0, 2**63, size=2)]

    def run(scene: Scene, steps: int | None = None) -> np.ndarray:
        n = world.steps if steps is None else steps
        out = np.empty((len(scene), n + 1, 3))
        for i in range(len(scene)):
            policy = NoisyMotors(actor, sigma, scene_generator(base, scene, i))
            out[i] = world.observe(policy, scene.subset([i]), steps)[0]
        return out

    return run
