"""EEA checkpoints: resume exactly, never touch the caller's generator, refuse what does not fit."""

import numpy as np
import pytest

from robotom.actors import observe_actor
from robotom.checkpoint import Checkpoint, generator_from_dict, generator_to_dict
from robotom.eea import Observer, ProgressHook
from robotom.errors import RobotomError
from robotom.observer_config import ObserverConfig
from robotom.worlds import make_world

from killing import KillAfter, Killed


def test_a_generator_round_trips_with_its_spawn_counter():
    import json

    rng = np.random.default_rng(np.random.SeedSequence(5, spawn_key=(2, 9)))
    rng.random(3)
    rng.spawn(2)
    back = generator_from_dict(json.loads(json.dumps(generator_to_dict(rng))))
    assert back is not rng
    assert back.random() == rng.random()
    # Children spawned after the round trip are the same children.
    assert back.spawn(1)[0].random() == rng.spawn(1)[0].random()


def test_checkpointed_run_leaves_the_callers_generator_alone(tmp_path, learned_actor):
    world = make_world("car")
    actor, _ = learned_actor("car")
    observe = lambda scene: observe_actor(world, actor, scene)
    cfg = ObserverConfig(trajectories=4, lm_iterations=5)
    whole = Observer(world, cfg).run(observe, np.random.default_rng(3))
    ckpt = tmp_path / "eea.npz"
    seen = []
    with pytest.raises(Killed):
        Observer(world, cfg).run(observe, np.random.default_rng(3), [Checkpoint(ckpt), KillAfter(2)])
    rng = np.random.default_rng(12345)
    before = rng.bit_generator.state
    resumed = Observer(world, cfg).run(observe, rng, [Checkpoint(ckpt), ProgressHook(lambda p, d, t: seen.append(d))])
    assert seen == [3, 4]  # only the missing cycles ran
    assert rng.bit_generator.state == before  # the resumed loop drew from the checkpoint's generator
    np.testing.assert_array_equal(resumed.models, whole.models)
    assert resumed.cycle_best.shape == (4, 22)


def test_checkpoint_from_another_configuration_is_refused(tmp_path, learned_actor):
    world = make_world("epuck")
    actor, _ = learned_actor("epuck")
    observe = lambda scene: observe_actor(world, actor, scene)
    ckpt = tmp_path / "eea.npz"
    Observer(world, ObserverConfig(generations=20, trajectories=2)).run(observe, np.random.default_rng(0), [Checkpoint(ckpt)])
    with pytest.raises(RobotomError, match="another world, actor or configuration"):
        Observer(world, ObserverConfig(generations=40, trajectories=2)).run(observe, np.random.default_rng(0), [Checkpoint(ckpt)])
    ckpt.write_bytes(b"garbage")
    with pytest.raises(RobotomError, match="unreadable"):
        Observer(world, ObserverConfig(generations=20, trajectories=2)).run(observe, np.random.default_rng(0), [Checkpoint(ckpt)])




def test_a_checkpoint_of_an_actor_that_lived_otherwise_is_refused(tmp_path):
    """How and where the actor lives decides the bank: a checkpoint made with other actor settings
    (actuator noise here; --world, --actor-body likewise) is refused, not resumed into a mix."""
    from robotom import pipeline
    from robotom.actors import load_actor
    from robotom.config import embodied, scale_config
    from robotom.errors import RobotomError
    from robotom.worlds import make_world

    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker", world)
    config = scale_config("smoke", "car")
    ckpt = tmp_path / "eea.ckpt.npz"
    pipeline.observe(world, actor, 0, config, checkpoint=ckpt)
    assert ckpt.exists()
    pipeline.observe(world, actor, 0, config, checkpoint=ckpt)  # the same settings resume
    with pytest.raises(RobotomError, match="another world, actor or configuration"):
        pipeline.observe(world, actor, 0, embodied(config, actuator_noise=0.05), checkpoint=ckpt)


def test_a_checkpoint_of_another_actor_is_refused(tmp_path):
    """The bank in a checkpoint is one actor's: resuming it with another actor (another
    callable, or a network with other weights) is refused, not resumed into a bank of two."""
    from robotom import pipeline
    from robotom.actors import load_actor
    from robotom.config import scale_config
    from robotom.controller import Controller, layer_sizes, n_params
    from robotom.errors import RobotomError
    from robotom.worlds import make_world

    world = make_world("car")
    config = scale_config("smoke", "car")
    ckpt = tmp_path / "eea.ckpt.npz"
    pipeline.observe(world, load_actor("robotom.braitenberg:car_seeker", world), 0, config, checkpoint=ckpt)
    with pytest.raises(RobotomError, match="another world, actor or configuration"):
        pipeline.observe(world, load_actor("robotom.braitenberg:car_curving", world), 0, config, checkpoint=ckpt)
    layers = layer_sizes(2, (4,), 2)
    w = np.random.default_rng(0).normal(0, 1, n_params(layers))
    ckpt.unlink()
    pipeline.observe(world, Controller("car", layers, w), 0, config, checkpoint=ckpt)
    pipeline.observe(world, Controller("car", layers, w.copy()), 0, config, checkpoint=ckpt)  # the same weights resume
    with pytest.raises(RobotomError, match="another world, actor or configuration"):
        pipeline.observe(world, Controller("car", layers, w + 1e-12), 0, config, checkpoint=ckpt)


def test_a_checkpoint_left_by_other_code_is_refused_not_resumed(tmp_path, monkeypatch):
    """A run killed, robotom upgraded or edited, the same command again: the checkpoint's first
    cycles were made by other code, so resuming from it would mix two observers into one run."""
    from robotom import pipeline
    from robotom.actors import load_actor
    from robotom.config import scale_config
    from robotom.errors import RobotomError
    from robotom.provenance import code_digest
    from robotom.worlds import make_world

    world = make_world("car")
    config = scale_config("smoke", "car")
    actor = load_actor("robotom.braitenberg:car_seeker", world)
    ckpt = tmp_path / "eea.ckpt.npz"
    first = pipeline.observe(world, actor, 0, config, checkpoint=ckpt)
    assert first.report["code"] == code_digest()
    again = pipeline.observe(world, actor, 0, config, checkpoint=ckpt)  # the same code resumes
    assert again.report["heldout"] == first.report["heldout"]
    monkeypatch.setattr(pipeline, "code_digest", lambda: "0" * 32)
    with pytest.raises(RobotomError, match="or by other robotom code; delete it to start afresh"):
        pipeline.observe(world, actor, 0, config, checkpoint=ckpt)
