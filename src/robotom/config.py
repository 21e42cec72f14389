"""Run configuration: frozen dataclasses, the scales, presets and overrides, and reading a config back.

``smoke`` runs in seconds and learns little: it exercises the plumbing.
``quick`` is sized to finish ``robotom run`` in about a minute on one core;
``paper`` uses the sizes of Section 4: actor population 20 for 50
generations, observer population 20 for 30000 generations (the cars, PhysX
in the paper) or 1000 (the e-puck, Enki in the paper), over 12 EEA cycles
(Figure 9 shows the models converged at eleven trajectories).

The generations are those of the ES strategies; the default ``"lm"``
strategy (Levenberg-Marquardt) counts iterations per cycle instead, and
gets five times as many at the paper's scale as at the quick one.

Every configuration dataclass validates itself when built, so a
configuration that exists can run. :func:`configure` is the one place a
strategy's preset and a user's overrides are applied; :func:`from_dict`
rebuilds any configuration from the dict :meth:`RunConfig.to_dict` wrote
(``report.json``'s ``config``).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from typing import Any, TypeVar

from .actor_learning import ActorConfig
from .embodiment import EmbodimentConfig
from .errors import RobotomError
from .exploitation import ExploitConfig
from .observation import ObservationConfig
from .observer_config import AUTO_CLASSES, AUTO_CLIP_MODEL, AUTO_MODEL, ObserverConfig, eea_class
from .strategies import get_strategy

SCALES = ("smoke", "quick", "paper")

#: observer generations (in all, over the EEA cycles) per scale and world
OBSERVER_GENERATIONS = {
    "smoke": {"default": 40},
    "quick": {"default": 3000},
    "paper": {"default": 30000, "epuck": 1000},
}

#: "lm" strategy: Levenberg-Marquardt iterations per EEA cycle, per scale
LM_ITERATIONS = {"smoke": 3, "quick": 40, "paper": 200}

T = TypeVar("T")


@dataclass(frozen=True)
class RunConfig:
    """Everything one ``robotom run`` does, apart from the world and the seed."""

    actor: ActorConfig = field(default_factory=ActorConfig)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    exploit: ExploitConfig = field(default_factory=ExploitConfig)
    n_heldout: int = 20  #: held-out lights for prediction errors
    #: what the observer sees of the actor (:mod:`robotom.observation`; default: every pose exactly)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    #: how the actor differs from what the observer assumes (:mod:`robotom.embodiment`; default: not at all)
    embodiment: EmbodimentConfig = field(default_factory=EmbodimentConfig)

    def __post_init__(self) -> None:
        if self.n_heldout < 1:
            raise RobotomError("n_heldout must be at least 1")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Any) -> "RunConfig":
        """The configuration :meth:`to_dict` wrote (also after a JSON round trip)."""
        return from_dict(cls, data)


def scale_config(scale: str, env: str) -> RunConfig:
    """The configuration of ``scale`` ("smoke", "quick" or "paper") for world ``env``."""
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


def observing(config: RunConfig, **fields: Any) -> RunConfig:
    """``config`` seeing the actor through the given observation fields (``None`` values ignored)."""
    given = {k: v for k, v in fields.items() if v is not None}
    known = {f.name for f in dataclasses.fields(ObservationConfig)}
    unknown = sorted(set(given) - known)
    if unknown:
        raise RobotomError(f"unknown observation setting(s) {', '.join(unknown)}")
    return dataclasses.replace(config, observation=dataclasses.replace(config.observation, **given))


def embodied(
    config: RunConfig, actuator_noise: float | None = None, body: Any = None,
    engine: str | None = None, engine_noise: bool | None = None,
) -> RunConfig:
    """``config`` with the actor's actuator noise, body (``KEY=VALUE,...`` text or pairs), the
    world it lives in (``fast`` or an engine) and the engine's noise given (``None``: as it was)."""
    from .embodiment import parse_body

    e = config.embodiment
    if actuator_noise is not None:
        e = dataclasses.replace(e, actuator_noise=actuator_noise)
    if engine is not None:
        e = dataclasses.replace(e, engine=engine)
    if engine_noise is not None:
        e = dataclasses.replace(e, engine_noise=engine_noise)
    if body is not None:
        e = dataclasses.replace(e, body=parse_body(body) if isinstance(body, str) else tuple(body))
    return dataclasses.replace(config, embodiment=e)


#: the strategy used when none is named, the observer does not see exact poses, and the world
#: names none of its own for the model class (:func:`noisy_default`)
NOISY_DEFAULT_STRATEGY = "oe-warm"


def noisy_default(world: Any = None, model: str | None = None) -> str:
    """The default strategy for an observation that is not exact: the world's own
    ``noisy_strategy`` (``oe-pf`` for the cars, ``oe-warm`` for the e-puck) for the model
    classes that strategy serves (:meth:`robotom.strategies.Strategy.serves`: ``oe-pf`` fits
    only plain and clipped networks by errors in variables), and otherwise, or when no world is
    given, :data:`NOISY_DEFAULT_STRATEGY` (models with state).

    ``--model auto`` (and ``auto+clip``) takes the strategy of the class its EEA runs, the plain
    network (:data:`AUTO_CLASSES`): in the cars ``oe-pf``, whose EEA is then the default's own, and
    the classes with state it fits after it are fitted as the strategy fits a class it does not
    serve (``oe-pf``: one-step fits to the particle smoother's poses; :mod:`robotom.selection`)."""
    if world is not None:
        own = str(getattr(world, "noisy_strategy", NOISY_DEFAULT_STRATEGY))
        if get_strategy(own).serves(eea_class(model or "network")):
            return own
    return NOISY_DEFAULT_STRATEGY


def strategy_for(strategy: str | None, observation: ObservationConfig, world: Any = None,
                 model: str | None = None) -> str | None:
    """The strategy named, or, when none is and the observation is not exact,
    :func:`noisy_default` for ``world`` and ``model`` (``lm``'s one-step fit is exact on exact
    poses and biased on noisy ones); None: the default."""
    if strategy is None and not observation.exact:
        return noisy_default(world, model)
    return strategy


def configure(config: RunConfig, strategy: str | None = None, **observer: Any) -> RunConfig:
    """``config`` with strategy ``strategy``'s preset and then the given observer fields applied.

    ``None`` values are ignored (an option the user did not give), so the
    command line passes its options straight through. Validated as built:
    a bad value is a one-line :class:`RobotomError`.
    """
    fields = dict(get_strategy(strategy).preset()) if strategy is not None else {}
    known = {f.name for f in dataclasses.fields(ObserverConfig)}
    unknown = sorted(set(observer) - known)
    if unknown:
        raise RobotomError(f"unknown observer setting(s) {', '.join(unknown)}")
    fields.update({k: v for k, v in observer.items() if v is not None})
    if fields.get("model") in (AUTO_MODEL, AUTO_CLIP_MODEL):  # the plain network's EEA, then the class chosen
        clipped = fields["model"] == AUTO_CLIP_MODEL  # from the bank (and its clipped twin, for auto+clip)
        fields.update(model=eea_class(fields["model"]), select_models=AUTO_CLASSES, select_clipped=clipped)
    elif "model" in fields:
        fields.setdefault("select_models", ())
        fields.setdefault("select_clipped", False)
    return dataclasses.replace(config, observer=dataclasses.replace(config.observer, **fields))


# -- reading a configuration back ------------------------------------------
def from_dict(cls: type[T], data: Any, where: str = "config") -> T:
    """An instance of dataclass ``cls`` from a dict of its fields (missing fields: defaults).

    Nested dataclasses, tuples and optional values are rebuilt from their
    type annotations; an unknown key or a value of the wrong type is a
    one-line :class:`RobotomError` naming it (``where`` is its path).
    """
    if not isinstance(data, dict):
        raise RobotomError(f"{where}: expected an object, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        raise RobotomError(f"{where}: unknown key(s) {', '.join(map(str, unknown))}")
    kwargs = {k: _convert(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    return cls(**kwargs)


def _convert(hint: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value, where)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, where)
            except RobotomError as exc:
                errors.append(str(exc))
        raise RobotomError(errors[0] if errors else f"{where}: unexpected value {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise RobotomError(f"{where}: expected a list, got {type(value).__name__}")
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise RobotomError(f"{where}: expected {len(args)} items, got {len(value)}")
        return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if hint is bool:
        if not isinstance(value, bool):
            raise RobotomError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise RobotomError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RobotomError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise RobotomError(f"{where}: expected a string, got {value!r}")
        return value
    raise RobotomError(f"{where}: cannot read a value of type {hint!r}")
