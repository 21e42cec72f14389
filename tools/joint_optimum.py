"""Objective or search: does the camera observer's fit hold the actor when it starts at the actor?

``tools/exact_warm.py`` asks whether a failed run lacks a reconstruction
(the actor's exact poses in its warm fits). This asks the question beneath
it: on the bank a run of ``robotom run`` saw (positions only, the world's
default observer, the quick scale unless ``--scale`` says otherwise), is
the actor itself where the fits end when they start there? For each seed,
each column's model is scored as the run
scores its best model (held-out error against the noiseless actor, in % of
the path's extent, and over the approach; the search gap on the bank):

* ``run``: the run's best model;
* ``joint fit from the actor``: the joint fit of weights and poses
  (:func:`robotom.eiv.eiv_fit`, every stage of :data:`robotom.eiv.STAGES`),
  started from the actor's own weights and exact poses (evaluation only:
  no observer has them);
* ``last stages from the actor``: the same with the last two stages only,
  as a warm model that carries its poses takes them;
* ``output error from the actor``: :data:`POLISH_ITERATIONS`
  Levenberg-Marquardt iterations on the free-running positions against the
  track over the whole path (``oe``'s objective), from the actor's weights;
* ``output error from the joint fit``: the same from the first joint fit's
  weights (does the output error lead back to the actor?).

A fit that leaves the actor when started at it has its optimum elsewhere:
no reconstruction and no search makes that fit find the actor. The
README ("On actors it was not chosen on") quotes this script's output::

    python tools/joint_optimum.py --env car --seeds 30,37 --noise 0.5

The same arguments give the same numbers on one machine; the run's own
search is not the same on another (README, "The same commands on another
machine").
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from heading_flips import parse_args  # noqa: E402  (the tools' own arguments: --env, --seeds, --noise, --scale)

from robotom import eiv  # noqa: E402
from robotom.actors import observe_actor  # noqa: E402
from robotom.config import configure, observing, scale_config, strategy_for  # noqa: E402
from robotom.errors import RobotomError  # noqa: E402
from robotom.lm import lm_iterate  # noqa: E402
from robotom.pipeline import fit_errors, generators, heldout_errors, heldout_phase, knowing_its_tracker, run  # noqa: E402
from robotom.strategies import Bank, Problem  # noqa: E402
from robotom.strategies.oe import output_jacobian_fn, output_residual_fn  # noqa: E402
from robotom.worlds import make_world  # noqa: E402

#: Levenberg-Marquardt iterations of the output-error fits
POLISH_ITERATIONS = 60
ROWS = ("run", "joint fit from the actor", "last stages from the actor", "output error from the actor",
        "output error from the joint fit")


def measure(env: str, seed: int, noise: float, scale: str = "quick") -> dict[str, tuple[float, float, float]]:
    """Per row (module docstring): held-out error in % of the path's extent, approach error (cm)
    and search gap."""
    world = make_world(env)
    config = observing(scale_config(scale, env), position_noise=noise, positions_only=True)
    config = knowing_its_tracker(configure(config, strategy_for(None, config.observation, world)))
    outcome = run(world, seed, config)
    result, actor = outcome.eea, outcome.actor
    if actor is None or result.models.shape[1] != actor.params.size:
        raise RobotomError(f"seed {seed}: the observer's models are not of the actor's class")
    held_scene, held_actual = heldout_phase(world, actor, config, generators(seed)["heldout"])
    exact = observe_actor(world, actor, result.scene)
    bank = Bank(result.scene, result.trajectories)

    def score(w: np.ndarray) -> tuple[float, float, float]:
        one = dataclasses.replace(result, models=w[None], members=np.arange(1))
        held = heldout_errors(world, one, held_scene, held_actual, exact=False)
        gap = fit_errors(world, one, result.scene, result.trajectories, oracle=exact)["search_gap"]
        return (100.0 * held["tom_single"]["mean"] / held["path_extent"], held["approach"]["tom_single"]["mean"],
                float("nan") if gap is None else gap)

    def joint(stages: tuple[float, ...]) -> np.ndarray:
        w, _, _ = eiv.eiv_fit(world, result.layers, result.scene, actor.params[None], result.trajectories, exact, stages)
        return w[0]

    problem = Problem(world, tuple(result.layers), config.observer)
    steps = result.trajectories.shape[1] - 1

    def output_error(w: np.ndarray) -> np.ndarray:
        damping = np.array([float(config.observer.lm.init_damping)])
        got, _, _ = lm_iterate(w[None].copy(), damping, output_residual_fn(problem, bank, steps), POLISH_ITERATIONS,
                               config.observer.lm, jacobian_fn=output_jacobian_fn(problem, bank, steps))
        return got[0]

    first = joint(eiv.STAGES)
    models = {"run": result.models[0], "joint fit from the actor": first,
              "last stages from the actor": joint(eiv.STAGES[-2:]),
              "output error from the actor": output_error(actor.params),
              "output error from the joint fit": output_error(first)}
    return {name: score(np.asarray(w, dtype=np.float64)) for name, w in models.items()}


def main(argv: list[str] | None = None) -> int:
    try:
        args, seeds = parse_args(argv, __doc__.splitlines()[0], env="car", seeds="30,37")
        got: list[tuple[int, Any]] = [(s, measure(args.env, s, args.noise, args.scale)) for s in seeds]
    except RobotomError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.env}, positions only, {args.noise} cm: held-out % of the path's extent / approach cm (search gap)")
    print()
    print("| seed | " + " | ".join(ROWS) + " |")
    print("|---|" + "---|" * len(ROWS))
    for s, cells in got:
        print(f"| {s} | " + " | ".join(f"{p:.1f} / {a:.2f} ({g:.2f})" for p, a, g in (cells[r] for r in ROWS)) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
