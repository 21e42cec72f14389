"""The world a robot lives in: a light on a plane, a body, its sensors.

A world is split in two parts, as in brax:

* a frozen, typed config dataclass that holds every physical parameter
  (units: centimetres, seconds, radians), and
* pure functions of explicit state: :meth:`World.sense` maps poses and the
  scene (light, trap) to sensor values, :meth:`World.move` maps poses and
  motor outputs to the next poses. Both are written once for arbitrary
  leading batch dimensions in plain NumPy; they are the *reference*
  implementation.

Worlds that the Numba kernel in :mod:`robotom.kernels` knows expose a
:meth:`World.kernel_spec`; the fast batched rollout then runs the same
physics, and ``tests/test_kernels.py`` checks that the two agree. A world a
user writes needs only ``sense`` and ``move``; it then runs on the reference
path. Worlds that are driven by an outside engine (the paper's PhysX or Enki)
can override :meth:`World.observe`, the only place where an actor is run.

Conventions shared by all worlds (issue "The theory-of-mind pipeline"):

* a pose is ``(x, y, heading)``; the robot starts at the origin facing +x;
* sensor values lie in [0, 1], larger meaning brighter (or a closer trap);
  the sensor vector is ``[left light, right light, left trap, right trap]``;
* controller outputs lie in [-1, 1] and the body scales them by its limits;
  positive steering (or a faster right wheel) turns left, counter-clockwise.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import RobotomError
from ..guard import GuardedCalls, check_outputs  # noqa: F401  (check_outputs: re-exported)


@dataclass(frozen=True)
class SensorConfig:
    """Directional light (and trap) sensors on the rim of the body.

    Each sensor sits on the body's rim at ``+-angle`` from the heading and
    looks outwards along that direction. Its reading of a point source at
    distance ``d`` and at angle ``phi`` off the sensor's axis is

        s = (1 + cos phi) / 2  *  1 / (1 + (d / reference_distance)^2)

    a cardioid (full in front, zero straight behind) times an inverse-square
    fall-off that is 1/2 at ``reference_distance``. It is smooth everywhere,
    lies in [0, 1] and grows as the source gets closer or more frontal.
    """

    angle: float = np.pi / 4  #: rad, sensor offset from the heading (left is +)
    light_reference: float = 50.0  #: cm, light distance that reads 1/2 head-on
    trap_reference: float = 15.0  #: cm, trap distance that reads 1/2 head-on


@dataclass(frozen=True)
class Scene:
    """Where things are for a batch of ``K`` experiments.

    ``lights`` and ``traps`` are ``(K, 2)`` arrays of positions in cm;
    ``starts`` is ``(K, 3)`` (x, y, heading). Worlds without trap sensors
    ignore ``traps`` for sensing; the trap still marks a place the
    exploitation step measures distances to.
    """

    lights: np.ndarray
    traps: np.ndarray
    starts: np.ndarray

    @staticmethod
    def make(
        lights: Any, traps: Any | None = None, starts: Any | None = None
    ) -> "Scene":
        lights = np.atleast_2d(np.asarray(lights, dtype=np.float64))
        k = lights.shape[0]
        if traps is None:
            # Far away: reads as zero on a trap sensor to double precision.
            traps = np.full((k, 2), 1e9)
        traps = np.broadcast_to(np.asarray(traps, dtype=np.float64), (k, 2)).copy()
        if starts is None:
            starts = np.zeros((k, 3))
        starts = np.broadcast_to(np.asarray(starts, dtype=np.float64), (k, 3)).copy()
        return Scene(lights=lights, traps=traps, starts=starts)

    def __len__(self) -> int:
        return int(self.lights.shape[0])

    def subset(self, index: Any) -> "Scene":
        return Scene(self.lights[index], self.traps[index], self.starts[index])

    def concat(self, other: "Scene") -> "Scene":
        return Scene(
            np.concatenate([self.lights, other.lights]),
            np.concatenate([self.traps, other.traps]),
            np.concatenate([self.starts, other.starts]),
        )


def light_sensor_reading(
    poses: np.ndarray,
    sources: np.ndarray,
    radius: float,
    angle: float,
    reference: float,
) -> np.ndarray:
    """Readings of the left and right sensors of one kind, shape ``(..., 2)``.

    ``poses`` is ``(..., 3)``, ``sources`` ``(..., 2)``. Reference version of
    the formula in :class:`SensorConfig`; the kernel repeats it inline.
    """
    out = np.empty(poses.shape[:-1] + (2,))
    for side, sign in enumerate((1.0, -1.0)):  # left sensor first
        a = poses[..., 2] + sign * angle
        ux, uy = np.cos(a), np.sin(a)
        vx = sources[..., 0] - (poses[..., 0] + radius * ux)
        vy = sources[..., 1] - (poses[..., 1] + radius * uy)
        d2 = vx * vx + vy * vy
        d = np.sqrt(d2)
        cos_phi = np.where(d > 1e-12, (ux * vx + uy * vy) / np.maximum(d, 1e-12), 1.0)
        out[..., side] = 0.5 * (1.0 + cos_phi) / (1.0 + d2 / (reference * reference))
    return out


@dataclass(frozen=True)
class Kinematics:
    """A body that moves at most ``max_step`` cm a step along its heading, forwards or
    backwards, and turns by at most ``max_turn`` rad for every cm it moves (the car): what
    :mod:`robotom.particles` reconstructs its poses from a track with."""

    max_step: float
    max_turn: float


@dataclass(frozen=True)
class World:
    """Base class of every world; subclasses are frozen config dataclasses.

    Subclasses set ``name``, ``n_outputs`` and ``trap_sensors`` and implement
    :meth:`move` (and may override :meth:`sense`). All parameters are fields
    with defaults, so ``dataclasses.replace(world, dt=0.05)`` makes a variant.
    """

    name: ClassVar[str] = "world"
    n_outputs: ClassVar[int] = 2
    output_names: ClassVar[tuple[str, ...]] = ("out0", "out1")
    trap_sensors: ClassVar[bool] = False
    #: integer code of the body in the Numba kernel; None: reference path only
    kernel_body: ClassVar[int | None] = None
    #: the observer strategy used by default when the observer does not see exact poses (a
    #: camera's track), for the model classes it serves; other classes use ``oe-warm``
    #: (robotom.config.noisy_default, robotom.strategies.Strategy.serves)
    noisy_strategy: ClassVar[str] = "oe-warm"

    dt: float = 0.1  #: s, time step
    steps: int = 120  #: steps per trajectory
    body_radius: float = 5.0  #: cm, sensors sit on this rim
    light_distance: float = 60.0  #: cm, distance of the light from the start
    light_distance_range: tuple[float, float] = (40.0, 80.0)  #: cm, where EEA may put it
    trap_distance: float = 30.0  #: cm, distance of the trap from the start
    trap_radius: float = 5.0  #: cm, the actor is "in the trap" when this close
    sensors: SensorConfig = dataclasses.field(default_factory=SensorConfig)

    # -- the sensor layout -------------------------------------------------
    @property
    def n_inputs(self) -> int:
        return 4 if self.trap_sensors else 2

    @property
    def input_names(self) -> tuple[str, ...]:
        names = ("left_light", "right_light")
        return names + (("left_trap", "right_trap") if self.trap_sensors else ())

    # -- physics, reference implementation -------------------------------
    def sense(self, poses: np.ndarray, lights: np.ndarray, traps: np.ndarray) -> np.ndarray:
        """Sensor values in [0, 1], shape ``(..., n_inputs)``."""
        s = self.sensors
        light = light_sensor_reading(poses, lights, self.body_radius, s.angle, s.light_reference)
        if not self.trap_sensors:
            return light
        trap = light_sensor_reading(poses, traps, self.body_radius, s.angle, s.trap_reference)
        return np.concatenate([light, trap], axis=-1)

    def move(self, poses: np.ndarray, outputs: np.ndarray) -> np.ndarray:
        """Next poses after one step of ``dt`` under motor outputs in [-1, 1]."""
        raise NotImplementedError

    def kinematics(self) -> Kinematics | None:
        """The body's :class:`Kinematics` where it moves as the car does, else None (no particle
        reconstruction of its track, :mod:`robotom.particles`)."""
        return None

    # -- the fast path ----------------------------------------------------
    def body_params(self) -> np.ndarray:
        """Body parameters in the order the kernel reads them."""
        raise NotImplementedError

    def kernel_spec(self) -> tuple[int, np.ndarray, np.ndarray, int] | None:
        """``(body code, body params, sensor params, n trap sensors)`` or None."""
        if self.kernel_body is None:
            return None
        s = self.sensors
        sensor = np.array(
            [self.body_radius, s.angle, s.light_reference, s.trap_reference], dtype=np.float64
        )
        return self.kernel_body, self.body_params(), sensor, 2 if self.trap_sensors else 0

    # -- running an actor -------------------------------------------------
    def observe(self, policy: Any, scene: Scene, steps: int | None = None) -> np.ndarray:
        """Run one actor step by step; returns trajectories ``(K, steps + 1, 3)``.

        ``policy(sensors)`` takes a ``(n_inputs,)`` vector and returns
        ``n_outputs`` numbers in [-1, 1] (values outside are clipped). This is
        the only place where the actor is executed: the observer only ever
        sees the poses it returns. An engine-backed world overrides it (and
        should call the actor through :class:`robotom.guard.GuardedCalls` too).
        """
        steps = self.steps if steps is None else steps
        k = len(scene)
        traj = np.empty((k, steps + 1, 3))
        traj[:, 0] = scene.starts
        # Every call is protected: whatever the actor returns, raises or does
        # (sys.exit, printing, never returning) ends in an ActorError naming it.
        # An actor factory (robotom.actors.ActorFactory) gives a fresh actor,
        # with fresh state, for every trajectory.
        fresh = getattr(policy, "fresh", None)
        for i in range(k):
            with GuardedCalls(fresh() if fresh is not None else policy, self.n_outputs) as call:
                pose = scene.starts[i].copy()
                for t in range(steps):
                    sensors = self.sense(pose, scene.lights[i], scene.traps[i])
                    if not np.all(np.isfinite(sensors)):  # the simulation's own overflow, not the actor's
                        raise RobotomError(
                            f"the simulation left the range of floating point at step {t} of scene {i} "
                            f"(start {scene.starts[i].tolist()}, light {scene.lights[i].tolist()}): "
                            "put them nearer the origin"
                        )
                    pose = self.move(pose, call(sensors.copy()))
                    traj[i, t + 1] = pose
        return traj

    def describe(self) -> dict[str, Any]:
        """Every parameter, for ``robotom info`` and ``report.json``."""
        d = dataclasses.asdict(self)
        d["light_distance_range"] = list(self.light_distance_range)
        return {
            "name": self.name,
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "fast_kernel": self.kernel_body is not None,
            **d,
        }


def advance(poses: np.ndarray, v: np.ndarray, turn: np.ndarray, dt: float) -> np.ndarray:
    """Explicit Euler step shared by the bodies: move ``v dt`` along the old heading, then turn."""
    h = poses[..., 2]
    new = np.empty(np.broadcast_shapes(poses.shape, v.shape + (3,)))
    new[..., 0] = poses[..., 0] + v * dt * np.cos(h)
    new[..., 1] = poses[..., 1] + v * dt * np.sin(h)
    new[..., 2] = h + turn
    return new
