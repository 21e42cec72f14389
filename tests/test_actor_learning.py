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


def test_the_first_passing_attempt_is_the_actor_even_if_a_failed_one_scored_higher(monkeypatch):
    # In the trap world a failed attempt (reached 1.0, trapped 0.3: score 0.7) can outscore
    # a passing one (reached 0.9, trapped 0.25: score 0.65); the passing one is the actor.
    import robotom.actor_learning as al
    from robotom.worlds import make_world

    checks = iter([al.ReachCheck(1.0, 0.3, 1.0, trap_world=True), al.ReachCheck(0.9, 0.25, 2.0, trap_world=True),
                   al.ReachCheck(1.0, 0.0, 0.5, trap_world=True)])
    made = iter(range(10))
    monkeypatch.setattr(al, "evolve_actor", lambda world, rng, config, progress=None: (next(made), np.zeros(1)))
    monkeypatch.setattr(al, "reach_check", lambda world, ctrl, config: next(checks))
    actor, record = al.learn_actor(make_world("car-trap"), np.random.default_rng(0), al.ActorConfig(attempts=5))
    assert actor == 1 and record["attempts"] == 2 and record["reach_check"]["passed"] is True


def test_when_no_attempt_passes_the_best_scoring_is_kept_and_said_not_to_pass(monkeypatch):
    import robotom.actor_learning as al
    from robotom.worlds import make_world

    checks = iter([al.ReachCheck(0.5, 0.0, 9.0), al.ReachCheck(0.8, 0.0, 4.0), al.ReachCheck(0.6, 0.0, 6.0)])
    made = iter(range(10))
    monkeypatch.setattr(al, "evolve_actor", lambda world, rng, config, progress=None: (next(made), np.zeros(1)))
    monkeypatch.setattr(al, "reach_check", lambda world, ctrl, config: next(checks))
    actor, record = al.learn_actor(make_world("car"), np.random.default_rng(0), al.ActorConfig(attempts=3))
    assert actor == 1 and record["attempts"] == 3 and record["reach_check"]["passed"] is False
