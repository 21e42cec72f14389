"""The kernels' threads wait passively unless the user chose otherwise (src/robotom/threads.py)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = ("import os, numpy as np, robotom.kernels\n"
         "from robotom.rollout import rollout\n"
         "from robotom.worlds import make_world\n"
         "from robotom.placement import decode, random_placements\n"
         "world = make_world('car')\n"
         "scene = decode(world, random_placements(world, 2, np.random.default_rng(0)))\n"
         "rollout(world, np.zeros((3, 22)), (2, 4, 2), scene)\n"  # a parallel launch: libgomp is loaded now
         "print(os.environ.get('OMP_WAIT_POLICY'), os.environ.get('GOMP_SPINCOUNT'))\n")


def _probe(**env: str) -> str:
    base = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**base, **env}, capture_output=True, text=True, check=True)
    return out.stdout.strip()


@pytest.mark.parametrize("env, seen", [
    ({}, "PASSIVE None"),  # robotom's choice, set before the first parallel launch
    ({"OMP_WAIT_POLICY": "ACTIVE"}, "ACTIVE None"),  # the user's choice stands
    ({"GOMP_SPINCOUNT": "1000"}, "None 1000"),  # so does a spin count: no policy is added to it
])
def test_the_kernels_threads_wait_passively_unless_the_user_chose(env, seen):
    assert _probe(**env) == seen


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
