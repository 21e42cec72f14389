"""Engine worlds: a fast world's class, its robots moved by an engine (:mod:`robotom.engines`)."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from typing import Any, ClassVar, Sequence

import numpy as np

from ..controller import Controller, DELAY_MAX, Layers, delayed_inputs, delays, forward, is_delayed, is_lagged, lags, n_params
from ..guard import GuardedCalls
from ..worlds.base import Scene, World
from ..worlds.car import CarTrapWorld, CarWorld
from ..worlds.epuck import EpuckWorld
from . import ENGINES


#: robots built in one engine batch at most (bounds the engine's memory, not its speed)
BATCH = 512


class EngineWorld:
    """Mixed into a fast world's class: the same world, its robots moved by an engine.

    Concrete classes (:class:`EnkiEpuckWorld`, :class:`PhysxCarWorld`,
    :class:`PhysxCarTrapWorld`) put this before the fast class and add the
    field ``noise``. ``move`` stays the fast model's (it is what the
    observer assumes); the actor never goes through it.
    """

    engine: ClassVar[str]
    fast_class: ClassVar[type]
    kernel_body: ClassVar[int | None] = None  # never the fast kernel
    noise: bool

    def fast(self) -> World:
        """The fast world with this one's parameters: the engine's internal model."""
        cls = self.fast_class
        return cls(**{f.name: getattr(self, f.name) for f in dataclasses.fields(cls)})

    def _bodies(self) -> Any:
        return ENGINES[self.engine].bodies()

    def _seeds(self, keys: Sequence[bytes]) -> np.ndarray:
        """One 64-bit seed per robot: a hash of this world and the robot's own key."""
        prefix = repr(self).encode()
        return np.array(
            [int.from_bytes(hashlib.blake2b(prefix + k, digest_size=8).digest(), "little") for k in keys],
            dtype=np.uint64,
        )

    @staticmethod
    def _scene_key(scene: Scene, k: int, steps: int) -> bytes:
        return scene.lights[k].tobytes() + scene.traps[k].tobytes() + scene.starts[k].tobytes() + str(steps).encode()

    def run_networks(
        self, params: np.ndarray, layers: Sequence[int], scene: Scene, steps: int | None = None
    ) -> np.ndarray:
        """Poses ``(P, K, T + 1, 3)`` of networks ``params`` on ``scene``, in the engine
        (what :func:`robotom.rollout.rollout` returns for a fast world)."""
        steps = self.steps if steps is None else int(steps)
        params = np.atleast_2d(np.asarray(params, dtype=np.float64))
        n_p, n_k = params.shape[0], len(scene)
        w_all = np.repeat(params[:, : n_params(layers)], n_k, axis=0)  # robot b = (p, k), p-major
        a_all = np.repeat(lags(params, layers), n_k, axis=0) if is_lagged(params.shape[1], layers) else None
        d_all = np.repeat(delays(params, layers), n_k, axis=0) if is_delayed(params.shape[1], layers) else None
        lights = np.tile(scene.lights, (n_p, 1))
        traps = np.tile(scene.traps, (n_p, 1))
        starts = np.tile(scene.starts, (n_p, 1))
        layer_key = repr(Layers(layers)).encode()  # sizes, and the outputs' transfer where it clips
        keys = [params[b // n_k].tobytes() + layer_key + self._scene_key(scene, b % n_k, steps) for b in range(n_p * n_k)]
        seeds = self._seeds(keys)
        out = np.empty((n_p * n_k, steps + 1, 3))
        cls, model = self._bodies(), self.fast()
        for lo in range(0, n_p * n_k, BATCH):
            sl = slice(lo, min(lo + BATCH, n_p * n_k))
            bodies = cls(model, starts[sl], seeds[sl], self.noise)
            try:
                pose = bodies.poses()
                out[sl, 0] = pose
                m = np.zeros((pose.shape[0], self.n_outputs))
                past: list[np.ndarray] = []
                for t in range(steps):
                    sensed = self.sense(pose, lights[sl], traps[sl])
                    if d_all is not None:  # the sensor delay, as in robotom.rollout.rollout_reference
                        past = past[-int(DELAY_MAX) - 1:] + [sensed]
                        sensed = delayed_inputs(np.stack(past, axis=-2), d_all[sl])
                    y = forward(w_all[sl], layers, sensed)
                    if a_all is not None:  # the motor lag, as in robotom.rollout.rollout_reference
                        m = a_all[sl] * m + (1.0 - a_all[sl]) * y
                        y = m
                    bodies.step(np.clip(y, -1.0, 1.0))
                    pose = bodies.poses()
                    out[sl, t + 1] = pose
            finally:
                bodies.close()
        return out.reshape(n_p, n_k, steps + 1, 3)

    def observe(self, policy: Any, scene: Scene, steps: int | None = None) -> np.ndarray:
        """Any actor's trajectories ``(K, T + 1, 3)`` in the engine (:meth:`World.observe`)."""
        steps = self.steps if steps is None else int(steps)
        if isinstance(policy, Controller):  # a network, lagged or not: batched
            return self.run_networks(policy.params[None], policy.layers, scene, steps)[0]
        fresh = getattr(policy, "fresh", None)
        name = str(getattr(policy, "name", "actor")).encode()
        seeds = self._seeds([name + self._scene_key(scene, k, steps) for k in range(len(scene))])
        cls, model = self._bodies(), self.fast()
        traj = np.empty((len(scene), steps + 1, 3))
        for k in range(len(scene)):
            bodies = cls(model, scene.starts[k : k + 1], seeds[k : k + 1], self.noise)
            try:
                with GuardedCalls(fresh() if fresh is not None else policy, self.n_outputs) as call:
                    pose = bodies.poses()
                    traj[k, 0] = pose[0]
                    for t in range(steps):
                        sensors = self.sense(pose[0], scene.lights[k], scene.traps[k])
                        bodies.step(np.clip(np.asarray(call(sensors.copy()), dtype=np.float64), -1.0, 1.0)[None])
                        pose = bodies.poses()
                        traj[k, t + 1] = pose[0]
            finally:
                bodies.close()
        return traj

    def describe(self) -> dict[str, Any]:
        d = super().describe()  # type: ignore[misc]
        d["engine"] = self.engine
        d["engine_noise"] = self.noise
        d["fast_kernel"] = False
        return d


@dataclass(frozen=True)
class EnkiEpuckWorld(EngineWorld, EpuckWorld):
    """The e-puck living in Enki (:mod:`robotom.engines.enki`)."""

    engine: ClassVar[str] = "enki"
    fast_class: ClassVar[type] = EpuckWorld
    noise: bool = True  #: Enki's +-5 % wheel-speed noise


@dataclass(frozen=True)
class PhysxCarWorld(EngineWorld, CarWorld):
    """The car living in PhysX (:mod:`robotom.engines.physx`)."""

    engine: ClassVar[str] = "physx"
    fast_class: ClassVar[type] = CarWorld
    noise: bool = True  #: PhysX draws nothing at random: no effect


@dataclass(frozen=True)
class PhysxCarTrapWorld(EngineWorld, CarTrapWorld):
    """The trap-sensing car living in PhysX."""

    engine: ClassVar[str] = "physx"
    fast_class: ClassVar[type] = CarTrapWorld
    noise: bool = True


#: (engine, fast world class) -> the engine world's class
ENGINE_WORLDS: dict[tuple[str, type], type] = {
    ("enki", EpuckWorld): EnkiEpuckWorld,
    ("physx", CarWorld): PhysxCarWorld,
    ("physx", CarTrapWorld): PhysxCarTrapWorld,
}
