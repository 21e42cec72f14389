"""The kernels' threads wait passively unless the user chose otherwise (src/robotom/threads.py)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = ("import os, numba, numpy as np, robotom.kernels\n"
         "from robotom.rollout import rollout\n"
         "from robotom.worlds import make_world\n"
         "from robotom.placement import decode, random_placements\n"
         "world = make_world('car')\n"
         "scene = decode(world, random_placements(world, 2, np.random.default_rng(0)))\n"
         "rollout(world, np.zeros((3, 22)), (2, 4, 2), scene)\n"  # a parallel launch: the threading layer is loaded now
         "print(os.environ.get('OMP_WAIT_POLICY'), os.environ.get('GOMP_SPINCOUNT'), numba.threading_layer())\n")


def _probe(**env: str) -> tuple[str, str, str]:
    """What the environment holds after a kernel launch, the threading layer, and what OpenMP said
    its wait policy was when it was loaded (``OMP_DISPLAY_ENV``: its settings on stderr)."""
    base = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT", "OMP_DISPLAY_ENV")}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**base, "OMP_DISPLAY_ENV": "TRUE", **env},
                         capture_output=True, text=True, check=True)
    policy, spin, layer = out.stdout.split()
    return f"{policy} {spin}", layer, out.stderr


@pytest.mark.parametrize("env, seen, loaded", [
    ({}, "PASSIVE None", "PASSIVE"),  # robotom's choice, made before OpenMP was loaded
    ({"OMP_WAIT_POLICY": "ACTIVE"}, "ACTIVE None", "ACTIVE"),  # the user's choice stands
    ({"GOMP_SPINCOUNT": "300000"}, "None 300000", None),  # so does a spin count: no policy is added to it
])
def test_the_kernels_threads_wait_passively_unless_the_user_chose(env, seen, loaded):
    environ, layer, stderr = _probe(**env)
    assert environ == seen
    if loaded is not None and layer == "omp":  # under TBB or the workqueue there is no OpenMP to ask
        assert f"OMP_WAIT_POLICY = '{loaded}'" in stderr


def test_configure_is_idempotent_and_returns_what_it_set(monkeypatch):
    from robotom import threads

    monkeypatch.setattr(threads, "_configured", None)
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    monkeypatch.delenv("GOMP_SPINCOUNT", raising=False)
    assert threads.configure() == "PASSIVE" and os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
    assert threads.configure() == "PASSIVE"
    monkeypatch.setattr(threads, "_configured", None)
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    assert threads.configure() is None and os.environ["OMP_WAIT_POLICY"] == "ACTIVE"
