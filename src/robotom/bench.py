"""``robotom bench``: the observer's inner loops, timed against the NumPy reference and JAX in one run.

For every world and number of lights, at the observer's sizes (``P``
candidates, ``K`` lights, the world's ``T`` steps), each row times one thing
three ways and reports candidate-steps per second (``P * K * T`` divided by
the best of repeated timings, on every side alike):

- ``rollout``: free-running paths; robotom's Numba kernel against
  :func:`robotom.rollout.rollout_reference` (vectorised over candidates and
  lights) and the JAX twin (:mod:`robotom.jaxmodel`);
- ``onestep``: one-step residuals on an observed path (``lm``'s residuals);
- ``jacobian``: the Jacobian of the one-step residuals, ``lm``'s (the
  default observer on exact poses): the forward-mode kernel
  (:mod:`robotom.tangents`) against forward differences of the reference
  (``N + 1`` evaluations, what a NumPy script does) and ``jax.jacfwd``;
  ``robotom_differences`` is forward differences with robotom's own kernel,
  the observer's Jacobian before the forward-mode kernels;
- ``jacobian-oe``: the same for ``oe``'s free-running positions (the
  default observer on what a camera sees);
- ``lm-iteration`` and ``oe-iteration``: one whole Levenberg-Marquardt
  iteration of the observers (Jacobian, normal equations, trial steps),
  robotom's against the same iteration on the NumPy reference with
  differences; ``P`` is then the starts iterated side by side (5 islands for
  ``lm``, 5 x ``oe_starts`` for ``oe``'s first stage) and ``T`` the horizon.

Speed is compared only within one run: on a shared machine every figure
moves, the ratios much less. Not part of the test suite's pass or fail.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from .controller import layer_sizes, n_params
from .jaxmodel import JaxModel, jax_available
from .lm import LMConfig, lm_iterate
from .rollout import onestep_residuals, onestep_residuals_reference, rollout, rollout_reference
from .tangents import onestep_jacobian, rollout_jacobian
from .worlds import Scene, make_world
from .worlds.base import World

WHATS = ("rollout", "onestep", "jacobian", "jacobian-oe", "lm-iteration", "oe-iteration")


@dataclass(frozen=True)
class BenchConfig:
    envs: tuple[str, ...] = ("car", "car-trap", "epuck")
    candidates: int = 40  #: P: the observer's population (5 islands x 8 racing starts)
    lights: tuple[int, ...] = (1, 4, 12, 20)  #: K: bank sizes from the first cycle to beyond the last
    hidden: tuple[int, ...] = (4,)
    min_seconds: float = 0.2  #: repeat each timing until this much time is spent (at least 3 times)
    jax: bool = True  #: time the JAX twin when JAX is installed
    engines: bool = True  #: time the installed engines (rows ``engine``)
    seed: int = 0


def best_time(f: Callable[[], Any], min_seconds: float) -> float:
    """The fastest of repeated calls of ``f`` (after one warm-up call: compilation), seconds."""
    f()
    times: list[float] = []
    spent = 0.0
    while len(times) < 3 or spent < min_seconds:
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
        spent += times[-1]
    return min(times)


def _case(world: World, p: int, k: int, hidden: Sequence[int], rng: np.random.Generator):
    """Random controllers (weights of the scale fits reach) and lights as the observer places them."""
    from .placement import decode, random_placements

    layers = layer_sizes(world.n_inputs, hidden, world.n_outputs)
    params = rng.normal(0.0, 1.0, (p, n_params(layers)))
    scene = decode(world, random_placements(world, k, rng))
    return layers, params, scene


def _differences(f: Callable[[np.ndarray], np.ndarray], params: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """Forward differences of ``f`` at every row: ``N + 1`` evaluations in one batch."""
    n_p, n = params.shape
    probes = np.concatenate([params[:, None], params[:, None] + h * np.eye(n)], axis=1).reshape(-1, n)
    res = f(probes).reshape(n_p, n + 1, -1)
    return (res[:, 1:] - res[:, :1]) / h


def _iteration(residual_fn: Callable[[np.ndarray], np.ndarray], jacobian_fn: Any, params: np.ndarray) -> Callable[[], Any]:
    """One LM iteration from ``params`` (the same start every call)."""
    damping = np.full(params.shape[0], 1e-3)
    config = LMConfig(jacobian="forward" if jacobian_fn is not None else "differences")
    return lambda: lm_iterate(params, damping, residual_fn, 1, config, jacobian_fn=jacobian_fn)


def bench_world(env: str, config: BenchConfig, progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """The rows of one world (see the module docstring)."""
    world = make_world(env)
    steps = world.steps
    rng = np.random.default_rng(config.seed)
    use_jax = config.jax and jax_available() and world.kernel_spec() is not None
    rows: list[dict[str, Any]] = []
    t = config.min_seconds

    def row(what: str, p: int, k: int, n_t: int, **sides: Callable[[], Any] | None) -> None:
        if progress is not None:
            progress(f"{env} {what} P={p} K={k}")
        work = p * k * n_t
        speed = {name: (work / best_time(f, t) if f is not None else None) for name, f in sides.items()}
        rows.append({"env": env, "what": what, "P": p, "K": k, "T": n_t, **speed})

    for k in config.lights:
        layers, params, scene = _case(world, config.candidates, k, config.hidden, rng)
        jm = JaxModel(world, layers) if use_jax else None
        traj = rollout(world, params[:1], layers, scene)[0]

        def ready(x: Any) -> Any:
            return x.block_until_ready()

        row("rollout", config.candidates, k, steps,
            robotom=lambda: rollout(world, params, layers, scene),
            numpy=lambda: rollout_reference(world, params, layers, scene),
            jax=(lambda: ready(jm.rollout(params, scene))) if jm else None)
        row("onestep", config.candidates, k, steps,
            robotom=lambda: onestep_residuals(world, params, layers, scene, traj),
            numpy=lambda: onestep_residuals_reference(world, params, layers, scene, traj),
            jax=(lambda: ready(jm.onestep(params, scene, traj))) if jm else None)
        row("jacobian", config.candidates, k, steps,
            robotom=lambda: onestep_jacobian(world, params, layers, scene, traj),
            numpy=lambda: _differences(lambda q: onestep_residuals_reference(world, q, layers, scene, traj), params),
            jax=(lambda: ready(jm.onestep_jacobian(params, scene, traj))) if jm else None,
            robotom_differences=lambda: _differences(lambda q: onestep_residuals(world, q, layers, scene, traj), params))
        row("jacobian-oe", config.candidates, k, steps,
            robotom=lambda: rollout_jacobian(world, params, layers, scene),
            numpy=lambda: _differences(lambda q: rollout_reference(world, q, layers, scene)[..., :2], params),
            jax=(lambda: ready(jm.rollout_jacobian(params, scene))) if jm else None,
            robotom_differences=lambda: _differences(lambda q: rollout(world, q, layers, scene)[..., :2], params))
        rows.extend(_iterations(world, layers, params, scene, traj, k, t, env, progress))
    if config.engines:
        rows.extend(_engine_rows(world, config, progress))
    return rows


def _engine_rows(world: World, config: BenchConfig, progress: Callable[[str], None] | None) -> list[dict[str, Any]]:
    """One ``engine`` row per installed engine that holds ``world``: 20 networks x 8 lights."""
    from .actor_learning import training_scene
    from .engines import ENGINES, engine_world, require_engine
    from .errors import RobotomError

    layers, params, _ = _case(world, 20, 1, config.hidden, np.random.default_rng(config.seed))
    scene = training_scene(world, 8)
    out = []
    for name, spec in ENGINES.items():
        if world.name not in spec.worlds:
            continue
        try:
            require_engine(name)
        except RobotomError:
            continue
        if progress is not None:
            progress(f"{world.name} engine {name} P=20 K=8")
        live = engine_world(world, name)
        work = params.shape[0] * len(scene) * world.steps
        sides = {"robotom": lambda: rollout(world, params, layers, scene),
                 "numpy": lambda: rollout_reference(world, params, layers, scene),
                 "engine": lambda: rollout(live, params, layers, scene)}
        speed = {k: work / best_time(f, 0.0 if k == "engine" else config.min_seconds) for k, f in sides.items()}
        out.append({"env": world.name, "what": "engine", "engine_name": name, "P": params.shape[0], "K": len(scene),
                    "T": world.steps, **speed, "jax": None, "us_per_robot_step": 1e6 / speed["engine"]})
    return out


def _iterations(world: World, layers: Sequence[int], params: np.ndarray, scene: Scene, traj: np.ndarray, k: int,
                t: float, env: str, progress: Callable[[str], None] | None) -> list[dict[str, Any]]:
    """``lm-iteration`` (5 islands, whole path) and ``oe-iteration`` (all starts, first horizon)."""
    from .observer_config import ObserverConfig
    from .strategies.base import Bank, Problem
    from .strategies.lm import onestep_jacobian_fn, onestep_residual_fn
    from .strategies.oe import HORIZON_STAGES, output_jacobian_fn, output_residual_fn

    obs = ObserverConfig()
    bank = Bank(scene, traj)
    out = []
    for what, p, horizon in (("lm-iteration", obs.islands, world.steps),
                             ("oe-iteration", obs.islands * obs.oe_starts,
                              max(1, int(round(HORIZON_STAGES[0] * world.steps))))):
        if progress is not None:
            progress(f"{env} {what} P={p} K={k}")
        fast = Problem(world, tuple(layers), obs)
        slow = Problem(_NoKernel(world), tuple(layers), obs)
        start = params[:p]
        if what == "lm-iteration":
            sides = {"robotom": (onestep_residual_fn(fast, bank), onestep_jacobian_fn(fast, bank)),
                     "numpy": (onestep_residual_fn(slow, bank), None)}
        else:
            sides = {"robotom": (output_residual_fn(fast, bank, horizon), output_jacobian_fn(fast, bank, horizon)),
                     "numpy": (output_residual_fn(slow, bank, horizon), None)}
        work = p * k * horizon
        speed = {name: work / best_time(_iteration(r, j, start), t) for name, (r, j) in sides.items()}
        out.append({"env": env, "what": what, "P": p, "K": k, "T": horizon, **speed, "jax": None})
    return out


class _NoKernel:
    """``world`` as a world without kernels: everything on the NumPy reference."""

    def __init__(self, world: World) -> None:
        self._world = world

    def kernel_spec(self) -> None:
        return None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._world, name)


def bench(config: BenchConfig = BenchConfig(), progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Every world's rows."""
    return [r for env in config.envs for r in bench_world(env, config, progress)]


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Rows as a Markdown table: millions of candidate-steps per second and robotom's ratios."""

    def m(v: float | None) -> str:
        return "-" if v is None else f"{v / 1e6:.2f}"

    def ratio(a: float | None, b: float | None) -> str:
        return "-" if a is None or b is None else f"{a / b:.1f}"

    lines = ["| env | what | P | K | T | robotom | numpy | jax | robotom/numpy | robotom/jax | differences (robotom) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    engines = [r for r in rows if r["what"] == "engine"]
    rows = [r for r in rows if r["what"] != "engine"]
    for r in rows:
        lines.append(f"| {r['env']} | {r['what']} | {r['P']} | {r['K']} | {r['T']} | {m(r['robotom'])} | {m(r['numpy'])} | "
                     f"{m(r['jax'])} | {ratio(r['robotom'], r['numpy'])} | {ratio(r['robotom'], r['jax'])} | "
                     f"{m(r.get('robotom_differences'))} |")
    if engines:
        lines += ["", "| env | engine | P | K | T | engine (thousands) | us per robot-step | fast kernel | numpy | fast kernel/engine | numpy/engine |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in engines:
            lines.append(f"| {r['env']} | {r['engine_name']} | {r['P']} | {r['K']} | {r['T']} | {r['engine'] / 1e3:.1f} | "
                         f"{r['us_per_robot_step']:.2f} | {m(r['robotom'])} | {m(r['numpy'])} | "
                         f"{ratio(r['robotom'], r['engine'])} | {ratio(r['numpy'], r['engine'])} |")
    return "\n".join(lines)
