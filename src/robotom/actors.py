"""Actors: what the observer watches but never reads.

An actor is given as a SPEC:

* a path to a controller file (``actor.json``, see :mod:`robotom.controller`),
* or ``MODULE:NAME``, any importable Python callable that maps a sensor
  vector (``(n_inputs,)`` floats in [0, 1]) to ``n_outputs`` motor values
  in [-1, 1]. Values outside [-1, 1] are clipped. It is untrusted code
  (:mod:`robotom.guard`): one that raises, calls ``sys.exit()``, returns
  anything but ``n_outputs`` finite numbers or takes longer than its
  timeout for one call (default 10 s) gets an
  :class:`~robotom.errors.ActorError` that names it, and what it prints
  goes to standard error. It should be stateless (it is called once per
  step, trajectories one after another);
* or ``MODULE:NAME()``, a factory: ``NAME()`` is called for a fresh actor
  (of the kind above) at the start of every trajectory, so actors with
  state (motor lag, sensor latency, recurrent units) work
  (:class:`ActorFactory`).

:func:`observe_actor` is the only bridge between actor and observer: it
returns the actor's poses under the scenes the observer chose.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import inspect
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .controller import Controller
from .errors import ActorError, RobotomError, one_line
from .guard import DEFAULT_ACTOR_TIMEOUT, GuardedCalls, check_timeout, describe_exception, exit_call
from .rollout import rollout
from .worlds.base import Scene, World


@dataclass(frozen=True)
class CallableActor:
    """A Python callable as an actor; ``name`` is what error messages show.

    ``timeout`` (seconds, None for none) bounds one call when the actor is
    run through :class:`~robotom.guard.GuardedCalls`, as
    :meth:`World.observe` and :func:`load_actor` do; calling the
    ``CallableActor`` itself calls ``fn`` unprotected.
    """

    fn: Callable[[np.ndarray], Any]
    name: str
    timeout: float | None = DEFAULT_ACTOR_TIMEOUT

    def __post_init__(self) -> None:
        object.__setattr__(self, "timeout", check_timeout(self.timeout))

    def __call__(self, sensors: np.ndarray) -> Any:
        return self.fn(sensors)


@dataclass(frozen=True)
class ActorFactory:
    """``MODULE:NAME()``: ``NAME()`` makes a fresh actor for every trajectory.

    For actors with state: motor lag, sensor latency, a recurrent network.
    Each trajectory starts from a new instance (``NAME()`` called with no
    arguments), so one trajectory's state never leaks into the next. What
    ``NAME()`` returns must be callable as a stateless actor's function is;
    making it runs user code (what it prints goes to standard error, an
    exception or ``sys.exit()`` is an :class:`~robotom.errors.ActorError`).
    """

    make: Callable[[], Any]
    name: str
    timeout: float | None = DEFAULT_ACTOR_TIMEOUT

    def __post_init__(self) -> None:
        object.__setattr__(self, "timeout", check_timeout(self.timeout))

    def fresh(self) -> CallableActor:
        """A new instance, as a :class:`CallableActor`."""
        shown = one_line(self.name)

        def make() -> Any:
            try:
                return self.make()
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as exc:
                raise ActorError(f"actor {shown}: making an actor raised {describe_exception(exc)}") from None

        obj = _user_code(shown, "making an actor", make)
        if not callable(obj):
            raise ActorError(f"actor {shown}: what {self.name} returned is not callable")
        return CallableActor(obj, self.name, self.timeout)


Actor = Controller | CallableActor | ActorFactory


def _source_digest(obj: Any) -> str | None:
    """SHA-256 of the source file of the module that defines ``obj`` (a function, a class, or an
    instance of one), or None where it has none (a built-in, code typed at a prompt)."""
    target = obj if inspect.isroutine(obj) or inspect.isclass(obj) else type(obj)
    try:
        source = inspect.getsourcefile(target) or inspect.getfile(target)
        return hashlib.sha256(Path(source).read_bytes()).hexdigest()
    except (TypeError, OSError):
        return None


def identity(actor: Any) -> dict[str, Any]:
    """What an actor *is*, for whatever must not mix the work of two actors (an EEA checkpoint,
    a study's kept runs): a network by its architecture and weights, not by the file it came
    from, so that an actor file rewritten in place is another actor; ``MODULE:NAME`` and
    ``MODULE:NAME()`` by their name and the source file that defines them, so that editing that
    file is another actor too. (Code the file imports from elsewhere is not covered.)"""
    if isinstance(actor, Controller):
        layers = repr(actor.layers)  # the output transfer too (controller.Layers)
        digest = hashlib.sha256(layers.encode() + np.ascontiguousarray(actor.params, dtype=np.float64).tobytes())
        return {"kind": "network", "world": actor.world, "layers": layers, "sha256": digest.hexdigest()}
    if isinstance(actor, CallableActor):
        return {"kind": "callable", "name": actor.name, "source_sha256": _source_digest(actor.fn)}
    if isinstance(actor, ActorFactory):
        return {"kind": "factory", "name": actor.name, "source_sha256": _source_digest(actor.make)}
    return {"kind": type(actor).__qualname__, "source_sha256": _source_digest(actor)}


def _user_code(spec: str, what: str, thunk: Callable[[], Any]) -> Any:
    """``thunk()`` (importing or reading the user's module): prints to stderr, exits and errors as ActorError."""
    try:
        with contextlib.redirect_stdout(sys.stderr):
            return thunk()
    except KeyboardInterrupt:
        raise
    except SystemExit as exc:
        raise ActorError(f"actor {spec}: {what} called {exit_call(exc)}") from None


def load_callable(spec: str, timeout: float | None = DEFAULT_ACTOR_TIMEOUT) -> CallableActor:
    """The callable ``MODULE:NAME`` as an actor (imported, not yet called).

    Importing runs the module's code: what it prints goes to standard error,
    an exception or ``sys.exit()`` there is an ActorError. The import itself
    is not timed (a slow import of a large library is not a hung actor).
    """
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise RobotomError(f"actor {one_line(spec)!r}: expected a controller file or MODULE:NAME")
    timeout = check_timeout(timeout)
    shown = one_line(spec)  # what messages show: one line, whatever the user typed
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())  # as `python -m` would, for the user's own modules

    def import_it() -> Any:
        try:
            return importlib.import_module(module_name)
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # import errors of user code, of any kind
            raise ActorError(f"actor {shown}: cannot import {module_name!r} ({describe_exception(exc)})") from None

    def get_attr() -> Any:
        obj = module
        for part in attr.split("."):
            try:
                obj = getattr(obj, part)
            except AttributeError:
                raise ActorError(f"actor {shown}: {module_name!r} has no attribute {attr!r}") from None
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as exc:  # a module __getattr__ or a property: user code
                raise ActorError(f"actor {shown}: getting {attr!r} raised {describe_exception(exc)}") from None
        return obj

    module = _user_code(shown, f"importing {module_name!r}", import_it)
    obj = _user_code(shown, f"getting {attr!r}", get_attr)
    if not callable(obj):
        raise ActorError(f"actor {shown}: {attr!r} is not callable")
    return CallableActor(obj, spec, timeout)


def load_actor(spec: str, world: World, timeout: float | None = DEFAULT_ACTOR_TIMEOUT) -> Actor:
    """The actor named by ``spec`` (a controller file or ``MODULE:NAME``), checked.

    A ``MODULE:NAME`` actor is called once on a probe (all sensors 0.5)
    through the same protected call as every step (:class:`GuardedCalls`);
    ``timeout`` (seconds, None for none) bounds each of its calls.
    """
    path = Path(spec)
    try:
        is_file = path.is_file()
    except (OSError, ValueError):  # a name too long for a file name, say
        is_file = False
    if spec.endswith(".json") or is_file:
        return Controller.load(path, world)
    if spec.endswith("()"):  # MODULE:NAME(): a fresh actor from NAME() for every trajectory
        made = load_callable(spec[:-2], timeout)
        factory = ActorFactory(made.fn, spec, timeout)
        probe = factory.fresh()
        with GuardedCalls(probe, world.n_outputs) as call:
            call(np.full(world.n_inputs, 0.5))
        return factory
    actor = load_callable(spec, timeout)
    with GuardedCalls(actor, world.n_outputs) as call:
        call(np.full(world.n_inputs, 0.5))
    return actor


def observe_actor(world: World, actor: Actor, scene: Scene, steps: int | None = None) -> np.ndarray:
    """The actor's trajectories ``(K, T + 1, 3)`` under ``scene``.

    A network actor in a world with a fast kernel runs through it (exactly
    the same physics as :meth:`World.observe`); anything else steps through
    :meth:`World.observe`, which an engine-backed world overrides.
    """
    if isinstance(actor, Controller) and world.kernel_spec() is not None and type(world).observe is World.observe:
        traj = rollout(world, actor.params[None], actor.layers, scene, steps)[0]
    else:
        traj = world.observe(actor, scene, steps)
    bad = ~np.all(np.isfinite(traj), axis=-1)
    if bad.any():  # the actor's outputs are checked and clipped: this is the simulation itself
        k, t = map(int, np.argwhere(bad)[0])
        raise RobotomError(
            f"the simulation left the range of floating point at step {t} of scene {k} "
            f"(start {scene.starts[k].tolist()}, light {scene.lights[k].tolist()}): put them nearer the origin"
        )
    return traj
