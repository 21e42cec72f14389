"""Actors given as controller files or MODULE:NAME: loaded, checked, run; the observer sees only poses."""

import numpy as np
import pytest

from robotom.actors import CallableActor, load_actor, observe_actor
from robotom.controller import Controller
from robotom.errors import ActorError
from robotom.worlds import Scene, make_world


def test_a_controller_file_and_a_callable_load_and_run(tmp_path, learned_actor):
    world = make_world("car")
    ctrl, _ = learned_actor("car")
    ctrl.save(tmp_path / "actor.json")
    loaded = load_actor(str(tmp_path / "actor.json"), world)
    assert isinstance(loaded, Controller)
    scene = Scene.make([[40.0, 10.0]])
    np.testing.assert_array_equal(observe_actor(world, loaded, scene), observe_actor(world, ctrl, scene))
    seeker = load_actor("helper_actors:seeker", world)
    assert isinstance(seeker, CallableActor) and seeker.name == "helper_actors:seeker"
    traj = observe_actor(world, seeker, scene)
    assert traj.shape == (1, world.steps + 1, 3)
    # It drives towards the light.
    assert np.linalg.norm(traj[0, -1, :2] - [40, 10]) < np.linalg.norm(traj[0, 0, :2] - [40, 10]) - 10


@pytest.mark.parametrize(
    "spec, message",
    [
        ("helper_actors:raises", "raised RuntimeError: motor driver failure"),
        ("helper_actors:wrong_shape", "returned 3 values, expected 2"),
        ("helper_actors:returns_nan", "non-finite"),
        ("helper_actors:not_callable", "is not callable"),
        ("helper_actors:missing", "has no attribute"),
    ],
)
def test_a_misbehaving_actor_is_named_in_one_line(spec, message):
    with pytest.raises(ActorError, match=message) as info:
        load_actor(spec, make_world("car"))
    assert "\n" not in str(info.value)


def test_an_actor_failing_mid_trajectory_is_caught_by_the_world():
    world = make_world("car")
    actor = load_actor("helper_actors:late_nan", world)  # passes the probe
    with pytest.raises(ActorError, match="non-finite"):
        observe_actor(world, actor, Scene.make([[40.0, 0.0]]))
