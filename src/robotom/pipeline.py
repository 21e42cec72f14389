"""The theory-of-mind pipeline, end to end (Section 3, steps 1-4).

:func:`run` learns an actor, lets the observer model it with EEA, and then
uses the models to lure the actor into traps; :func:`observe` runs only the
observer against an actor a user supplies. Both take one integer seed and
derive every generator from it with ``SeedSequence.spawn``, so the same
seed gives the same numbers, and return a :class:`Outcome` that
:func:`write_outcome` saves (every file atomically, ``report.json`` last).

``report.json`` (documented in the README) holds:

* ``errors``: ``straight_line``, ``tom_single``, ``tom_ensemble``, each with
  ``mean`` and ``per_trap`` (cm), for ``run``;
* ``heldout``: the same three with ``mean`` and ``per_light``: mean
  distance (cm) between predicted and actual paths on lights the observer
  never used, and ``path_extent`` (cm), the mean over those lights of the
  actor's farthest distance from its start;
* ``env``, ``seed``, ``config``, ``world``, ``version`` and the observer's
  per-cycle ``history``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .actor_learning import learn_actor
from .actors import Actor, observe_actor
from .config import RunConfig
from .controller import Controller
from .eea import EEAResult, Observer
from .exploitation import ExploitResult, exploit
from .io import atomic_write_json
from .placement import decode, random_placements
from .prediction import ensemble_mean, ensemble_spread, mean_step_length, prediction_error, straight_line
from .rollout import rollout
from .worlds.base import Scene, World
from .progress import Progress



@dataclass(frozen=True)
class Outcome:
    report: dict[str, Any]
    eea: EEAResult
    actor: Controller | None = None
    exploitation: ExploitResult | None = None


def _generators(seed: int | np.random.SeedSequence) -> dict[str, np.random.Generator]:
    names = ("actor", "observer", "heldout")
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    children = ss.spawn(len(names))
    return {n: np.random.default_rng(c) for n, c in zip(names, children)}


def heldout_errors(world: World, result: EEAResult, scene: Scene, actual: np.ndarray) -> dict[str, Any]:
    """Prediction errors on held-out lights: best model, ensemble, straight line."""
    pred = rollout(world, result.ensemble, result.layers, scene)
    sle = straight_line(scene, world.steps, mean_step_length(result.trajectories))
    per = {
        "straight_line": prediction_error(sle, actual),
        "tom_single": prediction_error(pred[0], actual),
        "tom_ensemble": prediction_error(ensemble_mean(pred), actual),
    }
    out: dict[str, Any] = {k: {"mean": float(v.mean()), "per_light": [float(x) for x in v]} for k, v in per.items()}
    extent = np.linalg.norm(actual[..., :2] - actual[:, :1, :2], axis=-1).max(axis=1)
    out["path_extent"] = float(extent.mean())
    # The ensemble's disagreement as a confidence estimate: does it rank the
    # held-out lights as the ensemble's actual error does?
    spread = ensemble_spread(pred)
    out["confidence"] = {
        "members": int(pred.shape[0]),
        "spread_per_light": [float(x) for x in spread],
        "spearman": spearman(spread, per["tom_ensemble"]) if pred.shape[0] > 1 else None,
    }
    return out


def spearman(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman rank correlation (no ties expected in continuous data)."""
    if a.size < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return None
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def _observer_phase(
    world: World,
    actor: Actor,
    config: RunConfig,
    gens: dict[str, np.random.Generator],
    progress: Progress | None,
    checkpoint: str | Path | None = None,
) -> tuple[EEAResult, dict[str, Any]]:
    def observe_fn(scene: Scene) -> np.ndarray:
        return observe_actor(world, actor, scene)

    held_scene = decode(world, random_placements(world, config.n_heldout, gens["heldout"]))
    held_actual = observe_fn(held_scene)
    result = Observer(world, config.observer).run(
        observe_fn, gens["observer"], progress, heldout=(held_scene, held_actual), checkpoint=checkpoint
    )
    return result, heldout_errors(world, result, held_scene, held_actual)


def _seed_value(seed: int | np.random.SeedSequence) -> Any:
    if isinstance(seed, np.random.SeedSequence):
        return {"entropy": int(seed.entropy), "spawn_key": [int(k) for k in seed.spawn_key]}
    return int(seed)


def _base_report(world: World, seed: int | np.random.SeedSequence, config: RunConfig, command: str) -> dict[str, Any]:
    return {
        "command": command,
        "env": world.name,
        "seed": _seed_value(seed),
        "version": __version__,
        "world": world.describe(),
        "config": config.to_dict(),
    }


def run(
    world: World,
    seed: int | np.random.SeedSequence,
    config: RunConfig,
    progress: Progress | None = None,
    checkpoint: str | Path | None = None,
) -> Outcome:
    """Actor learning, EEA, exploitation; see the module docstring.

    With ``checkpoint``, EEA saves its state there after every cycle and
    resumes from it (see :meth:`robotom.eea.Observer.run`).
    """
    gens = _generators(seed)
    if progress is not None:
        progress("actor", 0, 1)
    actor, actor_record = learn_actor(world, gens["actor"], config.actor)
    if progress is not None:
        progress("actor", 1, 1)
    result, held = _observer_phase(world, actor, config, gens, progress, checkpoint)
    if progress is not None:
        progress("exploitation", 0, 1)
    ex = exploit(world, lambda s: observe_actor(world, actor, s), result.ensemble, result.layers, config.exploit)
    if progress is not None:
        progress("exploitation", 1, 1)
    report = _base_report(world, seed, config, "run")
    report["errors"] = ex.summary()
    report["heldout"] = held
    report["actor"] = actor_record
    report["history"] = result.history
    return Outcome(report, result, actor, ex)


def observe(
    world: World,
    actor: Actor,
    seed: int | np.random.SeedSequence,
    config: RunConfig,
    progress: Progress | None = None,
    checkpoint: str | Path | None = None,
) -> Outcome:
    """EEA against a given actor, with held-out prediction errors."""
    gens = _generators(seed)
    result, held = _observer_phase(world, actor, config, gens, progress, checkpoint)
    report = _base_report(world, seed, config, "observe")
    report["actor"] = {"spec": getattr(actor, "name", "controller")}
    report["heldout"] = held
    report["history"] = result.history
    return Outcome(report, result)


def write_outcome(out: str | Path, outcome: Outcome, world: World) -> None:
    """Save models, actor, report (each file atomically; ``report.json`` last)."""
    out = Path(out)
    models = outcome.eea.controllers(world.name)
    for i, m in enumerate(models):
        m.save(out / "models" / f"model_{i}.json")
    models[0].save(out / "models" / "best.json")
    if outcome.actor is not None:
        outcome.actor.save(out / "actor.json")
    atomic_write_json(out / "report.json", outcome.report)
