"""Cached kernels load without Numba's registry refresh (src/robotom/kernelcache.py).

Each case runs in a fresh interpreter, as a command does: the first fills
the cache (or finds it filled by earlier tests), the next ones load from it,
once with the light load and once with Numba's own (``ROBOTOM_LIGHT_CACHE=0``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from robotom import kernels, rollout, tangents
    from robotom.controller import layer_sizes, n_params
    from robotom.placement import decode, random_placements
    from robotom.worlds import make_world

    world = make_world("car")
    rng = np.random.default_rng(5)
    layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
    params = rng.normal(0.0, 1.0, (6, n_params(layers)))
    scene = decode(world, random_placements(world, 3, rng))
    paths = rollout.rollout(world, params, layers, scene)
    res = rollout.onestep_residuals(world, params, layers, scene, paths[0])
    _, jac = tangents.onestep_jacobian(world, params, layers, scene, paths[0])
    ref = rollout.rollout_reference(world, params, layers, scene)
    used = [kernels.rollout_kernel, kernels.onestep_kernel, tangents.onestep_jacobian_kernel]
    print(json.dumps({
        "paths": paths.tolist(), "residuals": res.tolist(), "jacobian": jac.tolist(),
        "reference_gap": float(np.nanmax(np.abs(paths - ref))),
        "compiled": sum(sum(k.stats.cache_misses.values()) for k in used),
        "loaded": sum(sum(k.stats.cache_hits.values()) for k in used),
        "registries": "numba.np.arraymath" in sys.modules,
    }))
    """
)


def _run(light: bool) -> dict:
    env = {**os.environ, "ROBOTOM_LIGHT_CACHE": "1" if light else "0", "ROBOTOM_PRECOMPILE": "0"}
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_light_load_runs_the_cached_kernels_as_numba_loads_them():
    first = _run(light=True)  # fills the cache where earlier tests have not
    light = _run(light=True)
    numba_own = _run(light=False)
    # both loads come from the cache: nothing compiled in the fresh interpreters
    assert light["compiled"] == 0 and light["loaded"] >= 3
    assert numba_own["compiled"] == 0 and numba_own["loaded"] >= 3
    # the light load skipped Numba's registries; its own load imports them
    assert not light["registries"]
    assert numba_own["registries"]
    # the same machine code: the same numbers, bit for bit, and they are the reference's
    for key in ("paths", "residuals", "jacobian"):
        a, b, c = (np.asarray(r[key]) for r in (first, light, numba_own))
        assert np.array_equal(a, b, equal_nan=True) and np.array_equal(b, c, equal_nan=True), key
    assert light["reference_gap"] < 1e-9


def test_install_leaves_dispatchers_alone_when_turned_off(monkeypatch):
    from numba import njit

    from robotom import kernelcache

    @njit(cache=True)
    def add_one(x):  # pragma: no cover - compiled
        return x + 1

    before = add_one._cache.load_overload
    monkeypatch.setenv("ROBOTOM_LIGHT_CACHE", "0")
    assert kernelcache.install({"add_one": add_one}) == []
    assert add_one._cache.load_overload == before
    monkeypatch.setenv("ROBOTOM_LIGHT_CACHE", "1")
    assert kernelcache.install({"add_one": add_one, "other": 3}) == ["add_one"]
    assert add_one(2) == 3  # compiles (or loads) through the installed load and runs


def test_install_skips_uncached_dispatchers():
    from numba import njit

    from robotom import kernelcache

    @njit
    def twice(x):  # pragma: no cover - compiled
        return 2 * x

    assert kernelcache.install({"twice": twice}) == []
    assert twice(3) == 6
