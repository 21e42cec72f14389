"""Registry of worlds.

``make_world("car")`` returns the default world of that name; keyword
arguments override its parameters. ``register_world`` adds a user's world
(any :class:`World` subclass), which then works everywhere a name is taken,
the command line included.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

from ..errors import RobotomError
from .base import Scene, SensorConfig, World, check_outputs, light_sensor_reading
from .car import CarTrapWorld, CarWorld
from .epuck import EpuckWorld

WORLDS: dict[str, Callable[..., World]] = {
    "car": CarWorld,
    "car-trap": CarTrapWorld,
    "epuck": EpuckWorld,
}


def register_world(name: str, factory: Callable[..., World], *, overwrite: bool = False) -> None:
    """Make ``factory`` (a World subclass or a function returning a World) known as ``name``."""
    if name in WORLDS and not overwrite:
        raise RobotomError(f"world {name!r} is already registered")
    WORLDS[name] = factory


def make_world(name: str, **overrides: Any) -> World:
    """The registered world ``name``, with parameters replaced by ``overrides``."""
    try:
        factory = WORLDS[name]
    except KeyError:
        known = ", ".join(sorted(WORLDS))
        raise RobotomError(f"unknown world {name!r} (known: {known})") from None
    world = factory()
    return dataclasses.replace(world, **overrides) if overrides else world


__all__ = [
    "WORLDS",
    "CarTrapWorld",
    "CarWorld",
    "EpuckWorld",
    "Scene",
    "SensorConfig",
    "World",
    "check_outputs",
    "light_sensor_reading",
    "make_world",
    "register_world",
]
