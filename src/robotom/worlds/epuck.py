"""The differential-drive e-puck, as Enki models it.

Axle 5.1 cm, top wheel speed 12.8 cm/s, body radius 3.7 cm. The controller
outputs the left and right wheel speeds in [-1, 1] of the top speed; the
body moves by the unicycle model integrated with explicit Euler steps:

    v = (v_l + v_r) / 2,  omega = (v_r - v_l) / axle
    x' = x + v dt cos(h),  y' = y + v dt sin(h),  h' = h + omega dt
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..kernels import EPUCK_BODY
from .base import SensorConfig, World, advance


@dataclass(frozen=True)
class EpuckWorld(World):
    """``epuck``: differential drive, two light sensors; outputs wheel speeds."""

    name: ClassVar[str] = "epuck"
    output_names: ClassVar[tuple[str, ...]] = ("left_wheel", "right_wheel")
    kernel_body: ClassVar[int | None] = EPUCK_BODY

    steps: int = 150
    body_radius: float = 3.7  #: cm (Enki's e-puck)
    light_distance: float = 40.0
    light_distance_range: tuple[float, float] = (25.0, 55.0)
    trap_distance: float = 20.0
    trap_radius: float = 3.7
    sensors: SensorConfig = field(
        default_factory=lambda: SensorConfig(light_reference=35.0, trap_reference=10.0)
    )
    axle: float = 5.1  #: cm between the wheels (Enki's e-puck)
    max_wheel_speed: float = 12.8  #: cm/s at output +-1 (Enki's e-puck)

    def move(self, poses: np.ndarray, outputs: np.ndarray) -> np.ndarray:
        vl = self.max_wheel_speed * outputs[..., 0]
        vr = self.max_wheel_speed * outputs[..., 1]
        v = 0.5 * (vl + vr)
        omega = (vr - vl) / self.axle
        return advance(poses, v, omega * self.dt, self.dt)

    def body_params(self) -> np.ndarray:
        return np.array([self.dt, self.max_wheel_speed, self.axle], dtype=np.float64)
