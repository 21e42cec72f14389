"""The kernels compiled on a second core on a fresh machine (src/robotom/precompile.py).

Numba reads its cache folder when it is imported, so each case runs in a
fresh interpreter with an empty ``NUMBA_CACHE_DIR``: a cold cache, as on a
machine that never ran robotom.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

SETUP = """
import json, sys
import numpy as np
from robotom import kernels, precompile, rollout
from robotom.controller import layer_sizes, n_params
from robotom.placement import decode, random_placements
from robotom.worlds import make_world

world = make_world("car-trap")
rng = np.random.default_rng(3)
layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
params = rng.normal(0.0, 1.0, (5, n_params(layers)))
scene = decode(world, random_placements(world, 3, rng))
traj = rollout.rollout_reference(world, params[:1], layers, scene)[0]

def agrees():
    got = rollout.onestep_residuals(world, params, layers, scene, traj)
    ref = rollout.onestep_residuals_reference(world, params, layers, scene, traj)
    return bool(np.allclose(got, ref, rtol=1e-12, atol=1e-12))
"""


def _python(code: str, tmp_path: Path, **env: str) -> dict:
    environ = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), **env}

    out = subprocess.run([sys.executable, "-c", SETUP + textwrap.dedent(code)], env=environ, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


needs_two_cores = pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="a second core compiles")


@needs_two_cores
def test_a_cold_kernel_is_compiled_by_the_child_and_loaded_here(tmp_path: Path) -> None:
    got = _python("""
        cold = not precompile.cached("onestep")
        handed = precompile.start(["onestep"])
        precompile.wait("onestep")
        warm = precompile.cached("onestep")
        ok = agrees()
        stats = kernels.onestep_kernel.stats
        print(json.dumps({"cold": cold, "handed": handed, "warm": warm, "ok": ok,
                          "hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values())}))
    """, tmp_path)
    assert got["cold"] and got["handed"] == ["onestep"]
    assert got["warm"]  # the child wrote the cache
    assert got["hits"] == 1 and got["misses"] == 0  # and this process loaded it, compiling nothing
    assert got["ok"]  # the loaded kernel computes what the reference does


@needs_two_cores
def test_nothing_is_handed_over_when_cached_or_turned_off(tmp_path: Path) -> None:
    got = _python("""
        first = agrees()  # compiles onestep here
        again = precompile.start(["onestep", "not-a-kernel"])
        print(json.dumps({"first": first, "again": again, "child": precompile._child is not None}))
    """, tmp_path)
    assert got == {"first": True, "again": [], "child": False}
    got = _python("""
        print(json.dumps({"off": precompile.start(["onestep_jacobian"])}))
    """, tmp_path, ROBOTOM_PRECOMPILE="0")
    assert got == {"off": []}


@needs_two_cores
def test_a_child_that_dies_only_means_compiling_here(tmp_path: Path) -> None:
    got = _python("""
        handed = precompile.start(["onestep"])
        precompile._child.kill()
        precompile.wait("onestep")  # released when the child exits, not hung
        ok = agrees()
        print(json.dumps({"handed": handed, "ok": ok, "misses": sum(kernels.onestep_kernel.stats.cache_misses.values())}))
    """, tmp_path)
    assert got["handed"] == ["onestep"] and got["ok"]
    assert got["misses"] == 1  # compiled here after all


def test_one_core_compiles_here(tmp_path: Path) -> None:
    got = _python("""
        precompile._cores = lambda: 1
        print(json.dumps({"handed": precompile.start(["onestep"])}))
    """, tmp_path)
    assert got == {"handed": []}


def test_every_strategy_names_known_kernels() -> None:
    from robotom.precompile import DISPATCHERS
    from robotom.strategies import STRATEGIES

    for strategy in STRATEGIES.values():
        assert set(strategy.kernels) <= set(DISPATCHERS), strategy.name
    assert STRATEGIES["lm"].kernels and STRATEGIES["oe"].kernels


def test_a_kernel_cached_for_other_cpu_features_counts_as_cold(tmp_path: Path) -> None:
    # Numba keys its cache by the CPU features: an entry for others (another machine sharing the
    # folder, or robotom.simd turned off) is one it would not load, so it must not stop the child
    other = _python("""
        from numba.core import config
        ok = agrees()  # compiles onestep for these features
        print(json.dumps({"ok": ok, "cached": precompile.cached("onestep"), "features": config.CPU_FEATURES}))
    """, tmp_path, NUMBA_CPU_FEATURES=_python("""
        print(json.dumps(precompile._target()[1]))
    """, tmp_path) + ",+prefer-128-bit")
    assert other["ok"] and other["cached"] and other["features"].endswith(",+prefer-128-bit")
    got = _python("""
        print(json.dumps({"cached": precompile.cached("onestep")}))
    """, tmp_path)
    assert got == {"cached": False}
