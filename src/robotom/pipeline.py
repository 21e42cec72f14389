"""The theory-of-mind pipeline, end to end (Section 3, steps 1-4).

:func:`run` learns an actor, lets the observer model it with EEA, and then
uses the models to lure the actor into traps; :func:`observe` runs only the
observer against an actor a user supplies. Both take one integer seed and
derive every generator from it with ``SeedSequence.spawn``
(:func:`generators`), so the same seed gives the same numbers, and return
an :class:`Outcome` that :func:`write_outcome` saves through
:mod:`robotom.runfolder` (every file atomically, ``report.json`` last).

Both are chains of the public phase functions, which ``robotom study`` and
``robotom reproduce`` chain too: :func:`actor_phase` (step 1),
:func:`heldout_phase` (the lights no model ever sees),
:func:`observer_phase` (steps 2-3, EEA with its hooks) and
:func:`exploit_phase` (step 4).

``report.json`` (documented in the README) holds:

* ``errors``: ``straight_line``, ``tom_single``, ``tom_ensemble`` and the
  baselines ``oracle`` and ``model_free`` (:mod:`robotom.exploitation`), each
  with ``mean`` and ``per_trap`` (cm), for ``run``; ``exploitation``: the
  number of candidate lights and each one's ``oracle_gap`` (its mean error
  over the oracle's);
* ``heldout``: the same three with ``mean`` and ``per_light``: mean
  distance (cm) between predicted and actual paths on lights the observer
  never used, and ``path_extent`` (cm), the mean over those lights of the
  actor's farthest distance from its start; ``approach``, the same three
  errors over the actor's approach to the light only (until it first comes
  within ``radius_cm`` of it, :func:`robotom.prediction.approach_error`);
* ``bank_fit``: how well the best model, the ensemble, the straight line and
  the actor itself reproduce the bank the observer saw (mean distance, cm,
  to every reported position), and the best model's ``search_gap`` over the
  actor's (:func:`fit_errors`): a poor search and an uninformative bank
  look the same in the held-out error, and this tells them apart;
* ``model_selection``, with ``--model auto`` only: each candidate class's
  ``bank_distance`` (cm, the best model's mean distance to every reported
  position) and the class ``chosen`` (:mod:`robotom.selection`);
* ``env``, ``seed``, ``config``, ``world``, ``version`` and the observer's
  per-cycle ``history``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from . import __version__
from .actor_learning import learn_actor
from .actors import Actor, identity, observe_actor
from .config import RunConfig
from .controller import Controller
from .checkpoint import Checkpoint
from .errors import RobotomError
from .eea import EEAResult, HeldoutHook, Hook, Observer, ProgressHook
from .embodiment import actor_world, noisy_runner
from .exploitation import ExploitResult, exploit, oracle_gap
from . import runfolder
from .observation import observe_track
from .placement import decode, random_placements, scene_generator
from .prediction import APPROACH_RADIUS, approach_error, ensemble_mean, ensemble_spread, mean_step_length, noise_floor, prediction_error, straight_line, track_distance
from .rollout import rollout
from .worlds.base import Scene, World
from .progress import Progress
from .provenance import code_digest

@dataclass(frozen=True)
class Outcome:
    report: dict[str, Any]
    eea: EEAResult
    actor: Controller | None = None
    exploitation: ExploitResult | None = None


#: the generators one seed becomes, in the order they are spawned (a
#: SeedSequence's i-th child does not depend on how many follow, so adding
#: one at the end leaves the others' numbers as they were)
GENERATORS = ("actor", "observer", "heldout", "observation", "motors", "selection")


def generators(seed: int | np.random.SeedSequence) -> dict[str, np.random.Generator]:
    """One generator per phase (:data:`GENERATORS`), children of ``seed``'s ``SeedSequence``."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    children = ss.spawn(len(GENERATORS))
    return {n: np.random.default_rng(c) for n, c in zip(GENERATORS, children)}


def heldout_errors(
    world: World, result: EEAResult, scene: Scene, actual: np.ndarray, exact: bool = True
) -> dict[str, Any]:
    """Prediction errors on held-out lights: best model, ensemble, straight line.

    The straight line's speed is the bank's mean step length; when the
    observer's track is noisy (``exact`` False) it is measured over a tenth
    of the path, so that noise does not make the baseline overshoot.
    """
    pred = rollout(world, result.ensemble, result.layers, scene)
    window = 1 if exact else max(1, world.steps // 10)
    sle = straight_line(scene, world.steps, mean_step_length(result.trajectories, window))
    paths = {"straight_line": sle, "tom_single": pred[0], "tom_ensemble": ensemble_mean(pred)}
    per = {k: prediction_error(p, actual) for k, p in paths.items()}
    out: dict[str, Any] = {k: {"mean": float(v.mean()), "per_light": [float(x) for x in v]} for k, v in per.items()}
    near = {k: approach_error(p, actual, scene.lights) for k, p in paths.items()}
    out["approach"] = {
        "radius_cm": APPROACH_RADIUS,
        **{k: {"mean": float(v.mean()), "per_light": [float(x) for x in v]} for k, v in near.items()},
    }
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


#: predictability: the relative change of the actor's weights, and the gap (cm) that counts as apart
PREDICTABILITY_EPS = 1e-9
PREDICTABILITY_GAP = 1.0
#: predictability: the relative changes of the actor's weights whose held-out error is reported
NEAR_EPS = (1e-6, 1e-4, 1e-2)


def predictability(
    world: World, actor: Actor, scene: Scene, eps: float = PREDICTABILITY_EPS, gap: float = PREDICTABILITY_GAP
) -> dict[str, Any] | None:
    """How far ahead a network actor can be predicted at all, from its own weights.

    Some actors are chaotic: a change far below any model's accuracy moves
    their paths by centimetres. For each light of ``scene`` this is the time
    (s) until the actor's path and that of the same actor with every weight
    changed by a relative ``eps`` (four fixed random sign patterns; the
    first to part counts) are ``gap`` cm apart, or None if they never are
    within the path. A model can be asked to match the actor only for about
    that long. None for an actor that is not a network (no weights to change).

    A path can part from the actor's and come back, and a slightly wrong
    model errs over the whole path, not from one moment: ``near`` gives,
    for every relative change in :data:`NEAR_EPS`, the held-out error (cm;
    ``heldout``, the mean distance over the path as a model's held-out
    error, and ``approach``, over the actor's approach to the light) of the
    actor with every weight changed so, the median over the four sign
    patterns. That is the error of a model that is the actor but for that
    change: a model whose held-out error is far above the ``near`` error of
    a small change is a poor model; an actor whose ``near`` error at 1e-4
    is already centimetres asks for weights more exact than any search
    from a camera's track can be expected to give (README, "Search or
    information").
    """
    if not isinstance(actor, Controller):
        return None
    signs = np.random.default_rng(20240521).choice([-1.0, 1.0], size=(4, actor.params.size))  # fixed, not the run's
    base = rollout(world, actor.params[None], actor.layers, scene)[0]
    near = []
    for e in NEAR_EPS:
        moved = rollout(world, actor.params[None] * (1.0 + e * signs), actor.layers, scene)
        with np.errstate(invalid="ignore"):  # a blow-up is NaN, and NaN counts as the largest error
            held = np.nan_to_num(prediction_error(moved, base).mean(axis=-1), nan=np.inf)
            near_light = np.nan_to_num(approach_error(moved, base, scene.lights).mean(axis=-1), nan=np.inf)
        near.append({"eps": e, "heldout": _finite_or_none(np.median(held)),
                     "approach": _finite_or_none(np.median(near_light))})
    other = rollout(world, actor.params[None] * (1.0 + eps * signs), actor.layers, scene)
    apart = np.linalg.norm(other[..., :2] - base[None, ..., :2], axis=-1).max(axis=0)  # (K, T+1)
    per: list[float | None] = []
    for k in range(apart.shape[0]):
        hit = np.flatnonzero(~(apart[k] < gap))  # NaN (a blow-up) counts as apart
        per.append(None if hit.size == 0 else float(hit[0] * world.dt))
    times = np.array([np.inf if v is None else v for v in per])
    median = float(np.median(times))
    return {
        "eps": eps,
        "gap_cm": gap,
        "seconds_per_light": per,
        "share_parting": float(np.isfinite(times).mean()),
        "median_seconds": median if np.isfinite(median) else None,
        "near": near,
    }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def lives_in(world: World, config: RunConfig) -> dict[str, Any]:
    """``{"world": ...}``: the world the actor lives in, where it is not the observer's."""
    if config.embodiment.engine == "fast" and not config.embodiment.body:
        return {}
    return {"world": actor_world(world, config.embodiment).describe()}


def spearman(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman rank correlation (no ties expected in continuous data)."""
    if a.size < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return None
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


# -- the phases --------------------------------------------------------------
def actor_phase(
    world: World, config: RunConfig, rng: np.random.Generator, progress: Progress | None = None
) -> tuple[Controller, dict[str, Any]]:
    """Step 1: learn the actor (and its acceptance record), in its own body (``config.embodiment``).

    An actor that lives in an engine is evolved in the fast world with its body (evolution
    runs thousands of trajectories: about 0.02 us per step there, 7 in Enki, 130 in PhysX)
    and accepted by its reach check in the engine, where it lives."""
    if progress is not None:
        progress("actor", 0, 1)
    lives = actor_world(world, config.embodiment)
    evolves = lives.fast() if hasattr(lives, "fast") else lives
    actor, record = learn_actor(evolves, rng, config.actor, check_world=lives)
    if lives is not evolves:
        record = {**record, "evolved_in": "fast", "checked_in": config.embodiment.engine}
    if progress is not None:
        progress("actor", 1, 1)
    return actor, record


def heldout_phase(world: World, actor: Actor, config: RunConfig, rng: np.random.Generator) -> tuple[Scene, np.ndarray]:
    """``config.n_heldout`` random lights and the actor's trajectories there (never shown to the
    observer), in its own body and without actuator noise: what can be predicted of it."""
    scene = decode(world, random_placements(world, config.n_heldout, rng))
    return scene, observe_actor(actor_world(world, config.embodiment, exact=True), actor, scene)


def actor_runner(
    world: World, actor: Actor, config: RunConfig, rng: np.random.Generator | None = None
) -> Callable[[Scene], np.ndarray]:
    """The actor as it lives (``config.embodiment``): its own body, its actuator noise (drawn
    from ``rng``, per scene: :func:`robotom.embodiment.noisy_runner`). Scene -> exact poses."""
    body = actor_world(world, config.embodiment)
    sigma = config.embodiment.actuator_noise
    if sigma == 0:
        return lambda s: observe_actor(body, actor, s)
    if rng is None:
        raise RobotomError("actuator noise needs a generator")
    return noisy_runner(body, actor, sigma, rng)


def observer_phase(
    world: World,
    actor: Actor,
    config: RunConfig,
    rng: np.random.Generator,
    heldout: tuple[Scene, np.ndarray],
    progress: Progress | None = None,
    checkpoint: str | Path | None = None,
    hooks: Sequence[Hook] = (),
    tracker_rng: np.random.Generator | None = None,
    motor_rng: np.random.Generator | None = None,
    selection_rng: np.random.Generator | None = None,
) -> tuple[EEAResult, dict[str, Any]]:
    """Steps 2-3: EEA against ``actor``, then its held-out errors (:func:`heldout_errors`).

    With ``config.observer.select_models`` (``--model auto``) the models are
    those of the class that follows the final bank most closely
    (:func:`robotom.selection.select_class`, its fits drawn from
    ``selection_rng``), and the result's ``selection`` says how it was chosen.

    The actor runs as it lives (:func:`actor_runner`, actuator noise from
    ``motor_rng``); the observer sees it through ``config.observation``
    (:func:`tracker`, noise from ``tracker_rng``); held-out errors are
    always against the actor's exact poses.

    The loop's hooks: held-out error per cycle, then the checkpoint (if
    ``checkpoint``), then progress, then any ``hooks`` given.
    """
    config = knowing_its_tracker(config)  # first: the checkpoint's context says what the observer assumes
    refits_checked(config, world)
    chain: list[Hook] = [HeldoutHook(*heldout)]
    if checkpoint is not None:
        # how and where the actor lives, which actor it is, and the code that runs it (a checkpoint
        # of another actor, or one left by other code, an upgrade or an edit, is refused)
        chain.append(Checkpoint(checkpoint, context={**config.to_dict(), "actor": identity(actor), "code": code_digest()}))
    if progress is not None:
        chain.append(ProgressHook(progress))
    chain.extend(hooks)
    see = tracker(world, config, tracker_rng)
    act = actor_runner(world, actor, config, motor_rng)
    result = Observer(world, config.observer).run(lambda s: see(s, act(s)), rng, chain)
    result = choose_class(world, config, result, selection_rng, progress)
    return result, heldout_errors(world, result, *heldout, exact=config.observation.exact)


def refits_checked(config: RunConfig, world: World | None = None) -> None:
    """A one-line error, before any work, where ``refit_until`` needs a tracker's noise the observer
    does not know (:func:`robotom.selection.known_noise`), and, given the ``world``, where
    ``redraw_particles`` asks for draws of particles the observer's strategy does not make there
    (:meth:`robotom.strategies.base.Strategy.draws_particles`): a redraw that would change
    nothing, and a report that would say it was done."""
    obs = config.observer
    if obs.refit_until is not None:
        from .selection import known_noise

        known_noise(obs)
    if world is not None and obs.redraw_particles and not obs.search.draws_particles(world, obs):
        what = "redraw_particles (--redraw-particles)"
        if obs.track_noise is None and obs.search.draws_particles(world, dataclasses.replace(obs, track_noise=1.0)):
            raise RobotomError(f"{what}: {obs.strategy}'s particles need the tracker's noise "
                               "(--position-noise; robotom fit: --track-noise)")
        raise RobotomError(f"{what}: {obs.strategy} reconstructs no poses by particles for {world.name}'s {obs.model} "
                           "models, so there is nothing to redraw (oe-pf does, for the car bodies)")


def knowing_its_tracker(config: RunConfig) -> RunConfig:
    """``config`` whose observer assumes the tracking noise the run simulates
    (``observer.track_noise``, where not set and the observation has position noise): a
    tracker's accuracy is known to whoever uses it, as a Kalman filter's measurement noise is."""
    noise = config.observation.position_noise
    if config.observer.track_noise is not None or not noise > 0:
        return config
    return dataclasses.replace(config, observer=dataclasses.replace(config.observer, track_noise=float(noise)))


def choose_class(
    world: World, config: RunConfig, result: EEAResult, rng: np.random.Generator | None, progress: Progress | None = None
) -> EEAResult:
    """:func:`robotom.selection.select_class` where ``config.observer.select_models`` or ``refits``
    ask for it (``--model auto``, ``--refits N``); else ``result``."""
    if not (config.observer.select_models or config.observer.refits or config.observer.select_clipped):
        return result
    if rng is None:
        raise RobotomError("choosing the model class needs a generator")
    from .selection import select_class

    return select_class(world, config.observer, result, rng, progress)


def tracker(world: World, config: RunConfig, rng: np.random.Generator | None) -> Callable[[Scene, np.ndarray], np.ndarray]:
    """What the observer sees of exact poses under a scene: ``config.observation``'s track.

    Each trajectory's noise comes from its own generator, seeded by one
    draw from ``rng`` and the trajectory's scene (light, trap, start), so a
    run resumed from a checkpoint sees the same noise as one that was not
    stopped. The frame interval is checked here, before any work.
    """
    obs = config.observation
    obs.stride(world.dt, world.steps)
    if obs.exact:
        return lambda scene, poses: poses
    if rng is None:
        raise RobotomError("a noisy observation needs a generator")
    base = [int(x) for x in rng.integers(0, 2**63, size=2)]

    def see(scene: Scene, poses: np.ndarray) -> np.ndarray:
        out = np.empty_like(poses)
        for i in range(len(scene)):
            out[i] = observe_track(poses[i : i + 1], obs, world.dt, scene_generator(base, scene, i))[0]
        return out

    return see


def exploit_phase(
    world: World,
    actor: Actor,
    result: EEAResult,
    config: RunConfig,
    progress: Progress | None = None,
    motor_rng: np.random.Generator | None = None,
) -> ExploitResult:
    """Step 4: lure the actor into traps with the ensemble (row 0 the best model), beside
    the oracle (the actor itself, in its body and without actuator noise, as the model)
    and the model-free baseline (the bank). The actor runs as it lives (:func:`actor_runner`)."""
    if progress is not None:
        progress("exploitation", 0, 1)
    body = actor_world(world, config.embodiment, exact=True)
    ex = exploit(
        world, actor_runner(world, actor, config, motor_rng), result.ensemble, result.layers, config.exploit,
        oracle=lambda s: observe_actor(body, actor, s), bank=(result.scene, result.trajectories),
    )
    if progress is not None:
        progress("exploitation", 1, 1)
    return ex


def exploitation_report(ex: ExploitResult, config: RunConfig) -> dict[str, Any]:
    """How exploitation was judged: the candidate lights, and each strategy's error over the oracle's."""
    return {"light_candidates": config.exploit.n_candidates, "oracle_gap": oracle_gap(ex.errors)}


def _seed_value(seed: int | np.random.SeedSequence) -> Any:
    if isinstance(seed, np.random.SeedSequence):
        return {"entropy": int(seed.entropy), "spawn_key": [int(k) for k in seed.spawn_key]}
    return int(seed)


def base_report(world: World, seed: int | np.random.SeedSequence, config: RunConfig, command: str) -> dict[str, Any]:
    """What produced a report: command, world, seed, configuration, version, and the digest of the
    code that ran (:func:`robotom.provenance.code_digest`)."""
    return {
        "command": command,
        "env": world.name,
        "seed": _seed_value(seed),
        "version": __version__,
        "code": code_digest(),
        "world": world.describe(),
        "config": config.to_dict(),
    }


# -- end to end ----------------------------------------------------------------
def run(
    world: World,
    seed: int | np.random.SeedSequence,
    config: RunConfig,
    progress: Progress | None = None,
    checkpoint: str | Path | None = None,
) -> Outcome:
    """Actor learning, EEA, exploitation; see the module docstring.

    With ``checkpoint``, EEA saves its state there after every cycle and
    resumes from it (:class:`robotom.checkpoint.Checkpoint`).
    """
    config = knowing_its_tracker(config)  # the report says what the observer assumed
    refits_checked(config, world)
    gens = generators(seed)
    actor, actor_record = actor_phase(world, config, gens["actor"], progress)
    held = heldout_phase(world, actor, config, gens["heldout"])
    result, held_errors = observer_phase(
        world, actor, config, gens["observer"], held, progress, checkpoint,
        tracker_rng=gens["observation"], motor_rng=gens["motors"], selection_rng=gens["selection"],
    )
    ex = exploit_phase(world, actor, result, config, progress, motor_rng=gens["motors"])
    report = base_report(world, seed, config, "run")
    report["errors"] = ex.summary()
    report["exploitation"] = exploitation_report(ex, config)
    report["heldout"] = held_errors
    if result.selection is not None:
        report["model_selection"] = result.selection
    report["bank_fit"] = bank_fit(world, actor, result, config)
    report["actor"] = {**actor_record, "predictability": predictability(actor_world(world, config.embodiment, exact=True), actor, held[0]),
                       **lives_in(world, config)}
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
    config = knowing_its_tracker(config)  # the report says what the observer assumed
    refits_checked(config, world)
    gens = generators(seed)
    held = heldout_phase(world, actor, config, gens["heldout"])
    result, held_errors = observer_phase(
        world, actor, config, gens["observer"], held, progress, checkpoint,
        tracker_rng=gens["observation"], motor_rng=gens["motors"], selection_rng=gens["selection"],
    )
    report = base_report(world, seed, config, "observe")
    report["actor"] = {"spec": getattr(actor, "name", "controller"), "predictability": predictability(actor_world(world, config.embodiment, exact=True), actor, held[0]),
                       **lives_in(world, config)}
    report["heldout"] = held_errors
    if result.selection is not None:
        report["model_selection"] = result.selection
    report["bank_fit"] = bank_fit(world, actor, result, config)
    report["history"] = result.history
    return Outcome(report, result)


def fit_errors(
    world: World, result: EEAResult, scene: Scene, tracks: np.ndarray, oracle: np.ndarray | None = None,
    noise: float | None = None,
) -> dict[str, Any]:
    """How well the models reproduce the tracks: per trajectory, the mean distance (cm) between
    the free-running prediction and every reported position after the start.

    With ``oracle``, the actor's own paths ``(K, T + 1, 3)`` under ``scene`` (evaluation only:
    no observer has them), the same for the actor itself, and ``search_gap``, the best model's
    mean over the actor's (None where the actor's is 0, on exact poses). The actor's own
    distance is the floor the tracker's noise sets (about 1.25 times its standard deviation);
    a model far above it fits the track worse than the data allow: its search did not reach
    the actor's basin, or, for an actor outside the observer's model class (a hand-written
    vehicle), the class cannot follow it that closely; a model near it with a large held-out
    error is one the bank does not tell apart from the actor (README, "Search or
    information").

    With ``noise``, the tracker's noise (cm on x and y) as the observer knows it, ``noise_floor``
    is the distance the actor itself would have on average (:func:`robotom.prediction.noise_floor`)
    and ``over_noise_floor`` the best model's over it: the search gap as far as it can be told
    without the actor (recorded tracks, ``robotom fit --track-noise``)."""
    pred = rollout(world, result.ensemble, result.layers, scene)
    sle = straight_line(scene, world.steps, mean_step_length(tracks, max(1, world.steps // 10)))
    out: dict[str, Any] = {}
    paths = [("straight_line", sle), ("tom_single", pred[0]), ("tom_ensemble", ensemble_mean(pred))]
    if oracle is not None:
        paths.append(("oracle", oracle))
    for name, p in paths:
        per = track_distance(p, tracks)
        out[name] = {"mean": float(per.mean()), "per_trajectory": [float(v) for v in per]}
    if oracle is not None:
        floor = out["oracle"]["mean"]
        out["search_gap"] = out["tom_single"]["mean"] / floor if floor > 0 else None
    if noise is not None:
        out["noise_floor"] = noise_floor(noise)
        out["over_noise_floor"] = _finite_or_none(out["tom_single"]["mean"] / out["noise_floor"])
    return out


def bank_fit(world: World, actor: Actor, result: EEAResult, config: RunConfig) -> dict[str, Any]:
    """:func:`fit_errors` on the bank the observer saw, beside the actor itself (in its own
    body, without actuator noise, as exploitation's oracle): ``report.json``'s ``bank_fit``."""
    body = actor_world(world, config.embodiment, exact=True)
    return fit_errors(world, result, result.scene, result.trajectories, oracle=observe_actor(body, actor, result.scene),
                      noise=config.observer.track_noise)


def fit(
    world: World,
    recorded: Any,
    seed: int | np.random.SeedSequence,
    config: RunConfig,
    progress: Progress | None = None,
    source: str | None = None,
) -> Outcome:
    """Models fitted to tracks recorded elsewhere (:class:`robotom.tracks.Tracks`; ``robotom fit``).

    Estimation only (:class:`robotom.eea.Replay`): the bank grows by one
    recorded trajectory per cycle, in the file's order, with the budget
    and schedule of EEA's estimation (at least its number of phases, for a
    file of fewer trajectories). ``world`` is taken with the tracks'
    length. The report gives each model's error on the tracks themselves
    (:func:`fit_errors`): there is no actor to hold lights out from.
    """
    import dataclasses

    from .eea import Replay

    refits_checked(config, world)
    world = dataclasses.replace(world, steps=recorded.steps)
    gens = generators(seed)
    hooks: list[Hook] = [ProgressHook(progress)] if progress is not None else []
    result = Replay(world, config.observer, recorded.scene, recorded.tracks).fit(gens["observer"], hooks)
    result = choose_class(world, config, result, gens["selection"], progress)
    report = base_report(world, seed, config, "fit")
    report["tracks"] = {
        "file": source,
        "trajectories": len(recorded.scene),
        "labels": list(recorded.labels),
        "frames": recorded.frames,
        "frames_in_file": recorded.given,
        "frames_unused": recorded.unused,
        "steps": recorded.steps,
        "headings": recorded.headings,
        "headings_used": recorded.headings and config.observer.search.fits_headings(config.observer),
    }
    report["fit"] = fit_errors(world, result, recorded.scene, recorded.tracks, noise=config.observer.track_noise)
    if result.selection is not None:
        report["model_selection"] = result.selection
    report["history"] = result.history
    return Outcome(report, result)


def write_outcome(out: str | Path, outcome: Outcome, world: World) -> None:
    """Save models, actor and report as a run folder (:func:`robotom.runfolder.write_run`)."""
    runfolder.write_run(out, outcome.report, outcome.eea.controllers(world.name), outcome.actor)
