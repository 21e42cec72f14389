"""The paper's three-wheeled car, with and without trap sensors (Section 4).

Two light sensors at the front; the controller outputs the speed and the
front-wheel steering angle. The paper speeds PhysX up with a heuristic for
the change of heading per step (Section 4):

    d_alpha = 100 x |speed| x (steering angle) x (dt)^2

**Units, chosen on purpose.** PhysX works in SI units, so we read ``speed``
in that formula in m/s. With positions in centimetres, 100 x |speed [m/s]|
is |speed [cm/s]|, so the kernel computes ``d_alpha = |v| * steer * dt**2``
with ``v`` in cm/s. A step covers ``|v| dt`` cm and turns ``|v| steer dt^2``
rad, so the turning radius is ``1 / (steer * dt)`` cm whatever the speed:
read with speed in cm/s instead, the same formula would give a radius of a
millimetre, a robot spinning on the spot. Because the radius depends on
``dt``, ``dt`` is part of the world's definition, as a fixed physics step
is in PhysX.

**Limits, chosen so that the paper's actor learning works.** Weights start
in [-0.2, 0.2], so an unevolved network barely moves, and the paper gives
the actor only 50 generations of 20. We measured (16 seeds, 36 light
directions) how often such an actor reaches the light from *every*
direction: with a wheel-like limit of 0.8-1.5 rad, 6-19 % of seeds; with
``max_steering`` = 3 rad, 40 cm/s and a light at 50 cm, 30-60 %, the best
settings found. So the heuristic's "steering angle" is
used as a turn-rate gain up to 3 (the tightest circle, at full steering,
has a radius of 1/(3 x 0.1) = 3.3 cm), and actor learning retries with a
fresh population when an actor fails the reach check
(:mod:`robotom.actor_learning`).

**Horizon.** An actor that has reached the light keeps circling it, and the
phase of those loops is the part of a path that is hardest to predict. At
60 steps (6 s) the approach is most of the path: with 100 steps, the paper's
ES identified the actor (held-out error under 10 % of the path extent) in
50 % of 10 seeds, with 60 steps in 80 % (``robotom study``, README).

Reversing (negative speed) with positive steering still turns left, since
the heuristic uses ``|speed|``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..kernels import CAR_BODY
from .base import Kinematics, SensorConfig, World, advance


@dataclass(frozen=True)
class CarWorld(World):
    """``car``: three wheels, two light sensors; outputs speed and steering."""

    name: ClassVar[str] = "car"
    output_names: ClassVar[tuple[str, ...]] = ("speed", "steering")
    kernel_body: ClassVar[int | None] = CAR_BODY
    #: on a camera's track errors in variables started from the particle smoother's poses identify
    #: both cars best (README "The particle smoother")
    noisy_strategy: ClassVar[str] = "oe-pf"

    steps: int = 60
    light_distance: float = 50.0
    light_distance_range: tuple[float, float] = (35.0, 65.0)
    trap_distance: float = 25.0
    sensors: SensorConfig = field(default_factory=lambda: SensorConfig(light_reference=30.0))
    max_speed: float = 40.0  #: cm/s at output +-1
    max_steering: float = 3.0  #: rad, "steering angle" of the heuristic at output +-1

    def move(self, poses: np.ndarray, outputs: np.ndarray) -> np.ndarray:
        v = self.max_speed * outputs[..., 0]  # cm/s
        steer = self.max_steering * outputs[..., 1]  # rad, + turns left
        # Section 4: d_alpha = 100 |speed[m/s]| steer dt^2 = |v[cm/s]| steer dt^2
        return advance(poses, v, np.abs(v) * steer * self.dt * self.dt, self.dt)

    def kinematics(self) -> Kinematics:
        # a step of |v| dt <= max_speed dt cm turns |v| steer dt^2 rad: steer dt <= max_steering dt per cm
        return Kinematics(max_step=self.max_speed * self.dt, max_turn=self.max_steering * self.dt)

    def body_params(self) -> np.ndarray:
        return np.array([self.dt, self.max_speed, self.max_steering], dtype=np.float64)


@dataclass(frozen=True)
class CarTrapWorld(CarWorld):
    """``car-trap``: the car with two more sensors that sense a trap.

    The trap sensors read the trap as the light sensors read the light, with
    a shorter reference distance (a trap is felt only nearby).
    """

    name: ClassVar[str] = "car-trap"
    trap_sensors: ClassVar[bool] = True
