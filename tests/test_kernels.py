"""The Numba kernel agrees with the NumPy reference for every world."""

import dataclasses

import numpy as np
import pytest

from robotom.controller import layer_sizes, n_params
from robotom.rollout import (
    bank_distance,
    distance,
    distance_reference,
    onestep_residuals,
    onestep_residuals_reference,
    rollout,
    rollout_reference,
)
from robotom.worlds import WORLDS, CarWorld, Scene, make_world

# Stated tolerance. One step of kernel and reference agrees to 1e-12 (cm,
# rad): the same physics, only the order of floating-point operations
# differs. Over a whole trajectory the pairs agree to 1e-9, except where a
# random controller sits at a marginal equilibrium (a car stopped exactly
# where its speed output crosses zero), which amplifies a 1e-17 difference;
# at most 10 % of random pairs may do so.
STEP_TOL = 1e-12
TOL = 1e-9


def random_case(world, rng, hidden=(4,), p=6, k=5):
    layers = layer_sizes(world.n_inputs, hidden, world.n_outputs)
    params = rng.normal(0, 2.0, (p, n_params(layers)))
    ang = rng.uniform(0, 2 * np.pi, k)
    lights = rng.uniform(20, 70, k)[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    traps = rng.uniform(5, 40, k)[:, None] * np.c_[np.cos(ang + 0.4), np.sin(ang + 0.4)]
    starts = np.c_[rng.uniform(-5, 5, (k, 2)), rng.uniform(-np.pi, np.pi, k)]
    return layers, params, Scene.make(lights, traps, starts)


@pytest.mark.parametrize("name", sorted(WORLDS))
@pytest.mark.parametrize("hidden", [(), (4,), (3, 5)])
def test_kernel_matches_reference(name, hidden):
    world = make_world(name)
    rng = np.random.default_rng(1)
    layers, params, scene = random_case(world, rng, hidden, p=10, k=10)
    one_fast = rollout(world, params, layers, scene, steps=1)
    one_slow = rollout_reference(world, params, layers, scene, steps=1)
    np.testing.assert_allclose(one_fast, one_slow, rtol=0, atol=STEP_TOL)
    fast = rollout(world, params, layers, scene)
    slow = rollout_reference(world, params, layers, scene)
    assert fast.shape == (10, 10, world.steps + 1, 3)
    agree = np.abs(fast - slow).max(axis=(2, 3)) < TOL
    assert agree.mean() >= 0.9, np.abs(fast - slow).max(axis=(2, 3))
    # The paths are not trivial: they move.
    assert np.abs(fast[..., -1, :2] - fast[..., 0, :2]).max() > 1.0


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_onestep_kernel_matches_reference_and_is_zero_for_the_generating_network(name):
    world = make_world(name)
    rng = np.random.default_rng(3)
    layers, params, scene = random_case(world, rng, p=8, k=6)
    traj = rollout(world, params[:1], layers, scene)[0]
    fast = onestep_residuals(world, params, layers, scene, traj)
    slow = onestep_residuals_reference(world, params, layers, scene, traj)
    assert fast.shape == (8, 6, world.steps, 3)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=STEP_TOL * 100)
    # The network that made the trajectories predicts every next pose.
    assert np.abs(fast[0]).max() < 1e-9
    assert np.abs(fast[1:]).max() > 1.0
    onestep = bank_distance(world, params, layers, scene, traj, "onestep")
    np.testing.assert_allclose(onestep, np.abs(fast).sum(axis=(1, 2, 3)))
    assert onestep[0] < 1e-6 < onestep[1:].min()


def test_onestep_heading_residual_wraps_around():
    world = make_world("car")
    rng = np.random.default_rng(4)
    layers, params, scene = random_case(world, rng, p=1, k=2)
    traj = rollout(world, params, layers, scene)[0]
    turned = traj.copy()
    turned[..., 2] += 2 * np.pi  # the same headings, one turn on
    np.testing.assert_allclose(onestep_residuals(world, params, layers, scene, turned), 0.0, atol=1e-9)


@pytest.mark.parametrize("metric", ["delta", "position"])
def test_distance_kernel_matches_reference(metric):
    world = make_world("car")
    rng = np.random.default_rng(2)
    layers, params, scene = random_case(world, rng)
    model = rollout(world, params, layers, scene)
    actor = model[0] + rng.normal(0, 0.5, model[0].shape)
    np.testing.assert_allclose(distance(model, actor, metric), distance_reference(model, actor, metric), rtol=1e-12)


def test_delta_distance_is_the_papers_figure_3():
    # One scene, two steps: the model moves (1, 0) then (1, 1); the actor (0, 0) then (1, 0).
    model = np.array([[[[0, 0, 0], [1, 0, 0], [2, 1, 0]]]], dtype=float)
    actor = np.array([[[0, 0, 0], [0, 0, 0], [1, 0, 0]]], dtype=float)
    assert distance(model, actor, "delta")[0] == pytest.approx(1 + 0 + 0 + 1)
    assert distance(model, actor, "position")[0] == pytest.approx(1 + np.hypot(1, 1))


@dataclasses.dataclass(frozen=True)
class SlowCar(CarWorld):
    """A user's world with no kernel: runs on the reference path."""

    kernel_body = None


def test_world_without_kernel_uses_reference_path():
    world = SlowCar()
    assert world.kernel_spec() is None
    rng = np.random.default_rng(3)
    layers, params, scene = random_case(make_world("car"), rng)
    slow = rollout(world, params, layers, scene)
    fast = rollout(make_world("car"), params, layers, scene)
    assert (np.abs(fast - slow).max(axis=(2, 3)) < TOL).mean() >= 0.9
