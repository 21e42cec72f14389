"""Actor learning (Section 3.1) actually learns: the actor reaches the light, along curving paths."""

import numpy as np
import pytest

from robotom.actor_learning import ActorConfig, evolve_actor, reach_check, training_scene
from robotom.rollout import rollout
from robotom.worlds import make_world


@pytest.mark.parametrize("name", ["car", "car-trap", "epuck"])
def test_actor_learning_reduces_distance_to_light(name):
    world = make_world(name)
    ctrl, history = evolve_actor(world, np.random.default_rng(0), ActorConfig())
    assert len(history) == 50
    assert history[-1] < 0.8 * history[0]
    assert np.all(np.diff(history) <= 0)  # elitist: the best never gets worse


@pytest.mark.parametrize("name", ["car", "car-trap", "epuck"])
def test_default_actor_reaches_the_light_from_every_direction(name, learned_actor):
    world = make_world(name)
    ctrl, record = learned_actor(name)  # learn_actor(world, default_rng(0))
    check = reach_check(world, ctrl)
    assert check.reached >= (0.9 if world.trap_sensors else 1.0), record
    assert record["reach_check"]["passed"]
    if world.trap_sensors:
        assert check.trapped <= 0.25


def test_default_car_actor_curves(learned_actor):
    # Figure 7: the paths are not straight lines (else straight-line estimation is perfect).
    world = make_world("car")
    ctrl, _ = learned_actor("car")
    scene = training_scene(world, 12)
    traj = rollout(world, ctrl.params[None], ctrl.layers, scene)[0]
    unit = scene.lights / np.linalg.norm(scene.lights, axis=1, keepdims=True)
    off_line = np.abs(traj[..., 0] * unit[:, 1:2] - traj[..., 1] * unit[:, 0:1]).max(axis=1)
    assert np.median(off_line) > 3.0  # cm away from the straight line
