"""Benchmark: the Numba rollout kernel against the NumPy reference, same run.

    .venv/bin/python benchmarks/bench_rollout.py [--candidates 100] [--scenes 12]

Prints the time per batch of each and their ratio (reference / kernel)
for every world, on the observer's typical batch (5 islands x 20 models on
a bank of 12 scenes): free-running rollouts, and the one-step residuals
that the "lm" strategy fits. Timings are medians of repeats after a warm-up.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robotom.controller import layer_sizes, n_params
from robotom.placement import decode, random_placements
from robotom.rollout import onestep_residuals, onestep_residuals_reference, rollout, rollout_reference
from robotom.worlds import WORLDS, make_world


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=100)
    ap.add_argument("--scenes", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'world':<10} {'what':<9} {'kernel ms':>10} {'reference ms':>13} {'ratio':>7}")
    for name in sorted(WORLDS):
        world = make_world(name)
        layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
        params = rng.normal(0, 2, (args.candidates, n_params(layers)))
        scene = decode(world, random_placements(world, args.scenes, rng))
        rollout(world, params, layers, scene)  # compile / warm up
        fast = median_time(lambda: rollout(world, params, layers, scene), args.repeats)
        slow = median_time(lambda: rollout_reference(world, params, layers, scene), max(1, args.repeats // 2))
        print(f"{name:<10} {'rollout':<9} {fast * 1e3:10.2f} {slow * 1e3:13.1f} {slow / fast:7.1f}")
        traj = rollout(world, params[:1], layers, scene)[0]
        onestep_residuals(world, params, layers, scene, traj)  # compile / warm up
        fast = median_time(lambda: onestep_residuals(world, params, layers, scene, traj), args.repeats)
        slow = median_time(
            lambda: onestep_residuals_reference(world, params, layers, scene, traj), max(1, args.repeats // 2)
        )
        print(f"{name:<10} {'one-step':<9} {fast * 1e3:10.2f} {slow * 1e3:13.1f} {slow / fast:7.1f}")


if __name__ == "__main__":
    main()
