"""Reconstruction or search: the camera observer with the actor's exact poses in its warm fits.

For each seed, three runs of ``robotom run`` at the quick scale on the same
actor, lights and tracking noise (positions only), which differ only in
the poses the warm models are fitted to (the race, the track and the
held-out lights are the same):

* ``default``: the world's observer for a camera's track as it is
  (``oe-pf`` in the car worlds: a joint fit, :mod:`robotom.eiv`, from the
  particle smoother's poses, :mod:`robotom.particles`);
* ``joint fit, exact poses``: the same joint fit started from the actor's
  exact poses instead of the reconstruction;
* ``one-step fit, exact poses``: ``oe-warm``'s one-step fit, to the actor's
  exact poses.

The exact poses are the evaluation's, never available to an observer: a
run that passes with them and fails without them fails for want of a
reconstruction, and one that fails with them too fails in the search. The
README ("On actors it was not chosen on") quotes this script's output::

    python tools/exact_warm.py --env car --seeds 5,30,31,37,38 --noise 0.5

Each cell is the best model's held-out error in % of the actor's path
extent (success: at most 10) and, in brackets, its search gap (the bank
fit over the actor's own); the same arguments give the same numbers.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from heading_flips import parse_args  # noqa: E402  (the tools' own arguments: --env, --seeds 0-19 or 3,4,6, --noise)

from robotom.actors import Actor, observe_actor  # noqa: E402
from robotom.config import configure, observing, scale_config, strategy_for  # noqa: E402
from robotom.errors import RobotomError  # noqa: E402
from robotom.pipeline import actor_phase, generators, knowing_its_tracker, run  # noqa: E402
from robotom.strategies import STRATEGIES, get_strategy, register_strategy  # noqa: E402
from robotom.worlds import World, make_world  # noqa: E402

VARIANTS = ("default", "joint fit, exact poses", "one-step fit, exact poses")


def exact_twin(base: str, name: str, world: World, actor: Actor) -> str:
    """Register (again) strategy ``name``: ``base`` with the warm models fitted to ``actor``'s exact
    poses under the bank's lights in ``world``; returns ``name``."""
    parent = type(get_strategy(base))

    class Exact(parent):  # type: ignore[misc, valid-type]
        def warm_track(self, bank: Any, problem: Any) -> Any:
            return observe_actor(world, actor, bank.scene)

    Exact.name = name
    register_strategy(Exact(), overwrite=name in STRATEGIES)
    return name


def measure(env: str, seed: int, noise: float, scale: str = "quick") -> dict[str, tuple[float, float]]:
    """Per variant (module docstring): the best model's held-out error in % of the path's extent,
    and its search gap."""
    world = make_world(env)
    config = observing(scale_config(scale, env), position_noise=noise, positions_only=True)
    default = strategy_for(None, config.observation, world)
    actor, _ = actor_phase(world, config, generators(seed)["actor"])
    strategies = {"default": default,
                  "joint fit, exact poses": exact_twin(default, "exact-joint", world, actor),
                  "one-step fit, exact poses": exact_twin("oe-warm", "exact-onestep", world, actor)}
    out = {}
    for label, strategy in strategies.items():
        cfg = knowing_its_tracker(configure(config, strategy))
        report = run(world, seed, cfg).report
        held = report["heldout"]
        out[label] = (100.0 * held["tom_single"]["mean"] / held["path_extent"], report["bank_fit"]["search_gap"])
    return out


def main(argv: list[str] | None = None) -> int:
    try:
        args, seeds = parse_args(argv, __doc__.splitlines()[0], env="car", seeds="0-3")
        lines = ["| seed | " + " | ".join(f"{v}: % of extent (gap)" for v in VARIANTS) + " |",
                 "|---|" + "---|" * len(VARIANTS)]
        for seed in seeds:
            got = measure(args.env, seed, args.noise, args.scale)
            lines.append(f"| {seed} | " + " | ".join(f"{got[v][0]:.1f} ({got[v][1]:.2f})" for v in VARIANTS) + " |")
    except RobotomError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
