"""The paper's three-wheeled car in NVIDIA PhysX, through SAPIEN 3 (physics only, CPU).

The paper simulated its car in PhysX; robotom's fast car world
(:class:`robotom.worlds.car.CarWorld`) is the paper's heuristic for it. Here
the car is a PhysX articulation on a static ground plane, driven by motor
commands, so that the actor can live in PhysX while the observer keeps the
fast world as its internal model.

**The car** (sizes in :class:`CarBody`). Five links, 57 g: a chassis (a
4.8 x 4.4 x 0.4 cm ballast plate, 5 g/cm^3, hung 4 mm below the axles, so
that the centre of mass is about 7 mm above the ground), two rear wheels on
a 6 cm track and, 4 cm ahead of the rear axle (the wheelbase ``L``), a
steering knuckle (a revolute joint about the vertical) that carries the
front wheel (a revolute joint about its axle). The wheels are spheres of
radius 1 cm: a sphere touches the plane in one point right under its
centre, so steering it meets no scrubbing torque and does not move its
contact (cylinder wheels, measured earlier, scrub and miss a kinematic
tricycle by up to a metre over 10 s). Friction is 2.0, static and dynamic.
The car fits inside the fast world's 5 cm ``body_radius`` around its pose
point. Through PhysX collision groups its links ignore each other and every
other car; they meet the ground only. :meth:`PhysxCars.poses` reports the rear-axle midpoint
(the chassis link's origin: x, y) and the chassis heading (yaw), in cm and
rad, the heading's branch continued from the start's.

**Calibration: the motors realise the fast world's heuristic.** With
``v = max_speed * u0`` (cm/s) and ``steer = max_steering * u1``, the
heuristic turns by ``|v| steer dt^2`` a step, a turn rate of
``|v| steer dt`` rad/s. A kinematic tricycle turns at ``v tan(delta) / L``,
so the steering linkage turns the front wheel to

    delta = sign(u0) * atan(L * max_steering * dt * u1)

The ``sign(u0)``: the heuristic uses ``|v|``, so a car reversing with
positive steering still turns left (counter-clockwise). A real tricycle
reversing with its wheel turned left turns right, so in reverse the linkage
turns the wheel the other way, which reproduces the heuristic. All three
wheels have velocity drives, set to what rolling without slipping needs for
the rear-axle midpoint to move at ``v`` on that arc: the front wheel
``v / (cos(delta) r)``, the rear ones ``(v -+ omega track / 2) / r`` (left,
right; ``omega = |v| steer dt``), an electronic differential. Driven rear
wheels, not free ones, because the car must reach ``v`` early in a step and
hold the 3.3 cm circle of full steering at 40 cm/s: measured as the mean
per-step position gap to the exact kinematic tricycle over 32 output
sequences of 60 steps (on that circle in brackets), the car is 0.40 cm
(0.28) off, and 1.66 cm (4.07) with only the front wheel driven. The low
ballast and the high friction are for that circle too, with its 4.8 m/s^2
of lateral acceleration: with friction 1 the car is 0.54 cm (0.82) off,
with the plate 1 cm above the axles 0.64 cm (1.05).

**Substeps.** A control step of ``world.dt`` is ``round(dt / 0.01)`` PhysX
steps (10 at 0.1 s), each solved by PGS with 6 position iterations: 0.40 cm
off the tricycle (as above) at about 130 us per car-step. 20 substeps:
0.41 cm at 1.7 times the cost; 5 substeps: 0.98 cm; 10 iterations:
0.37 cm at 1.2 times; 4 iterations: 0.66 cm; SAPIEN's default solver, TGS,
at 10 iterations: 0.63 cm at 1.4 times. From the fast world itself the car
is about 1.9 cm off (1.8-2.4 cm whatever the settings): that is the
heuristic's Euler step (it moves along the old heading, then turns), which
the exact tricycle misses by as much. Fitted by least squares to the car's
free-running paths under those 32 sequences (a measurement made while
choosing the design, not a command), the fast world's ``max_speed`` and
``max_steering`` came out as 39.9 cm/s and 3.03 (the exact tricycle's:
39.96 and 3.03); ``robotom compare-worlds --env car``'s one-step fit on
random networks gives 39.1 and 3.06.

PhysX works in single precision: far from the origin positions round
coarsely (at 1e6 cm, to about a millimetre), so keep starts and lights
within a few metres of it, as robotom's placements do.

**Batches.** Up to :attr:`CarBody.per_scene` (20) cars share one PhysX
scene, each at its own start, on top of each other if they start together.
They never touch (collision groups) and each articulation is its own island
of the solver, so a car's path is the same, bit for bit, alone or anywhere
in any batch (PhysX's enhanced determinism, on, guarantees it; the tests
check it). Cars at separate offsets in one scene would not be: float32
positions 1 m further out round differently, and moved the path by
0.06 mm. Per car-step (on two busy cores, +-20 %), 160 cars cost about
130 us in scenes of 20, 250 us in a scene each (PhysX's overhead per scene)
and 175 us in one scene; 500 cars about 140, 550-740 and 550-600 us (in one
scene, PhysX's broadphase sorts through every pair of cars that overlap).
Building costs about 0.09 ms a car (0.3 s to import SAPIEN, once).

PhysX draws nothing at random: ``seed`` and ``noise`` are ignored, and the
same inputs give the same poses, bit for bit, in any process. A scene
cannot be pickled; a worker process builds its own cars.

SAPIEN is imported only when a car is built. Importing it warns that no
system libvulkan was found (it is the renderer's, which physics does not
use); that warning is filtered. Physics needs, of SAPIEN 3.0.3's declared
dependencies, only numpy, requests (imported by ``sapien.physx``) and
transforms3d (imported by its viewer at ``import sapien``); not opencv,
lxml, networkx, pyperclip, importlib_resources or setuptools.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import RobotomError
from ..worlds.base import World

INSTALL_HINT = "pip install 'robotom[physx]'"

#: joint frames: a revolute joint turns about its frame's +x axis
_HALF = math.sqrt(0.5)
_X_TO_Y = (_HALF, 0.0, 0.0, _HALF)  # +90 deg about z: an axle along the car's y (+ rolls forwards)
_X_TO_Z = (_HALF, 0.0, -_HALF, 0.0)  # -90 deg about y: a vertical axis (+ steers left); the plane's normal

#: PhysX collision groups ``[type, affinity, ignore, id]``: every car shape shares ignore bit 1
#: and id 1, so car shapes never collide with each other (their own or another car's); the
#: ground has no ignore bit, so it meets them all
_CAR_GROUPS = [1, 1, 1, 1]
_GROUND_GROUPS = [1, 1, 0, 0]

_sapien: Any = None


def load_sapien() -> Any:
    """The ``sapien`` module, imported once without its libvulkan warning.

    Raises :class:`RobotomError` (one line, how to install it) when SAPIEN
    or one of the modules it imports is missing.
    """
    global _sapien
    if _sapien is None:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*libvulkan.*")
            try:
                import sapien
            except ImportError as exc:
                raise RobotomError(f"PhysX (SAPIEN 3) is not available ({exc}); {INSTALL_HINT}") from None
        _sapien = sapien
    return _sapien


def check_available() -> None:
    """Raise :class:`RobotomError` unless SAPIEN imports (see :func:`load_sapien`)."""
    load_sapien()


@dataclass(frozen=True)
class CarBody:
    """The PhysX car's build and simulation settings (lengths in cm, as in robotom).

    The defaults are the calibrated car of the module docstring.
    """

    wheelbase: float = 4.0  #: cm, rear axle to the front wheel's steering axis
    track: float = 6.0  #: cm, between the rear wheels
    wheel_radius: float = 1.0  #: cm, the sphere wheels
    chassis_size: tuple[float, float, float] = (4.8, 4.4, 0.4)  #: cm, the ballast plate (x, y, z)
    chassis_drop: float = 0.4  #: cm, the plate's centre below the axles (a low centre of mass)
    chassis_density: float = 5000.0  #: kg/m^3, ballast
    wheel_density: float = 1000.0  #: kg/m^3
    knuckle_mass: float = 0.002  #: kg; the knuckle has no shape, and PhysX would give it 1e-6
    friction: float = 2.0  #: static and dynamic, wheels (and chassis) on the ground
    contact_offset: float = 0.2  #: cm, PhysX's default (1 cm) is a wheel's whole radius
    timestep: float = 0.01  #: s, the PhysX step aimed at (a whole number of them per control step)
    solver_iterations: int = 6  #: PGS position iterations per PhysX step
    wheel_damping: float = 1.0  #: N m s/rad, velocity drive of each wheel (stiff: a servo)
    wheel_torque: float = 1.0  #: N m, its limit (traction, about 0.04 N m, limits first)
    steer_stiffness: float = 100.0  #: N m/rad, position drive of the knuckle
    steer_damping: float = 1.0  #: N m s/rad
    per_scene: int = 20  #: cars sharing one PhysX scene (measured cheapest)


class PhysxCars:
    """``B`` cars in PhysX (:class:`robotom.engines.base.Bodies`; the module docstring says how).

    ``world`` is the fast car world (:class:`robotom.worlds.car.CarWorld` or
    :class:`~robotom.worlds.car.CarTrapWorld`) whose ``dt``, ``max_speed``
    and ``max_steering`` the car realises; ``starts`` ``(B, 3)`` are the
    rear-axle midpoints' starting poses (cm, rad). PhysX draws nothing at
    random, so ``seed`` and ``noise`` are ignored. ``body`` changes the
    car's build (:class:`CarBody`).
    """

    def __init__(
        self, world: World, starts: np.ndarray, seed: Any = 0, noise: bool = False, body: CarBody = CarBody()
    ) -> None:
        if not all(hasattr(world, name) for name in ("max_speed", "max_steering")):
            raise RobotomError(f"PhysX holds the car worlds only, not {world.name}")
        sapien = load_sapien()
        self._physx = sapien.physx
        self.body = body
        self.dt = float(world.dt)
        self.max_speed = float(world.max_speed)  # type: ignore[attr-defined]
        self.max_steering = float(world.max_steering)  # type: ignore[attr-defined]
        starts = np.array(starts, dtype=np.float64).reshape(-1, 3)
        self._substeps = max(1, round(self.dt / body.timestep))
        self._scenes: list[Any] = []
        self._chassis: list[Any] = []
        self._joints: list[tuple[Any, Any, Any, Any]] = []  # (rear left, rear right, knuckle, front)
        for b, start in enumerate(starts):
            if b % body.per_scene == 0:
                self._scenes.append(self._new_scene(sapien))
            self._build_car(sapien, self._scenes[-1], start)
        self._poses = starts  # exactly the starts, not their float32 roundings
        self._yaw = self._read()[:, 2]  # the float32 yaw PhysX holds now, to unwrap from

    # -- building -------------------------------------------------------------
    def _new_scene(self, sapien: Any) -> Any:
        physx = self._physx
        # The scene config is SAPIEN's global default for new systems: set it for ours only.
        saved = physx.get_scene_config()
        physx.set_scene_config(enable_tgs=False, enable_enhanced_determinism=True)
        try:
            system = physx.PhysxCpuSystem()
        finally:
            physx.set_scene_config(saved)
        system.timestep = self.dt / self._substeps
        scene = sapien.Scene([system])
        # A static plane: Scene.add_ground would also want a renderer.
        ground = physx.PhysxRigidStaticComponent()
        plane = physx.PhysxCollisionShapePlane(self._material())
        plane.set_collision_groups(_GROUND_GROUPS)
        plane.local_pose = sapien.Pose([0.0, 0.0, 0.0], _X_TO_Z)  # a plane's normal is its +x
        ground.attach(plane)
        entity = sapien.Entity()
        entity.name = "ground"
        entity.add_component(ground)
        scene.add_entity(entity)
        return scene

    def _material(self) -> Any:
        return self._physx.PhysxMaterial(self.body.friction, self.body.friction, 0.0)

    def _shape(self, shape: Any, density: float, pose: Any) -> Any:
        shape.set_collision_groups(_CAR_GROUPS)
        shape.set_density(density)
        shape.local_pose = pose
        shape.contact_offset = self.body.contact_offset / 100.0
        shape.rest_offset = 0.0
        return shape

    def _build_car(self, sapien: Any, scene: Any, start: np.ndarray) -> None:
        physx, body, m = self._physx, self.body, 0.01  # m: metres per cm
        r, half_track, wheelbase = body.wheel_radius * m, body.track * m / 2, body.wheelbase * m
        material = self._material()
        entities = []  # a component keeps no hold on its entity: these do until the scene has them

        def link(parent: Any, name: str) -> Any:
            component = physx.PhysxArticulationLinkComponent(parent)
            component.name = name
            entity = sapien.Entity()
            entity.name = name
            entity.add_component(component)
            entities.append(entity)
            return component

        def wheel(parent: Any, name: str, at: list[float]) -> Any:
            component = link(parent, name)
            sphere = physx.PhysxCollisionShapeSphere(r, material)
            component.attach(self._shape(sphere, body.wheel_density, sapien.Pose()))
            joint = component.joint
            joint.type = "revolute_unwrapped"  # "revolute" wraps the spin angle at +-pi
            joint.pose_in_parent = sapien.Pose(at, _X_TO_Y)
            joint.pose_in_child = sapien.Pose([0.0, 0.0, 0.0], _X_TO_Y)
            joint.limit = np.array([[-np.inf, np.inf]])
            joint.set_drive_property(0.0, body.wheel_damping, body.wheel_torque, "force")
            return component

        # The chassis link's origin is the rear-axle midpoint at axle height: its pose is the car's.
        chassis = link(None, "chassis")
        size = np.array(body.chassis_size, dtype=np.float32) * m
        plate = physx.PhysxCollisionShapeBox(size / 2, material)
        centre = sapien.Pose([wheelbase / 2, 0.0, -body.chassis_drop * m])
        chassis.attach(self._shape(plate, body.chassis_density, centre))
        rear_left = wheel(chassis, "rear_left", [0.0, half_track, 0.0])
        rear_right = wheel(chassis, "rear_right", [0.0, -half_track, 0.0])
        knuckle = link(chassis, "knuckle")
        knuckle.mass = body.knuckle_mass
        knuckle.inertia = np.full(3, 1e-7, dtype=np.float32)
        knuckle.cmass_local_pose = sapien.Pose()
        steer = knuckle.joint
        steer.type = "revolute"
        steer.pose_in_parent = sapien.Pose([wheelbase, 0.0, 0.0], _X_TO_Z)
        steer.pose_in_child = sapien.Pose([0.0, 0.0, 0.0], _X_TO_Z)
        steer.limit = np.array([[-math.pi / 2, math.pi / 2]])
        steer.set_drive_property(body.steer_stiffness, body.steer_damping, 1.0, "force")
        front = wheel(knuckle, "front", [0.0, 0.0, 0.0])

        x, y, heading = (float(v) for v in start)
        upright = [math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2)]
        entities[0].pose = sapien.Pose([x * m, y * m, r], upright)  # wheels on the ground
        for entity in entities:
            scene.add_entity(entity)
        articulation = chassis.articulation
        articulation.set_solver_position_iterations(body.solver_iterations)
        articulation.set_solver_velocity_iterations(1)
        articulation.set_sleep_threshold(0.0)  # a car at rest must wake to the next command
        self._chassis.append(chassis)
        self._joints.append((rear_left.joint, rear_right.joint, steer, front.joint))

    # -- the Bodies interface -------------------------------------------------
    def _read(self) -> np.ndarray:
        """x, y (cm) and yaw in (-pi, pi] of every chassis, from PhysX's float32 poses."""
        out = np.empty((len(self._chassis), 3))
        for i, chassis in enumerate(self._chassis):
            pose = chassis.entity_pose
            w, qx, qy, qz = (float(v) for v in pose.q)
            out[i, 0], out[i, 1] = float(pose.p[0]) * 100.0, float(pose.p[1]) * 100.0
            out[i, 2] = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return out

    def poses(self) -> np.ndarray:
        return self._poses.copy()

    def step(self, outputs: np.ndarray) -> None:
        outputs = np.clip(np.asarray(outputs, dtype=np.float64), -1.0, 1.0)
        if outputs.shape != (len(self._chassis), 2):
            raise ValueError(f"outputs must be ({len(self._chassis)}, 2), not {outputs.shape}")
        body = self.body
        v = self.max_speed * outputs[:, 0]  # cm/s
        curvature = self.max_steering * self.dt * outputs[:, 1]  # 1/cm: the turn rate is |v| curvature
        delta = np.arctan(body.wheelbase * curvature)
        delta = np.where(outputs[:, 0] < 0, -delta, delta)  # the linkage: the heuristic's |v| in reverse
        turn_rate = np.abs(v) * curvature  # rad/s, + counter-clockwise
        r = body.wheel_radius
        front = v / (np.cos(delta) * r)  # rad/s; the rear midpoint moves at v
        left = (v - turn_rate * body.track / 2) / r
        right = (v + turn_rate * body.track / 2) / r
        for i, (rear_left, rear_right, steer, wheel) in enumerate(self._joints):
            rear_left.set_drive_velocity_target(float(left[i]))
            rear_right.set_drive_velocity_target(float(right[i]))
            steer.set_drive_target(float(delta[i]))
            wheel.set_drive_velocity_target(float(front[i]))
        for _ in range(self._substeps):
            for scene in self._scenes:
                scene.physx_system.step()
        # The heading goes on from the last one: a car turns far less than half a turn a step
        # (the fast world's default at most 1.2 rad).
        now = self._read()
        turn = now[:, 2] - self._yaw
        self._yaw = now[:, 2]
        now[:, 2] = self._poses[:, 2] + turn - 2.0 * np.pi * np.round(turn / (2.0 * np.pi))
        self._poses = now

    def close(self) -> None:
        for scene in self._scenes:
            scene.clear()
        self._scenes, self._chassis, self._joints = [], [], []
        self._poses, self._yaw = self._poses[:0], self._yaw[:0]
