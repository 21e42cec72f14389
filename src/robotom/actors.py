"""Actors: what the observer watches but never reads.

An actor is given as a SPEC:

* a path to a controller file (``actor.json``, see :mod:`robotom.controller`),
* or ``MODULE:NAME``, any importable Python callable that maps a sensor
  vector (``(n_inputs,)`` floats in [0, 1]) to ``n_outputs`` motor values
  in [-1, 1]. Values outside [-1, 1] are clipped; a callable that raises,
  returns the wrong number of values or a non-finite value gets an
  :class:`~robotom.errors.ActorError` that names it. It should be stateless
  (it is called once per step, trajectories one after another).

:func:`observe_actor` is the only bridge between actor and observer: it
returns the actor's poses under the scenes the observer chose.
"""

from __future__ import annotations

import importlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .controller import Controller
from .errors import ActorError, RobotomError
from .rollout import rollout
from .worlds.base import Scene, World, check_outputs


@dataclass(frozen=True)
class CallableActor:
    """A Python callable as an actor; ``name`` is what error messages show."""

    fn: Callable[[np.ndarray], Any]
    name: str

    def __call__(self, sensors: np.ndarray) -> Any:
        return self.fn(sensors)


Actor = Controller | CallableActor


def load_callable(spec: str) -> CallableActor:
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise RobotomError(f"actor {spec!r}: expected a controller file or MODULE:NAME")
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())  # as `python -m` would, for the user's own modules
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # import errors of user code, of any kind
        raise ActorError(f"actor {spec}: cannot import {module_name!r} ({type(exc).__name__}: {exc})") from None
    obj: Any = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ActorError(f"actor {spec}: {module_name!r} has no attribute {attr!r}") from None
    if not callable(obj):
        raise ActorError(f"actor {spec}: {attr!r} is not callable")
    return CallableActor(obj, spec)


def load_actor(spec: str, world: World) -> Actor:
    """The actor named by ``spec`` (a controller file or ``MODULE:NAME``), checked."""
    path = Path(spec)
    if spec.endswith(".json") or path.is_file():
        return Controller.load(path, world)
    actor = load_callable(spec)
    probe = np.full(world.n_inputs, 0.5)
    try:
        out = actor(probe)
    except Exception as exc:
        raise ActorError(f"actor {spec} raised {type(exc).__name__}: {exc}") from None
    check_outputs(out, world.n_outputs, spec)
    return actor


def observe_actor(world: World, actor: Actor, scene: Scene, steps: int | None = None) -> np.ndarray:
    """The actor's trajectories ``(K, T + 1, 3)`` under ``scene``.

    A network actor in a world with a fast kernel runs through it (exactly
    the same physics as :meth:`World.observe`); anything else steps through
    :meth:`World.observe`, which an engine-backed world overrides.
    """
    if isinstance(actor, Controller) and world.kernel_spec() is not None and type(world).observe is World.observe:
        return rollout(world, actor.params[None], actor.layers, scene, steps)[0]
    return world.observe(actor, scene, steps)
