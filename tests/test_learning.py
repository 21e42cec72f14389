"""Actor and observer learning actually learn."""

import numpy as np
import pytest

from robotom.actor_learning import ActorConfig, evolve_actor, learn_actor, reach_check, training_scene
from robotom.actors import observe_actor
from robotom.eea import Observer, ObserverConfig
from robotom.placement import decode, random_placements
from robotom.prediction import prediction_error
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
def test_default_actor_reaches_the_light_from_every_direction(name):
    world = make_world(name)
    ctrl, record = learn_actor(world, np.random.default_rng(0))
    check = reach_check(world, ctrl)
    assert check.reached >= (0.9 if world.trap_sensors else 1.0), record
    assert record["reach_check"]["passed"]
    if world.trap_sensors:
        assert check.trapped <= 0.25


def test_default_car_actor_curves():
    # Figure 7: the paths are not straight lines (else straight-line estimation is perfect).
    world = make_world("car")
    ctrl, _ = learn_actor(world, np.random.default_rng(0))
    scene = training_scene(world, 12)
    traj = rollout(world, ctrl.params[None], ctrl.layers, scene)[0]
    unit = scene.lights / np.linalg.norm(scene.lights, axis=1, keepdims=True)
    off_line = np.abs(traj[..., 0] * unit[:, 1:2] - traj[..., 1] * unit[:, 0:1]).max(axis=1)
    assert np.median(off_line) > 3.0  # cm away from the straight line


def test_observer_learning_reduces_trajectory_error():
    world = make_world("car")
    actor, _ = learn_actor(world, np.random.default_rng(1))
    observe = lambda scene: observe_actor(world, actor, scene)
    held = decode(world, random_placements(world, 10, np.random.default_rng(2)))
    actual = observe(held)
    obs = Observer(world, ObserverConfig(generations=600, trajectories=4))
    res = obs.run(observe, np.random.default_rng(3), heldout=(held, actual))
    assert len(res.trajectories) == 4 and res.models.shape == (5, 22)
    assert res.trace[-1] < 0.5 * res.trace[0]
    initial = obs.es.init(np.random.default_rng(3))
    before = prediction_error(rollout(world, initial.weights, obs.layers, held), actual).mean(axis=1).min()
    after = prediction_error(rollout(world, res.models[:1], obs.layers, held)[0], actual).mean()
    assert after < before
    assert res.history[-1]["heldout_best"] == pytest.approx(after)
