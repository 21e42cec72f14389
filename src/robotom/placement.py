"""Light (and trap) placements: the experiments the observer can choose.

A placement is a point ``u`` in a small box that decodes to a scene:

* ``u[0]``: light angle, ``2 pi u[0]`` (wraps around);
* ``u[1]``: light distance, ``light_distance_range`` mapped from [0, 1];
* in worlds with trap sensors, ``u[2]`` and ``u[3]`` place the trap the
  same way, at 0.5 to 1.5 times ``trap_distance``: the observer must see
  how the actor reacts to traps, too.

Values outside [0, 1] for distances are clipped, so any real vector decodes
and the ES of Section 3.1 can search placements as it searches weights.
Worlds without trap sensors get their trap put far away.
"""

from __future__ import annotations

import numpy as np

from .seeding import digest, keyed_generator
from .worlds.base import Scene, World


def placement_dim(world: World) -> int:
    return 4 if world.trap_sensors else 2


def decode(world: World, u: np.ndarray) -> Scene:
    """Scenes for placements ``u`` of shape ``(C, placement_dim)``."""
    u = np.atleast_2d(np.asarray(u, dtype=np.float64))
    lo, hi = world.light_distance_range
    ang = 2 * np.pi * u[:, 0]
    r = lo + (hi - lo) * np.clip(u[:, 1], 0.0, 1.0)
    lights = r[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    if world.trap_sensors:
        tang = 2 * np.pi * u[:, 2]
        tr = world.trap_distance * (0.5 + np.clip(u[:, 3], 0.0, 1.0))
        traps = tr[:, None] * np.c_[np.cos(tang), np.sin(tang)]
    else:
        traps = None
    return Scene.make(lights, traps)


def random_placements(world: World, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` placements drawn uniformly from the box."""
    return rng.uniform(0.0, 1.0, size=(n, placement_dim(world)))


def scene_generator(base: list[int], scene: Scene, i: int) -> np.random.Generator:
    """A generator for scene ``i`` alone: seeded by ``base`` (a run's draw) and the scene's
    light, trap and start, so the same scene gets the same numbers however it was reached
    (a run resumed from a checkpoint sees the same noise as one that was not stopped)."""
    return keyed_generator(base, digest(scene.lights[i], scene.traps[i], scene.starts[i]))


def ring_scene(world: World, light_angles: np.ndarray, trap_angles: np.ndarray | None = None) -> Scene:
    """Lights at ``light_distance`` (and traps at ``trap_distance``) at the given angles."""
    la = np.asarray(light_angles, dtype=np.float64)
    lights = world.light_distance * np.c_[np.cos(la), np.sin(la)]
    traps = None
    if trap_angles is not None:
        ta = np.broadcast_to(np.asarray(trap_angles, dtype=np.float64), la.shape)
        traps = world.trap_distance * np.c_[np.cos(ta), np.sin(ta)]
    return Scene.make(lights, traps)
