"""The command line's option types and shared options.

Numbers are checked to be finite and in range (``nan`` and ``inf`` are
refused with one line); the choices of ``--strategy``, ``--metric``,
``--exploration`` and ``--scale`` are read from the registries when the
command line is parsed, so a strategy registered by a user's code is a
valid choice.
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable, Sequence

import click

from .engines import world_choices
from .guard import DEFAULT_ACTOR_TIMEOUT
from .observation import MAX_NOISE


class FiniteFloat(click.ParamType):
    """A float that must be finite (``nan`` and ``inf`` are refused) and, optionally, in a range."""

    name = "number"

    def __init__(self, min: float | None = None, max: float | None = None, min_open: bool = False) -> None:
        self.min, self.max, self.min_open = min, max, min_open

    def convert(self, value: Any, param: Any, ctx: Any) -> float:
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(v):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if self.min is not None and (v < self.min or (self.min_open and v == self.min)):
            self.fail(f"{value!r} must be {'above' if self.min_open else 'at least'} {self.min:g}", param, ctx)
        if self.max is not None and v > self.max:
            self.fail(f"{value!r} must be at most {self.max:g}", param, ctx)
        return v


class LayerSizes(click.ParamType):
    """``N[,N..]``: the models' hidden layer sizes, each a whole number from 1 to :data:`MAX_HIDDEN`."""

    name = "N[,N..]"

    def convert(self, value: Any, param: Any, ctx: Any) -> tuple[int, ...]:
        if isinstance(value, tuple):
            return value
        parts = str(value).split(",")
        # a few ASCII digits only: str.isdigit is true of a superscript two, and \s of control
        # characters, which int() refuses; int() refuses over 4300 digits too
        if not all(re.fullmatch(r"[ \t]*[0-9]{1,4}[ \t]*", p) and 1 <= int(p) <= MAX_HIDDEN for p in parts) or len(parts) > 8:
            self.fail(f"{value!r} is not a comma-separated list of at most 8 layer sizes from 1 to {MAX_HIDDEN}",
                      param, ctx)
        return tuple(int(p) for p in parts)


#: the widest hidden layer the command line takes (a network of this width already has
#: thousands of weights: more than a dozen trajectories can identify)
MAX_HIDDEN = 64
HIDDEN = click.option("--hidden", type=LayerSizes(), default=None, help="The observer's models' hidden layers, e.g. 8 or 4,4 (wider models can approximate actors that are not networks of the default size, for more time per fit). [default: 4]")
ACTOR_TIMEOUT = click.option("--actor-timeout", type=FiniteFloat(min=0, max=1e6, min_open=True), default=DEFAULT_ACTOR_TIMEOUT, show_default=True, metavar="S", help="Seconds one call of a MODULE:NAME actor may take before the run stops.")
#: cm: how far from the origin a light, trap or start may be put (a plane of 10 km)
COORDINATE = FiniteFloat(min=-1e6, max=1e6)


# -- choices that come from the registries --------------------------------
def strategy_names() -> Sequence[str]:
    from .strategies import strategy_names

    return strategy_names()


def metric_names() -> Sequence[str]:
    from .rollout import ALL_METRICS

    return ALL_METRICS


def exploration_names() -> Sequence[str]:
    from .observer_config import EXPLORATIONS

    return EXPLORATIONS


def model_names() -> Sequence[str]:
    from .observer_config import AUTO_CLIP_MODEL, AUTO_MODEL, MODELS

    return (*MODELS, AUTO_MODEL, AUTO_CLIP_MODEL)


def scale_names() -> Sequence[str]:
    from .config import SCALES

    return SCALES


class RegistryChoice(click.Choice):
    """A ``click.Choice`` whose choices are read from a registry when needed.

    So a strategy registered after this module was imported (by a user's
    code that then calls :func:`main`) is a valid ``--strategy``.
    """

    def __init__(self, source: Callable[[], Sequence[str]]) -> None:
        self._source = source
        super().__init__((), case_sensitive=True)

    @property  # type: ignore[override]
    def choices(self) -> Sequence[str]:
        return tuple(self._source())

    @choices.setter
    def choices(self, value: Sequence[str]) -> None:  # click.Choice sets it once
        pass


class StrategyOption(click.Option):
    """``--strategy``: its help lists every registered strategy with its description."""

    def get_help_record(self, ctx: click.Context) -> tuple[str, str] | None:
        from .config import NOISY_DEFAULT_STRATEGY, noisy_default
        from .strategies import DEFAULT_STRATEGY, STRATEGIES
        from .worlds import WORLDS, make_world

        parts = "; ".join(f"'{n}' {s.description}" for n, s in STRATEGIES.items())
        own = {}
        for name in WORLDS:
            try:  # a user's world that cannot be made with its defaults is left out of the help
                own[name] = noisy_default(make_world(name))
            except Exception:  # noqa: BLE001
                continue
        worlds = "; ".join(f"{s} for {' and '.join(n for n in own if own[n] == s)}" for s in dict.fromkeys(own.values()))
        # which of those serve only some model classes (Strategy.model_classes), as each declares it
        only = "; ".join(f"{s} fits only {', '.join(STRATEGIES[s].model_classes or ())}" for s in dict.fromkeys(own.values())
                         if s in STRATEGIES and STRATEGIES[s].model_classes is not None)
        self.help = (f"{self.help_prefix}: {parts}. [default: {DEFAULT_STRATEGY} on exact poses; "
                     f"with any --position-noise, --heading-noise, --positions-only or --frame-interval, {worlds} "
                     f"({NOISY_DEFAULT_STRATEGY} for a model class the world's strategy does not serve"
                     f"{': ' + only if only else ''}; --model auto takes the plain network's)]")
        return super().get_help_record(ctx)

    help_prefix = "Observer search"
SEED = click.option("--seed", type=click.IntRange(min=0, max=2**63 - 1), default=0, show_default=True, help="Root seed (one integer).")
ENV = click.option("--env", "env", required=True, metavar="ENV", help="World: car, car-trap or epuck (or a registered one).")


METRIC = click.option("--metric", type=RegistryChoice(metric_names), default=None, help="How models are compared with the actor's trajectories: 'delta' is the paper's per-step dx, dy of free-running models (Figure 3); 'position' compares positions at equal times; 'blend' adds both; 'onestep' puts the model at each observed pose and compares its next pose. [default: position]")
STRATEGY = click.option("--strategy", cls=StrategyOption, type=RegistryChoice(strategy_names), default=None)
ITERATIONS = click.option("--iterations", type=click.IntRange(min=1, max=10**6), default=None, help="Strategies lm, oe: Levenberg-Marquardt iterations per EEA cycle. [default: the scale's]")
EXPLORATION = click.option("--exploration", type=RegistryChoice(exploration_names), default=None, help="Next light: where the models disagree most (eea) or at random. [default: eea]")
MODEL = click.option("--model", type=RegistryChoice(model_names), default=None, help="The observer's model class: 'network', the actor's own (memoryless); 'lag', the same with a learned first-order lag on each motor (state, for actors whose motors lag); 'delay', the same reading its sensors a learned number of steps late, up to 4 (for actors that act on old readings); 'lag+delay', both; 'clip', the network with linear output neurons clipped at the motors' limits (for actors whose commands are clipped, not squashed, as hand-written vehicles' are), and 'clip+lag', 'clip+delay', 'clip+lag+delay'; 'auto', the plain network's EEA, then the network, 'lag' and 'delay' each fitted to the final bank and the one that follows it most closely kept (about three times the time); 'auto+clip', the same and then the chosen class's clipped twin (clip, clip+lag, clip+delay) fitted too (about four times). [default: network]")
SCALE = click.option("--scale", type=RegistryChoice(scale_names), default="quick", show_default=True, help="smoke: seconds, learns little; quick: the default; paper: the paper's sizes.")


def _grouped(wrapper: Callable[..., Any], f: Callable[..., Any], options: Sequence[Callable[..., Any]]) -> Callable[..., Any]:
    """``wrapper`` (which passes a group of options on to ``f`` as one value) dressed as ``f``, with
    the group's click ``options`` in order."""
    import functools

    wrapped = functools.update_wrapper(wrapper, f)
    for option in reversed(options):
        wrapped = option(wrapped)
    return wrapped


def observation_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--position-noise``, ``--heading-noise``, ``--positions-only``, ``--frame-interval``:
    what the observer sees of the actor (:mod:`robotom.observation`); the command gets them as
    one ``observation`` dict of the values given."""
    options = [
        click.option("--position-noise", type=FiniteFloat(min=0, max=MAX_NOISE), default=None, metavar="CM",
                     help="Tracking noise: standard deviation (cm) of Gaussian noise on every observed x and y. [default: 0]"),
        click.option("--heading-noise", type=FiniteFloat(min=0, max=1e4), default=None, metavar="RAD",
                     help="Standard deviation (rad) of Gaussian noise on every observed heading. [default: 0]"),
        click.option("--positions-only", is_flag=True, default=False,
                     help="The observer sees no heading (a camera tracking a dot); it infers it."),
        click.option("--frame-interval", type=FiniteFloat(min=0, max=1e6, min_open=True), default=None, metavar="S",
                     help="The tracker reports a position every S seconds, a multiple of the world's step. [default: every step]"),
    ]

    def wrapper(*args: Any, position_noise: Any, heading_noise: Any, positions_only: bool, frame_interval: Any, **kw: Any) -> Any:
        observation = {"position_noise": position_noise, "heading_noise": heading_noise,
                       "positions_only": positions_only or None, "frame_interval": frame_interval}
        return f(*args, observation=observation, **kw)

    return _grouped(wrapper, f, options)


def actor_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--actuator-noise``, ``--actor-body``: how the actor differs from what the observer
    assumes (:mod:`robotom.embodiment`); the command gets them as one ``embodiment`` dict."""
    options = [
        click.option("--actuator-noise", type=FiniteFloat(min=0, max=10), default=None, metavar="F",
                     help="Gaussian noise of this standard deviation on each of the actor's outputs (range [-1, 1]) at every step, seeded. [default: 0]"),
        click.option("--actor-body", type=str, default=None, metavar="KEY=VALUE,...",
                     help="The actor's body differs from the observer's: world parameters, e.g. max_speed=30,max_steering=2.5 (robotom info --env ENV lists them). [default: the observer's]"),
        click.option("--world", type=click.Choice(world_choices()), default=None,
                     help="Where the actor lives: robotom's fast simulator, or the engine the paper used (enki: the e-puck in Enki; physx: the cars in PhysX). The observer always models it with the fast simulator. [default: fast]"),
        click.option("--engine-noise/--no-engine-noise", default=None,
                     help="The engine's own noise (Enki: +-5 % on each wheel speed), seeded. [default: on]"),
    ]

    def wrapper(*args: Any, actuator_noise: Any, actor_body: Any, world: Any, engine_noise: Any, **kw: Any) -> Any:
        return f(*args, embodiment={"actuator_noise": actuator_noise, "body": actor_body,
                                    "engine": world, "engine_noise": engine_noise}, **kw)

    return _grouped(wrapper, f, options)


_REFITS = click.option("--refits", type=click.IntRange(min=0), default=None, help="After the EEA, fit the models' class to the final bank this many more times from fresh starts and keep the fit that follows the bank most closely (with --model auto, the class chosen from the bank, and the plain network in turn where another was chosen): a second search, for one more observer's time each. [default: 0]")
_REFIT_UNTIL = click.option("--refit-until", type=FiniteFloat(min=1), default=None, metavar="RATIO", help="With --refits: no more refits once the kept fit follows the bank within RATIO times the tracker's noise floor (its noise sigma times sqrt(pi/2), the distance of the actor itself from the track on average), so that a run whose search reached what the data allow pays for no second search (an actor outside the observer's class or body may never reach the floor: then every refit is done); needs the tracker's noise (--position-noise; robotom fit: --track-noise). [default: every refit]")
_REDRAW_PARTICLES = click.option("--redraw-particles", is_flag=True, default=None, help="With --refits: each refit starts its warm fits from its own draw of oe-pf's particle smoother (the car bodies' poses reconstructed from the track), not from the EEA's reconstruction: a second search from a second reconstruction; where the observer draws no particles (another strategy, the e-puck's body, a tracker's noise not known) there is nothing to redraw, and it is an error. [default: the EEA's reconstruction]")


def refit_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--refits``, ``--refit-until``, ``--redraw-particles``: the second search after the EEA
    (:mod:`robotom.selection`); the command gets them as one ``refitting`` dict of the
    :class:`robotom.observer_config.ObserverConfig` fields given (``None`` where not given)."""

    def wrapper(*args: Any, refits: Any, refit_until: Any, redraw_particles: Any, **kw: Any) -> Any:
        return f(*args, refitting={"refits": refits, "refit_until": refit_until,
                                   "redraw_particles": redraw_particles or None}, **kw)

    return _grouped(wrapper, f, [_REFITS, _REFIT_UNTIL, _REDRAW_PARTICLES])


LIGHT_ANGLES = click.option("--light-angles", type=click.IntRange(min=1, max=100_000), default=None, metavar="N",
                            help="Exploitation: candidate light angles (equally spaced) for ToM and the oracle; 720 makes the grid no floor. [default: 120]")


def comma_names(value: str, param_hint: str | None = None) -> list[str]:
    """The names of a comma-separated list, stripped; "lm,,oe" or "lm," (a name left out, not a
    choice) is a usage error."""
    items = [v.strip() for v in value.split(",")]
    if len(items) > 1 and not all(items):
        raise click.BadParameter(f"{value!r} has an empty name between commas", param_hint=param_hint)
    return [v for v in items if v]


def choices_of(source: Callable[[], Sequence[str]]):
    """Callback for a comma-separated list of names from a registry."""

    def convert(ctx: Any, param: Any, value: str | None) -> list[str] | None:
        if value is None:
            return None
        allowed = tuple(source())
        items = comma_names(value)
        twice = sorted({v for v in items if items.count(v) > 1})
        if twice:
            raise click.BadParameter(f"{value!r} names {', '.join(twice)} more than once")
        bad = [v for v in items if v not in allowed]
        if bad or not items:
            raise click.BadParameter(f"{value!r}: choose from {', '.join(allowed)} (comma-separated)")
        return items

    return convert
