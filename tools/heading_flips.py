"""How often a reconstruction of a camera's track heads the wrong way: smoothed track against particles.

For each seed, the actor a run with that seed learns (``robotom study``'s
actors), driven under the run's held-out lights, seen positions-only with
Gaussian tracking noise; the headings of two reconstructions of that track
are compared with the actor's own at every step:

* ``smoothed``: the track smoothed over five frames, headings from its steps,
  kept continuous from the start (``oe-steps``' and ``oe-eiv``'s warm track,
  :func:`robotom.smoothing.step_headings`);
* ``particles``: the particle smoother over the car's kinematics under the
  known noise (``oe-pf``'s, :func:`robotom.particles.particle_track`).

A step "flips" where the heading is more than pi/2 off. The README's
"The particle smoother" quotes this script's output::

    python tools/heading_flips.py --env car-trap --seeds 0-19 --noise 0.5

The output is a Markdown table, one row per seed, and the median; the same
arguments give the same numbers.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from robotom.config import scale_config
from robotom.errors import RobotomError
from robotom.observation import ObservationConfig, observe_track
from robotom.particles import particle_track
from robotom.pipeline import actor_phase, generators, heldout_phase
from robotom.smoothing import STEP_HALF_WINDOW, smooth_track, step_headings
from robotom.worlds import make_world


def flip_share(poses: np.ndarray, truth: np.ndarray) -> float:
    """The share of steps after the start whose heading is more than pi/2 off the truth's."""
    off = np.abs(np.angle(np.exp(1j * (poses[:, 1:, 2] - truth[:, 1:, 2]))))
    return float((off > np.pi / 2).mean())


def measure(env: str, seed: int, noise: float, scale: str = "quick") -> dict[str, float]:
    """The flip shares of the two reconstructions for the actor of ``seed`` (module docstring)."""
    world = make_world(env)
    kin = world.kinematics()
    if kin is None:
        raise RobotomError(f"{env}: its body turns on the spot; the particle smoother serves the cars only")
    config = scale_config(scale, env)
    gens = generators(seed)
    actor, _ = actor_phase(world, config, gens["actor"])
    scene, truth = heldout_phase(world, actor, config, gens["heldout"])
    track = observe_track(truth, ObservationConfig(position_noise=noise, positions_only=True), world.dt, gens["observation"])
    smoothed = step_headings(smooth_track(track, STEP_HALF_WINDOW), scene.starts[:, 2])
    particles = particle_track(track, scene.starts, kin, noise)
    return {"smoothed": flip_share(smoothed, truth), "particles": flip_share(particles, truth)}


def seed_list(text: str) -> list[int]:
    """``"0-19"`` or ``"3,4,6"`` (or both, comma-separated) as a list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, dash, hi = part.partition("-")
            block = range(int(lo), int(hi) + 1) if dash else [int(lo)]
            if not block:  # "5-2": a block of no seeds
                raise ValueError(part)
            seeds.extend(block)
    except ValueError:
        raise RobotomError(f"--seeds: expected seeds like 0-19 or 3,4,6 (got {text!r})") from None
    return seeds


def parse_args(argv: list[str] | None, description: str, env: str = "car-trap",
               seeds: str = "0-19") -> tuple[argparse.Namespace, list[int]]:
    """The tools' arguments (``--env``, a car world; ``--seeds``; ``--noise``, positive, cm;
    ``--scale``) and the seeds as a list; a bad value is a :class:`RobotomError`."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--env", default=env, choices=["car", "car-trap"])
    parser.add_argument("--seeds", default=seeds)
    parser.add_argument("--noise", type=float, default=0.5, help="tracking noise, cm on x and y")
    parser.add_argument("--scale", default="quick")
    args = parser.parse_args(argv)
    if not args.noise > 0:
        raise RobotomError(f"--noise must be a positive number of cm (got {args.noise})")
    return args, seed_list(args.seeds)


def main(argv: list[str] | None = None) -> int:
    try:
        args, seeds = parse_args(argv, __doc__.splitlines()[0])
        rows = [(s, measure(args.env, s, args.noise, args.scale)) for s in seeds]
    except RobotomError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.env}, positions only, {args.noise} cm: steps heading more than pi/2 off")
    print()
    print("| seed | smoothed track (oe-eiv) | particles (oe-pf) |")
    print("|---|---|---|")
    for s, r in rows:
        print(f"| {s} | {100 * r['smoothed']:.0f} % | {100 * r['particles']:.0f} % |")
    med = {k: 100 * float(np.median([r[k] for _, r in rows])) for k in ("smoothed", "particles")}
    print(f"| median | {med['smoothed']:.0f} % | {med['particles']:.0f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
