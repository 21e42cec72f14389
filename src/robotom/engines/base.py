"""The interface between robotom and a physics engine the actor lives in.

An engine backend simulates ``B`` robots of one world side by side. robotom
does everything else: it computes the sensors from the poses the engine
reports (the light and trap are robotom's, not the engine's), runs the
controller, and hands the engine the motor outputs. A backend is a class
with this constructor and three methods (:class:`Bodies`):

* ``Bodies(world, starts, seed, noise)``: ``world`` is the fast world whose
  body the engine builds (its ``dt``, limits and sizes, for instance
  :class:`robotom.worlds.car.CarWorld`'s ``max_speed``); ``starts`` ``(B, 3)``
  the robots' initial poses ``(x, y, heading)`` in cm and rad; ``seed``
  ``(B,)`` unsigned 64-bit integers, one per robot, for whatever the engine
  draws at random; ``noise`` whether the engine's own noise is on (a
  deterministic engine ignores both);
* ``poses()``: ``(B, 3)`` float64, every robot's pose now (cm, rad; heading
  in any branch, robotom unwraps nothing);
* ``step(outputs)``: ``outputs`` ``(B, n_outputs)`` in [-1, 1] (robotom
  clips), held for one control step of ``world.dt`` seconds;
* ``close()``: frees the engine's objects.

A backend must be deterministic: the same ``(world, starts, seed, noise)``
and the same outputs give the same poses, bit for bit, in any process. A
robot's path must not depend on which other robots share the batch (each
lives in its own engine world, or far enough from the others, at a
position that does not depend on its place in the batch).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..worlds.base import World


class Bodies(Protocol):
    """``B`` robots of one world in an engine (see the module docstring)."""

    def __init__(self, world: World, starts: np.ndarray, seed: int, noise: bool) -> None: ...

    def poses(self) -> np.ndarray: ...

    def step(self, outputs: np.ndarray) -> None: ...

    def close(self) -> None: ...
