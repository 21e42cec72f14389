"""512-bit vectors where the CPU has them (src/robotom/simd.py): asked for only where nothing else has
decided, and changing no number."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from robotom import simd

HOST = "+64bit,+avx,+avx2,+avx512f,+fma"


def test_wide_features_asks_for_512_bit_vectors_only_on_avx512() -> None:
    assert simd.wide_features(HOST) == HOST + ",-prefer-256-bit"
    assert simd.wide_features("+64bit,+avx,+avx2,-avx512f,+fma") is None
    assert simd.wide_features("") is None
    # a string that already says how to tune is left as it is
    assert simd.wide_features(HOST + ",+prefer-256-bit") is None


def _python(code: str, **env: str) -> dict:
    environ = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES", "ROBOTOM_WIDE_VECTORS")}
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env={**environ, **env},
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _host_has_avx512() -> bool:
    from numba.core import codegen

    return "+avx512f" in codegen.get_host_cpu_features().split(",")


needs_avx512 = pytest.mark.skipif(not _host_has_avx512(), reason="the vectors are 256 bits anyway")

FEATURES = """
import json, os
import robotom.rollout
from numba.core import config
print(json.dumps({"config": config.CPU_FEATURES, "env": os.environ.get("NUMBA_CPU_FEATURES")}))
"""


@needs_avx512
def test_robotom_asks_numba_for_wide_vectors_unless_told_otherwise() -> None:
    got = _python(FEATURES)
    assert got["config"].endswith(",-prefer-256-bit") and got["env"] == got["config"]  # children inherit it
    assert _python(FEATURES, ROBOTOM_WIDE_VECTORS="0") == {"config": None, "env": None}
    mine = "+64bit,+avx,+avx2,+fma"
    assert _python(FEATURES, NUMBA_CPU_FEATURES=mine) == {"config": mine, "env": mine}  # the user's choice
    # a process that compiled before importing robotom keeps the features it compiled with
    got = _python("from numba import njit\nnjit(lambda x: x + 1)(1)\n" + FEATURES)
    assert got == {"config": None, "env": None}


OUTPUTS = """
import hashlib, json
import numpy as np
from numba.core import config
from robotom import rollout, tangents
from robotom.controller import layer_sizes, n_params
from robotom.placement import decode, random_placements
from robotom.worlds import make_world

h = hashlib.sha256()
for env in ("car", "car-trap", "epuck"):
    world = make_world(env)
    layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
    for extra, k in ((0, 20), (0, 5), (2, 12), (1, 3)):  # plain, lagged and delayed networks
        rng = np.random.default_rng(k + extra)
        params = rng.uniform(-1.5, 1.5, (40, n_params(layers) + extra))
        scene = decode(world, random_placements(world, k, rng))
        paths = rollout.rollout(world, params, layers, scene)
        track = paths[3] + rng.normal(0.0, 0.2, paths[3].shape)
        for a in (paths, rollout.onestep_residuals(world, params, layers, scene, track),
                  *tangents.onestep_jacobian(world, params[:6], layers, scene, track),
                  *tangents.rollout_jacobian(world, params[:6], layers, scene, 30)):
            h.update(np.ascontiguousarray(a).tobytes())
print(json.dumps({"hash": h.hexdigest(), "features": config.CPU_FEATURES}))
"""


@needs_avx512
@pytest.mark.slow
def test_wide_vectors_change_no_number() -> None:
    # every kernel, bit for bit, at 256 and at 512 bits (each compiled in its own process)
    wide, narrow = _python(OUTPUTS), _python(OUTPUTS, ROBOTOM_WIDE_VECTORS="0")
    assert wide["features"].endswith(",-prefer-256-bit") and narrow["features"] is None  # two widths compiled
    assert wide["hash"] == narrow["hash"]
