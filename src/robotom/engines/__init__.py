"""The physics engines the paper used, as worlds the actor lives in.

The paper ran its car in PhysX and its e-puck in Enki. robotom's fast
worlds (:mod:`robotom.worlds`) are models of those; here the actor can live
in the engines themselves (``--world enki|physx``), while the observer still
models it with the fast world, as a robot's internal model would, and sees
it only through the observation model (:mod:`robotom.observation`). The gap
between the two is what a real robot faces.

* :data:`ENGINES`: the registry, ``name -> EngineSpec`` (which worlds it can
  hold, which backend class simulates them, how to install it);
* :func:`engine_world` (the classes in :mod:`robotom.engines.worlds`): a fast world (its body, possibly changed with
  ``--actor-body``) as the same world living in an engine. It is a subclass
  of the fast world's class (so it has the same sensors, parameters and
  name) whose robots move in the engine: :meth:`EngineWorld.run_networks`
  runs a batch of networks (what :func:`robotom.rollout.rollout` calls for
  an engine world), :meth:`EngineWorld.observe` any actor, a ``MODULE:NAME``
  one included.

An engine's backend is a class with the small :class:`robotom.engines.base.Bodies`
interface (build ``B`` robots at their starts, report their poses, step
them under motor outputs). robotom computes the sensors from the poses (the
light and trap are robotom's) and runs the controllers; the engine moves the
bodies. Backends are imported only when used; a missing engine is a one-line
error saying how to install it.

**Noise and seeds.** An engine with its own noise (Enki's +-5 % on each
wheel speed) keeps it on by default (``--no-engine-noise`` turns it off). A
robot's noise comes from a seed that is a hash of everything that defines its
trajectory (the world, the network's weights or the actor's name, the light,
trap and start, the number of steps), so the same trajectory asked for twice,
in any process, in any batch, before or after a resume, is the same,
bit for bit.
"""

from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import RobotomError

if TYPE_CHECKING:
    from ..worlds.base import World

#: where the actor may live: robotom's fast simulator, or an engine of :data:`ENGINES`
FAST = "fast"


@dataclass(frozen=True)
class EngineSpec:
    """An engine: its backend class (``module:Class``), the worlds it holds, how to install it."""

    name: str
    backend: str  #: ``module:Class`` implementing :class:`robotom.engines.base.Bodies`
    worlds: tuple[str, ...]  #: the fast worlds (by name) it can build
    noisy: bool  #: the engine has noise of its own (``--engine-noise``)
    install: str  #: what to tell a user who lacks it
    fixed: tuple[tuple[str, float], ...] = ()  #: body parameters the engine fixes (name, value)

    def bodies(self) -> Any:
        """The backend class (imports the engine's module)."""
        module, _, cls = self.backend.partition(":")
        return getattr(importlib.import_module(module), cls)


ENGINES: dict[str, EngineSpec] = {
    "enki": EngineSpec(
        "enki", "robotom.engines.enki:EnkiEpucks", ("epuck",), True,
        "apt-get install python3-enki2 (as root), then make engines",
        fixed=(("max_wheel_speed", 12.8), ("axle", 5.1)),  # Enki's e-puck: DifferentialWheeled(5.1, 12.8, ...)
    ),
    "physx": EngineSpec(
        "physx", "robotom.engines.physx:PhysxCars", ("car", "car-trap"), False,
        "pip install 'robotom[physx]'",
    ),
}


def world_choices() -> tuple[str, ...]:
    """What ``--world`` accepts: ``fast`` and every registered engine."""
    return (FAST, *ENGINES)


def check_name(engine: str) -> None:
    """Refuse a name ``--world`` does not know, in one line."""
    if engine not in world_choices():
        raise RobotomError(f"unknown world {engine!r} for the actor (known: {', '.join(world_choices())})")


def check_engine(engine: str, env: str) -> None:
    """Refuse an unknown engine, or one that cannot hold world ``env``, in one line."""
    check_name(engine)
    if engine == FAST:
        return
    spec = ENGINES[engine]
    if env not in spec.worlds:
        raise RobotomError(f"{engine} holds only {', '.join(spec.worlds)}, not {env}")


def engine_world(world: "World", engine: str, noise: bool = True) -> "World":
    """``world`` living in ``engine`` (``fast``: ``world`` itself), its body's parameters kept."""
    if engine == FAST:
        return world
    check_engine(engine, world.name)
    for name, value in ENGINES[engine].fixed:
        if getattr(world, name, value) != value:
            raise RobotomError(f"{engine}'s robot has {name} {value:g}, which --actor-body cannot change "
                               f"(asked for {getattr(world, name):g})")
    require_engine(engine)
    from .worlds import ENGINE_WORLDS

    cls = ENGINE_WORLDS.get((engine, type(world)))
    if cls is None:
        raise RobotomError(f"{engine} cannot hold a world of class {type(world).__name__}")
    fields = {f.name: getattr(world, f.name) for f in dataclasses.fields(world)}
    return cls(**fields, noise=bool(noise))


def require_engine(engine: str) -> None:
    """Import the engine's backend now, so that a missing engine fails before any work."""
    if engine == FAST:
        return
    spec = ENGINES[engine]
    module = spec.backend.partition(":")[0]
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise RobotomError(f"{engine} is not available ({exc}); {spec.install}") from None
    check = getattr(mod, "check_available", None)
    if check is not None:
        check()
