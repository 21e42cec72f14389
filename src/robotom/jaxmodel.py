"""A JAX twin of the kernels' model, for ``robotom bench`` to compare against (optional extra ``jax``).

The same physics as :mod:`robotom.kernels` (sensors, the arctan network,
the car's and e-puck's steps), written the way a JAX user would write it:
``jit(vmap(vmap(scan)))`` over controllers and scenes, Jacobians by
``jacfwd``. It runs in double precision, as the kernels do, so that the
comparison is like for like; ``tests/test_bench.py`` checks it against the
reference when JAX is installed. Plain networks only (no motor lag).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np

from .controller import clips
from .errors import RobotomError
from .kernels import CAR_BODY, EPUCK_BODY
from .rollout import HEADING_SCALE
from .worlds.base import World


def jax_available() -> bool:
    """Whether JAX can be imported (found without importing it: its threads make later forks unsafe)."""
    import importlib.util
    import sys

    if "jax" in sys.modules:
        return sys.modules["jax"] is not None
    return importlib.util.find_spec("jax") is not None


def _jax() -> Any:
    try:
        import jax
    except ImportError as e:
        raise RobotomError("the JAX comparison needs JAX: pip install 'robotom[jax]'") from e
    jax.config.update("jax_enable_x64", True)
    return jax


class JaxModel:
    """Jitted rollouts, one-step residuals and their Jacobians of networks ``layers`` in ``world``.

    Every method takes NumPy arrays as :mod:`robotom.rollout` and :mod:`robotom.tangents` do and
    returns JAX arrays (call ``block_until_ready`` to time them).
    """

    def __init__(self, world: World, layers: Sequence[int], steps: int | None = None) -> None:
        spec = world.kernel_spec()
        if spec is None:
            raise RobotomError(f"world {world.name!r} has no kernel spec to build a JAX model from")
        jax = _jax()
        jnp = jax.numpy
        body, body_p, sensor_p, n_trap = spec
        if body not in (CAR_BODY, EPUCK_BODY):
            raise RobotomError(f"JAX model: unknown body code {body}")
        dt, vmax, third = (float(v) for v in body_p[:3])
        radius, angle, lref, tref = (float(v) for v in sensor_p[:4])
        ca, sa = math.cos(angle), math.sin(angle)
        if clips(layers):
            raise RobotomError("JAX model: the clipped network is not written in JAX (the arctan network is)")
        layers = tuple(int(n) for n in layers)
        steps = world.steps if steps is None else int(steps)

        def sensor(x, y, ux, uy, sx, sy, ref):
            vx = sx - (x + radius * ux)
            vy = sy - (y + radius * uy)
            d2 = vx * vx + vy * vy
            d = jnp.sqrt(d2)
            far = d > 1e-12
            c = jnp.where(far, (ux * vx + uy * vy) / jnp.where(far, d, 1.0), 1.0)
            return 0.5 * (1.0 + c) / (1.0 + d2 / (ref * ref))

        def sense(pose, light, trap):
            x, y, h = pose[0], pose[1], pose[2]
            ch, sh = jnp.cos(h), jnp.sin(h)
            lux, luy = ch * ca - sh * sa, sh * ca + ch * sa
            rux, ruy = ch * ca + sh * sa, sh * ca - ch * sa
            out = [sensor(x, y, lux, luy, light[0], light[1], lref), sensor(x, y, rux, ruy, light[0], light[1], lref)]
            if n_trap > 0:
                out += [sensor(x, y, lux, luy, trap[0], trap[1], tref), sensor(x, y, rux, ruy, trap[0], trap[1], tref)]
            return jnp.stack(out), ch, sh

        def forward(w, a):
            off = 0
            for n_in, n_out in zip(layers[:-1], layers[1:]):
                weights = w[off : off + n_in * n_out].reshape(n_out, n_in)
                bias = w[off + n_in * n_out : off + n_in * n_out + n_out]
                a = (2.0 / math.pi) * jnp.arctan(weights @ a + bias)
                off += n_in * n_out + n_out
            return a

        def move(pose, ch, sh, o):
            if body == CAR_BODY:
                v = vmax * o[0]
                turn = jnp.abs(v) * (third * o[1]) * dt * dt
            else:
                v = 0.5 * (vmax * o[0] + vmax * o[1])
                turn = (vmax * o[1] - vmax * o[0]) / third * dt
            return jnp.stack([pose[0] + v * dt * ch, pose[1] + v * dt * sh, pose[2] + turn])

        def path(w, light, trap, start):
            def step(pose, _):
                inp, ch, sh = sense(pose, light, trap)
                nxt = move(pose, ch, sh, forward(w, inp))
                return nxt, nxt

            _, poses = jax.lax.scan(step, start, None, length=steps)
            return jnp.concatenate([start[None], poses])

        def positions(w, light, trap, start):
            return path(w, light, trap, start)[:, :2]

        def onestep(w, light, trap, traj):
            def one(pose, nxt):
                inp, ch, sh = sense(pose, light, trap)
                d = move(pose, ch, sh, forward(w, inp)) - nxt
                return d.at[2].set(HEADING_SCALE * (d[2] - 2 * math.pi * jnp.floor(d[2] / (2 * math.pi) + 0.5)))

            return jax.vmap(one)(traj[:-1], traj[1:])

        def batched(f: Callable[..., Any]) -> Callable[..., Any]:
            return jax.jit(jax.vmap(jax.vmap(f, (None, 0, 0, 0)), (0, None, None, None)))

        self._rollout = batched(path)
        self._rollout_jac = batched(jax.jacfwd(positions))
        self._onestep = batched(onestep)
        self._onestep_jac = batched(jax.jacfwd(onestep))

    @staticmethod
    def _scene(scene: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.asarray(scene.lights, float), np.asarray(scene.traps, float), np.asarray(scene.starts, float)

    def rollout(self, params: np.ndarray, scene: Any) -> Any:
        """Poses ``(P, K, T + 1, 3)``."""
        lights, traps, starts = self._scene(scene)
        return self._rollout(np.asarray(params, float), lights, traps, starts)

    def rollout_jacobian(self, params: np.ndarray, scene: Any) -> Any:
        """Jacobian of the positions ``(P, K, T + 1, 2, N)``."""
        lights, traps, starts = self._scene(scene)
        return self._rollout_jac(np.asarray(params, float), lights, traps, starts)

    def onestep(self, params: np.ndarray, scene: Any, traj: np.ndarray) -> Any:
        """One-step residuals ``(P, K, T, 3)`` on observed poses ``traj`` ``(K, T + 1, 3)``."""
        lights, traps, _ = self._scene(scene)
        return self._onestep(np.asarray(params, float), lights, traps, np.asarray(traj, float))

    def onestep_jacobian(self, params: np.ndarray, scene: Any, traj: np.ndarray) -> Any:
        """Their Jacobian ``(P, K, T, 3, N)``."""
        lights, traps, _ = self._scene(scene)
        return self._onestep_jac(np.asarray(params, float), lights, traps, np.asarray(traj, float))
