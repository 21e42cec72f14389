"""The actor as it lives: a body that differs from the observer's, noisy motors."""

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from robotom import pipeline
from robotom.actors import load_actor, load_callable, observe_actor
from robotom.cli import main
from robotom.config import RunConfig, embodied, scale_config
from robotom.embodiment import EmbodimentConfig, actor_world, noisy_runner, parse_body
from robotom.errors import ActorError, RobotomError
from robotom.placement import decode, random_placements
from robotom.worlds import make_world


def test_a_body_is_key_value_pairs_of_the_worlds_body_parameters():
    assert parse_body("max_speed=30, max_steering=2.5") == (("max_speed", 30.0), ("max_steering", 2.5))
    world = make_world("car")
    body = actor_world(world, EmbodimentConfig(body=parse_body("max_speed=30,sensors.angle=0.5")))
    assert body.max_speed == 30.0 and body.sensors.angle == 0.5
    assert body.max_steering == world.max_steering and body.steps == world.steps
    assert actor_world(world, EmbodimentConfig()) is world


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("max_speed", "is not KEY=VALUE"),
        ("max_speed=fast", "is not a number"),
        ("max_speed=nan", "must be finite"),
        ("max_speed=1,max_speed=2", "given more than once"),
        (",", "give KEY=VALUE pairs"),
    ],
)
def test_a_malformed_body_is_a_one_line_error(text, fragment):
    with pytest.raises(RobotomError, match=fragment):
        EmbodimentConfig(body=parse_body(text))


@pytest.mark.parametrize(
    "body, fragment",
    [
        ("axle=4", "car has no body parameter 'axle'"),
        ("steps=10", "no body parameter 'steps'"),
        ("max_speed=-3", "must be positive"),
        ("max_steering=1e300", "max_steering=1e\\+300 is more than 1000 times from car's 3"),
        ("max_speed=0.001", "more than 1000 times from car's 40"),
        ("sensors.angle=4", "within pi of the heading"),
    ],
)
def test_a_body_the_world_does_not_have_is_refused_naming_what_it_has(body, fragment):
    with pytest.raises(RobotomError, match=fragment):
        actor_world(make_world("car"), EmbodimentConfig(body=parse_body(body)))


def test_actuator_noise_is_seeded_per_scene_and_moves_the_actor(learned_actor):
    world = make_world("epuck")
    actor, _ = learned_actor("epuck")
    scene = decode(world, random_placements(world, 4, np.random.default_rng(3)))
    exact = observe_actor(world, actor, scene)
    a = noisy_runner(world, actor, 0.1, np.random.default_rng(7))(scene)
    b = noisy_runner(world, actor, 0.1, np.random.default_rng(7))
    # the same scene gets the same noise, alone or among others, in any order
    np.testing.assert_array_equal(b(scene.subset([2])), a[2:3])
    np.testing.assert_array_equal(b(scene.subset([3, 0])), a[[3, 0]])
    c = noisy_runner(world, actor, 0.1, np.random.default_rng(8))(scene)
    assert not np.array_equal(a, c)
    gap = np.linalg.norm(a[..., :2] - exact[..., :2], axis=-1)
    assert 0.05 < gap[:, -1].mean() < 20.0  # noise of a tenth of the range moves it, but it still goes to the light
    # with no noise the runner is the actor itself
    np.testing.assert_allclose(noisy_runner(world, actor, 0.0, np.random.default_rng(7))(scene), exact, atol=1e-9)


def test_noisy_motors_keep_the_actors_own_errors_and_factories_stay_fresh():
    world = make_world("car")
    scene = decode(world, random_placements(world, 2, np.random.default_rng(0)))
    lag = load_actor("robotom.braitenberg:car_seeker_lag()", world)
    a = noisy_runner(world, lag, 0.05, np.random.default_rng(1))(scene)
    b = noisy_runner(world, lag, 0.05, np.random.default_rng(1))(scene.subset([1]))
    np.testing.assert_array_equal(a[1:], b)  # state does not leak from one trajectory to the next
    # an actor's own failure is reported as its own, noise or not
    with pytest.raises(ActorError, match="helper_actors:raises"):
        noisy_runner(world, load_callable("helper_actors:raises"), 0.05, np.random.default_rng(1))(scene)


def test_the_observer_sees_the_actor_as_it_lives_and_is_judged_on_what_can_be_predicted(learned_actor):
    world = make_world("car")
    actor, _ = learned_actor("car")
    config = scale_config("smoke", "car")
    mismatched = embodied(config, actuator_noise=0.05, body="max_speed=32")
    gens = pipeline.generators(0)
    # held-out truth: the actor in its own body, without noise
    scene, held = pipeline.heldout_phase(world, actor, mismatched, gens["heldout"])
    np.testing.assert_array_equal(held, observe_actor(dataclasses.replace(world, max_speed=32.0), actor, scene))
    plain = pipeline.observe(world, actor, 0, config)
    other = pipeline.observe(world, actor, 0, mismatched)
    assert not np.array_equal(plain.eea.trajectories, other.eea.trajectories)
    again = pipeline.observe(world, actor, 0, mismatched)
    np.testing.assert_array_equal(again.eea.trajectories, other.eea.trajectories)  # seeded
    assert json.loads(json.dumps(other.report["config"]["embodiment"])) == {"actuator_noise": 0.05, "body": [["max_speed", 32.0]],
                                                                      "engine": "fast", "engine_noise": True}
    # a report's configuration reads back with the body
    back = RunConfig.from_dict(json.loads(json.dumps(other.report["config"])))
    assert back.embodiment == mismatched.embodiment


def test_the_command_line_takes_the_actor_options_and_refuses_a_bad_body(tmp_path):
    r = CliRunner().invoke(main, ["run", "--env", "car", "--scale", "smoke", "--out", str(tmp_path / "a"),
                                  "--actuator-noise", "0.02", "--actor-body", "max_steering=2.5", "--light-angles", "36"],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["config"]["embodiment"] == {"actuator_noise": 0.02, "body": [["max_steering", 2.5]],
                                                 "engine": "fast", "engine_noise": True}
    assert report["config"]["exploit"]["n_candidates"] == 36 and report["exploitation"]["light_candidates"] == 36
    r = CliRunner().invoke(main, ["observe", "--env", "epuck", "--actor", "robotom.braitenberg:epuck_seeker",
                                  "--out", str(tmp_path / "b"), "--actor-body", "max_speed=3"])
    assert r.exit_code == 2 and "epuck has no body parameter 'max_speed'" in r.stderr and "Traceback" not in r.output
    assert not (tmp_path / "b").exists()
    r = CliRunner().invoke(main, ["study", "--env", "car", "--seeds", "1", "--actuator-noise", "-1"])
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_info_lists_what_an_actor_body_may_change():
    r = CliRunner().invoke(main, ["info", "--env", "epuck", "--json"])
    assert r.exit_code == 0
    body = json.loads(r.stdout)["body_parameters"]
    assert "axle" in body and "max_wheel_speed" in body and "sensors.angle" in body
    assert "dt" not in body and "steps" not in body
