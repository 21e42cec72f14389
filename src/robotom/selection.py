"""Choosing the model class from the data (``--model auto``).

The observer's model classes (:data:`robotom.controller.MODEL_CLASSES`)
are nested: a lagged network with lags of 0 and a delayed network with a
delay of 0 are the plain network. Which one an actor needs (motors that
lag, sensors read late, neither) is not known in advance, and a richer
class than the actor needs is a harder search. With
:attr:`~robotom.observer_config.ObserverConfig.select_models` the EEA runs
with the configured class (the plain network, for ``auto``), choosing the
lights as ever; then every other class is fitted to the final bank with the
same schedule and budget (:class:`robotom.eea.Replay`: the bank grown one
trajectory per cycle, in the order the EEA observed them), and the class
whose best model's free-running paths follow the bank most closely (mean
distance to every reported position, :func:`robotom.prediction.track_distance`:
what the observer saw, nothing else) is kept, with its ensemble.

A class replaces the one chosen so far only if it follows the bank at
least :data:`MARGIN` (5 %) and :data:`MARGIN_CM` closer: between classes
that fit about equally, the EEA's own (the simpler, for ``auto``) stays.
The rule was set on seeds 0-4 of the learned car and a few seeds of the
hand-written actors with lag and delay (README, "Choosing the class from
the data"); the studies there measure it on 20 seeds.

With :attr:`~robotom.observer_config.ObserverConfig.select_clipped`
(``--model auto+clip``) the chosen class's clipped twin (the same state,
linear outputs clipped at the motors' limits: :mod:`robotom.controller`,
"Clipped networks") is fitted to the final bank next, and replaces it by
the same rule: a hand-written vehicle that clips its commands is held by
the twin exactly, a learned actor's arctan outputs by the arctan class.

With :attr:`~robotom.observer_config.ObserverConfig.refits` the class
chosen so far (among ``select_models`` and the clipped twin; the EEA's own
without ``--model auto``) is fitted to the final bank that many more times
from fresh starts (a second search of the class the bank called for);
where that is not the EEA's own class, the refits take it and the EEA's
class in turn (``lag#2``, ``network#2``, ``lag#3``, ...), since a class
the actor does not have can win the choice from a first search of the
EEA's class that missed. With
:attr:`~robotom.observer_config.ObserverConfig.refit_until` (``--refit-until``)
no more once the fit kept follows the bank within that many times the
tracker's noise floor (:func:`robotom.prediction.noise_floor`: the actor's
own distance from a track of known Gaussian noise, on average), so that a
run whose first search reached what the data allow pays for no second one.
With :attr:`~robotom.observer_config.ObserverConfig.redraw_particles`
(``--redraw-particles``) the ``i``-th refit's warm fits start from the
``i``-th draw of ``oe-pf``'s particle smoother (:mod:`robotom.particles`),
not from the EEA's reconstruction: the poses are a random draw too.

The extra fits cost one observer's estimation each: ``auto`` takes about
three times the plain network's time, ``auto+clip`` four. Nothing of the EEA changes (its
lights, its trajectories, its history); the chosen class's models replace
the EEA's in the result. The result's ``selection`` (``report.json``'s ``model_selection``) says what
each class scored and which was kept.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np

from .eea import EEAResult, Hook, Replay
from .observer_config import ObserverConfig
from .errors import RobotomError
from .prediction import noise_floor, track_distance
from .rollout import rollout
from .worlds.base import World

#: a class replaces the chosen one only if its bank distance is this much lower, relatively ...
MARGIN = 0.05
#: ... and by at least this many cm
MARGIN_CM = 0.01


def bank_distance(world: World, result: EEAResult) -> float:
    """Mean distance (cm) of ``result``'s best model's free-running paths from every position
    reported in its bank (the same as ``report.json``'s ``bank_fit.tom_single.mean``)."""
    pred = rollout(world, result.models[:1], result.layers, result.scene)[0]
    return float(track_distance(pred, result.trajectories).mean())


class _Progress(Hook):
    """``progress("model CLASS", cycles done, cycles)`` after every cycle of a class's fit."""

    def __init__(self, progress: Callable[[str, int, int], None], model: str) -> None:
        self.progress, self.label = progress, f"model {model}"

    def after_cycle(self, observer: Any, state: Any) -> None:
        self.progress(self.label, state.cycle, observer.config.trajectories)


def fit_class(world: World, config: ObserverConfig, result: EEAResult, model: str, rng: np.random.Generator,
              progress: Callable[[str, int, int], None] | None = None) -> EEAResult:
    """Models of class ``model`` fitted to ``result``'s bank, with ``config``'s strategy, schedule and
    budget (:class:`robotom.eea.Replay`)."""
    cfg = dataclasses.replace(config, model=model, select_models=(), select_clipped=False)
    hooks = [_Progress(progress, model)] if progress is not None else []
    return Replay(world, cfg, result.scene, result.trajectories).fit(rng, hooks)


def clipped_twin(model: str) -> str:
    """The clipped network with the state of class ``model``: ``network`` -> ``clip``, ``lag`` ->
    ``clip+lag`` (:mod:`robotom.controller`, "Clipped networks")."""
    return "clip" if model == "network" else f"clip+{model}"


def better(candidate: float, chosen: float) -> bool:
    """Whether a bank distance ``candidate`` beats ``chosen`` by :data:`MARGIN` and :data:`MARGIN_CM`."""
    return bool(np.isfinite(candidate)) and (
        not np.isfinite(chosen) or (candidate <= (1.0 - MARGIN) * chosen and chosen - candidate >= MARGIN_CM)
    )


def refit_classes(bases: list[str], refits: int) -> list[str]:
    """The classes of ``refits`` refits that take the classes ``bases`` in turn."""
    return [bases[i % len(bases)] for i in range(refits)]


def refit_names(bases: list[str], refits: int) -> list[str]:
    """The names of ``refits`` refits that take the classes ``bases`` in turn (:func:`refit_classes`),
    each numbered after the fits of its class before it: ``["lag", "network"]``, 3 refits: ``lag#2``,
    ``network#2``, ``lag#3``."""
    return [f"{model}#{i // len(bases) + 2}" for i, model in enumerate(refit_classes(bases, refits))]


def known_noise(config: ObserverConfig) -> float:
    """The tracker's noise (cm) ``refit_until`` measures the fits against; a one-line error where
    the observer does not know it (exact poses, or recorded tracks without ``--track-noise``)."""
    if config.track_noise is None:
        raise RobotomError("--refit-until compares the fit with the tracker's noise, which this observer does not know "
                           "(simulate it with --position-noise, or give robotom fit --track-noise)")
    return float(config.track_noise)


def select_class(world: World, config: ObserverConfig, result: EEAResult, rng: np.random.Generator,
                 progress: Callable[[str, int, int], None] | None = None) -> EEAResult:
    """The EEA's ``result`` with the models of the class that follows its bank most closely, among
    ``config.select_models`` (see the module docstring), and what the choice was made of as its
    ``selection``.

    Each class's fit draws from its own child of ``rng``, in ``select_models``' order, so adding a
    class does not change the others' fits. Where the EEA's class is kept, so are its models."""
    scores: dict[str, float] = {config.model: bank_distance(world, result)}
    fits: dict[str, EEAResult] = {config.model: result}
    others = [m for m in config.select_models if m != config.model]
    # with ``refit_until``, the fit the refits stop at (a noise not known is an error before any fit)
    floor = None if config.refit_until is None else noise_floor(known_noise(config))
    target = None if floor is None else config.refit_until * floor
    for model, child in zip(others, rng.spawn(len(others))):
        fits[model] = fit_class(world, config, result, model, child, progress)
        scores[model] = bank_distance(world, fits[model])
    chosen = config.model
    for model in others:
        if better(scores[model], scores[chosen]):
            chosen = model
    # the chosen class's clipped twin (``select_clipped``), from the generator spawned after the classes'
    # (where no refits are asked for, the one it had when it came after them)
    clipped: list[str] = []
    if config.select_clipped:
        twin = clipped_twin(chosen)
        fits[twin] = fit_class(world, config, result, twin, rng.spawn(1)[0], progress)
        scores[twin] = bank_distance(world, fits[twin])
        clipped.append(twin)
        if better(scores[twin], scores[chosen]):
            chosen = twin
    # the refits (``refits``): fresh searches of the class the bank chose (the clipped twin where it
    # was kept) and, where that is not the EEA's own class, of the EEA's class in turn: a first search
    # of the EEA's class that missed can lose the choice to a class the actor does not have, and a
    # second search of it is what wins it back; where the EEA's class was chosen every refit is of it.
    # Named "network#2", "delay#2", "clip#2", ..., their generators spawned after the classes' and the
    # twin's, so those fits do not depend on them. With ``refit_until``, no refit once the fit kept so
    # far follows the bank within that many times the tracker's noise floor (each refit's generator
    # is spawned all the same, so a refit done is the same refit whether or not later ones are skipped).
    bases = [chosen] if chosen == config.model else [chosen, config.model]
    names = refit_names(bases, config.refits)
    refits: list[str] = []
    for draw, (name, model, child) in enumerate(zip(names, refit_classes(bases, config.refits), rng.spawn(len(names))),
                                                start=1):
        if target is not None and scores[chosen] <= target:
            break
        # with ``redraw_particles`` the draw-th refit starts its warm fits from its own draw of the particles
        refit = dataclasses.replace(config, particle_draw=draw) if config.redraw_particles else config
        fits[name] = fit_class(world, refit, result, model, child, progress)
        scores[name] = bank_distance(world, fits[name])
        refits.append(name)
        if better(scores[name], scores[chosen]):
            chosen = name
    candidates = [*dict.fromkeys([config.model, *config.select_models]), *clipped, *refits]
    record = {
        "candidates": candidates,
        "bank_distance": {m: (scores[m] if np.isfinite(scores[m]) else None) for m in candidates},
        "chosen": chosen,
        "margin": MARGIN,
        "margin_cm": MARGIN_CM,
    }
    if config.redraw_particles:
        record["redraw_particles"] = True
    if floor is not None:  # how many of the refits asked for were done, and why the others were not
        record.update(refits_done=len(refits), refits_asked=config.refits, refit_until=config.refit_until,
                      noise_floor_cm=floor)
    if chosen == config.model:
        return dataclasses.replace(result, selection=record)
    pick = fits[chosen]
    return dataclasses.replace(result, models=pick.models, fitness=pick.fitness, members=pick.members, layers=pick.layers,
                               selection=record)
