"""Compiling the kernels on a second core the first time, when Numba's cache is cold.

Numba compiles a kernel the first time a process calls it and caches the
machine code (beside the sources, or in ``NUMBA_CACHE_DIR``), so later
processes load it in milliseconds. On a fresh machine a run would compile
its kernels one after the other, some 10 s of one core. :func:`start` hands
the kernels an observer strategy needs (:attr:`Strategy.kernels
<robotom.strategies.base.Strategy.kernels>`) to a child process, which
compiles them into the cache on another core while this process compiles the
rollout, learns its actor and gets to the observer; the first call of such a
kernel (:func:`wait`) then waits for the child and loads what it cached. The
machine code, and so every number, is the same as when one process compiles
everything (``tests/test_precompile.py``).

Nothing happens when every kernel asked for is already cached, on one core,
or with ``ROBOTOM_PRECOMPILE=0``; a child that fails or is killed only means
this process compiles the kernel itself, as it always could.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import threading
from typing import Callable, Iterable

#: the kernels by name: (module, dispatcher) whose cache index says whether it is compiled
DISPATCHERS: dict[str, tuple[str, str]] = {
    "rollout": ("robotom.kernels", "rollout_kernel"),
    "distance": ("robotom.kernels", "distance_kernel"),
    "onestep": ("robotom.kernels", "onestep_kernel"),
    "onestep_jacobian": ("robotom.tangents", "onestep_jacobian_kernel"),
    "rollout_jacobian": ("robotom.tangents", "rollout_jacobian_kernel"),
}

#: kernels handed to the child and not reported done yet
_pending: dict[str, threading.Event] = {}
_child: subprocess.Popen | None = None


def _tiny_problem():
    """A 2-4-2 network and one light in the car world: the argument types every caller uses."""
    import numpy as np

    from .controller import layer_sizes, n_params
    from .placement import decode, random_placements
    from .worlds import make_world

    world = make_world("car")
    rng = np.random.default_rng(0)
    layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
    params = rng.normal(0.0, 1.0, (2, n_params(layers)))
    scene = decode(world, random_placements(world, 1, rng))
    return world, layers, params, scene


def compile_now(name: str) -> None:
    """Call kernel ``name`` (a key of :data:`DISPATCHERS`) once on a tiny problem: Numba compiles
    it, or loads it from the cache. It times a kernel's compilation, in a fresh process with an
    empty ``NUMBA_CACHE_DIR`` (README, "Speed")."""
    import numpy as np

    from . import rollout, tangents

    world, layers, params, scene = _tiny_problem()
    traj = np.cumsum(np.full((1, 6, 3), 0.1), axis=1)  # an observed track of 5 steps (not the rollout's)
    calls: dict[str, Callable[[], object]] = {
        "rollout": lambda: rollout.rollout(world, params, layers, scene, 5),
        "distance": lambda: rollout.distance(np.stack([traj, traj]), traj, "position"),
        "onestep": lambda: rollout.onestep_residuals(world, params, layers, scene, traj),
        "onestep_jacobian": lambda: tangents.onestep_jacobian(world, params, layers, scene, traj),
        "rollout_jacobian": lambda: tangents.rollout_jacobian(world, params, layers, scene, 5),
    }
    calls[name]()


def _target() -> tuple[str, str]:
    """The CPU name and features this process compiles for: the last two of Numba's
    ``magic_tuple``, part of every cache entry's key (without starting Numba's compiler)."""
    import llvmlite.binding as ll
    from numba.core import codegen, config

    name = config.CPU_NAME if config.CPU_NAME is not None else ll.get_host_cpu_name()
    features = config.CPU_FEATURES if config.CPU_FEATURES is not None else codegen.get_host_cpu_features()
    return name, features


def cached(name: str) -> bool:
    """Whether Numba's cache holds kernel ``name`` compiled for this process's CPU features (any
    signature; unknown counts as cached). An entry for other features (another machine sharing
    the folder, or :mod:`robotom.simd` turned off) is one Numba would not load."""
    import importlib

    module, attr = DISPATCHERS[name]
    try:
        dispatcher = getattr(importlib.import_module(module), attr)
        index = dispatcher._cache._cache_file._load_index()  # {} when absent or stale
        target = _target()
        # a key is (signature, (triple, cpu name, features), hashes)
        return any(tuple(key[1][1:]) == target for key in index)
    except Exception:  # noqa: BLE001 - Numba's private layout changed: behave as before
        return True


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def start(names: Iterable[str]) -> list[str]:
    """Compile the kernels ``names`` that are not cached in a child process; return those handed over."""
    if _child is not None or os.environ.get("ROBOTOM_PRECOMPILE", "1") == "0" or _cores() < 2:
        return []
    todo = [n for n in dict.fromkeys(names) if n in DISPATCHERS and not cached(n)]
    if not todo:
        return []
    return _spawn(todo)


def _spawn(todo: list[str]) -> list[str]:
    global _child
    try:
        child = subprocess.Popen(
            [sys.executable, "-m", "robotom.precompile", *todo],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )
    except OSError:
        return []
    _child = child
    for n in todo:
        _pending[n] = threading.Event()
    threading.Thread(target=_listen, args=(child,), daemon=True).start()
    atexit.register(_stop)
    return todo


def _listen(child: subprocess.Popen) -> None:
    """Mark each kernel the child reports compiled; when it exits, release every waiter."""
    assert child.stdout is not None
    for line in child.stdout:
        event = _pending.get(line.strip())
        if event is not None:
            event.set()
    child.wait()
    for event in list(_pending.values()):
        event.set()


def wait(name: str) -> None:
    """Before kernel ``name``'s first call here: wait while the child is compiling it."""
    event = _pending.get(name)
    if event is not None:
        event.wait()
        _pending.pop(name, None)


def finish() -> None:
    """Wait for everything handed to the child (before starting worker processes)."""
    for name in list(_pending):
        wait(name)


def _stop() -> None:
    """At exit: a child still compiling is not needed any more (its cache writes are atomic)."""
    if _child is not None and _child.poll() is None:
        _child.kill()
        _child.wait()


def ensure(names: Iterable[str]) -> None:
    """Compile the rollout, the bank distance and ``names`` now if any is not cached, split
    between this process (the rollout's and the distance's share) and a child."""
    names = [n for n in dict.fromkeys(names) if n not in ("rollout", "distance")]
    if all(cached(n) for n in ("rollout", "distance", *names)):
        return
    start(names)
    compile_now("rollout")
    compile_now("distance")
    finish()


def _main(argv: list[str]) -> int:
    for name in argv:
        if name not in DISPATCHERS:
            return 2
        compile_now(name)
        print(name, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
