"""Exploration chooses informative lights; EEA returns what it promises."""

import dataclasses
import sys

import numpy as np
import pytest

from robotom.actor_learning import learn_actor
from robotom.actors import observe_actor
from robotom.eea import Observer, ObserverConfig, strategy_preset
from robotom.errors import RobotomError
from robotom.placement import decode, placement_dim, random_placements
from robotom.worlds import make_world


@pytest.mark.parametrize("name", ["car", "car-trap"])
def test_exploration_finds_more_disagreement_than_random_lights(name):
    world = make_world(name)
    obs = Observer(world, ObserverConfig(strategy="restarts"))
    rng = np.random.default_rng(0)
    # Five different, partly trained models (one ES population).
    actor, _ = learn_actor(world, np.random.default_rng(1))
    scene = decode(world, random_placements(world, 2, rng))
    traj = observe_actor(world, actor, scene)
    states = obs.estimate([obs.es.init(rng)], scene, traj, 30, rng)
    models, _ = obs.top_models(states)
    u, dis = obs.explore(models, rng)
    assert u.shape == (placement_dim(world),)
    assert dis == pytest.approx(obs.disagreement(models, u[None])[0])
    rand = obs.disagreement(models, random_placements(world, 200, np.random.default_rng(5)))
    assert dis > np.quantile(rand, 0.9)
    assert dis > 1.5 * rand.mean()


def test_random_exploration_is_the_passive_baseline():
    world = make_world("car")
    obs = Observer(world, ObserverConfig(exploration="random"))
    models = obs.es.init(np.random.default_rng(0)).weights[:5] * 20
    u1, _ = obs.explore(models, np.random.default_rng(7))
    u2 = random_placements(world, 1, np.random.default_rng(7))[0]
    np.testing.assert_array_equal(u1, u2)


def test_placements_decode_inside_the_allowed_ranges():
    world = make_world("car-trap")
    u = np.random.default_rng(0).normal(0.5, 2.0, (500, 4))
    sc = decode(world, u)
    r = np.linalg.norm(sc.lights, axis=1)
    lo, hi = world.light_distance_range
    assert r.min() >= lo - 1e-9 and r.max() <= hi + 1e-9
    rt = np.linalg.norm(sc.traps, axis=1)
    assert rt.min() >= 0.5 * world.trap_distance - 1e-9 and rt.max() <= 1.5 * world.trap_distance + 1e-9


@pytest.mark.parametrize("strategy", ["lm", "paper", "islands", "restarts", "cmaes"])
def test_eea_is_deterministic_and_returns_five_models(strategy):
    world = make_world("epuck")
    actor, _ = learn_actor(world, np.random.default_rng(0))
    observe = lambda scene: observe_actor(world, actor, scene)
    cfg = dataclasses.replace(ObserverConfig(generations=60, trajectories=3, lm_iterations=5), **strategy_preset(strategy))
    a = Observer(world, cfg).run(observe, np.random.default_rng(9))
    b = Observer(world, cfg).run(observe, np.random.default_rng(9))
    np.testing.assert_array_equal(a.models, b.models)
    assert a.models.shape[0] == 5 and np.all(np.diff(a.fitness) >= 0)
    assert len(a.history) == 3 and [h["trajectories"] for h in a.history] == [1, 2, 3]


@pytest.mark.parametrize(
    "kw, msg",
    [({"metric": "l2"}, "unknown metric"), ({"exploration": "x"}, "unknown exploration"), ({"n_models": 101}, "n_models"), ({"strategy": "x"}, "unknown strategy")],
)
def test_bad_observer_config(kw, msg):
    with pytest.raises(RobotomError, match=msg):
        Observer(make_world("car"), ObserverConfig(**kw))


class Killed(Exception):
    pass


@pytest.mark.parametrize("strategy", ["lm", "restarts", "cmaes"])
def test_checkpointed_eea_killed_part_way_resumes_to_the_same_result(tmp_path, strategy):
    world = make_world("car")
    actor, _ = learn_actor(world, np.random.default_rng(0))
    observe = lambda scene: observe_actor(world, actor, scene)
    cfg = ObserverConfig(generations=60, trajectories=4, lm_iterations=5, strategy=strategy)
    whole = Observer(world, cfg).run(observe, np.random.default_rng(3))

    def kill_after_two(phase, done, total):
        if done == 2:
            raise Killed

    ckpt = tmp_path / "eea.npz"
    with pytest.raises(Killed):
        Observer(world, cfg).run(observe, np.random.default_rng(3), kill_after_two, checkpoint=ckpt)
    assert ckpt.exists()
    seen = []
    # The generator passed on resume is overwritten by the saved one.
    resumed = Observer(world, cfg).run(observe, np.random.default_rng(12345), lambda p, d, t: seen.append(d), checkpoint=ckpt)
    assert seen == [3, 4]  # only the missing cycles ran
    np.testing.assert_array_equal(resumed.models, whole.models)
    np.testing.assert_array_equal(resumed.trajectories, whole.trajectories)
    np.testing.assert_array_equal(resumed.trace, whole.trace)
    assert resumed.history == whole.history
    assert resumed.cycle_best.shape == (4, 22)


def test_checkpoint_from_another_configuration_is_refused(tmp_path):
    world = make_world("epuck")
    actor, _ = learn_actor(world, np.random.default_rng(0))
    observe = lambda scene: observe_actor(world, actor, scene)
    ckpt = tmp_path / "eea.npz"
    Observer(world, ObserverConfig(generations=20, trajectories=2)).run(observe, np.random.default_rng(0), checkpoint=ckpt)
    with pytest.raises(RobotomError, match="another world or configuration"):
        Observer(world, ObserverConfig(generations=40, trajectories=2)).run(observe, np.random.default_rng(0), checkpoint=ckpt)
    ckpt.write_bytes(b"garbage")
    with pytest.raises(RobotomError, match="unreadable"):
        Observer(world, ObserverConfig(generations=20, trajectories=2)).run(observe, np.random.default_rng(0), checkpoint=ckpt)


def test_lm_strategy_identifies_a_learned_trap_sensing_actor():
    # The default observer on a budget of seconds: its best model predicts
    # the actor's paths on lights it never saw to within 2 % of their extent.
    world = make_world("car-trap")
    actor, _ = learn_actor(world, np.random.default_rng(0))
    observe = lambda scene: observe_actor(world, actor, scene)
    held = decode(world, random_placements(world, 10, np.random.default_rng(1)))
    actual = observe(held)
    extent = np.linalg.norm(actual[..., :2], axis=-1).max(axis=1).mean()
    res = Observer(world, ObserverConfig(trajectories=8, lm_iterations=30)).run(observe, np.random.default_rng(2))
    from robotom.prediction import prediction_error
    from robotom.rollout import rollout

    err = prediction_error(rollout(world, res.models[:1], res.layers, held)[0], actual).mean()
    assert err < 0.02 * extent
    assert res.members.size >= 2  # genuinely different models, each fitting the bank


def test_cmaes_strategy_without_pycma_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "cma", None)  # import cma now raises ImportError
    with pytest.raises(RobotomError, match=r"pip install 'robotom\[cma\]'"):
        ObserverConfig(strategy="cmaes").validate()  # before any work
    world = make_world("car")
    with pytest.raises(RobotomError, match=r"pip install 'robotom\[cma\]'"):
        Observer(world, ObserverConfig(strategy="cmaes", trajectories=2)).run(
            lambda s: observe_actor(world, lambda x: [0.5, 0.0], s), np.random.default_rng(0)
        )
