"""Exploration chooses informative lights; EEA returns what it promises."""

import numpy as np
import pytest

from robotom.actor_learning import learn_actor
from robotom.actors import observe_actor
from robotom.eea import Observer, ObserverConfig
from robotom.errors import RobotomError
from robotom.placement import decode, placement_dim, random_placements
from robotom.worlds import make_world


@pytest.mark.parametrize("name", ["car", "car-trap"])
def test_exploration_finds_more_disagreement_than_random_lights(name):
    world = make_world(name)
    obs = Observer(world, ObserverConfig())
    rng = np.random.default_rng(0)
    # Five different, partly trained models.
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


def test_eea_is_deterministic_and_returns_five_models():
    world = make_world("epuck")
    actor, _ = learn_actor(world, np.random.default_rng(0))
    observe = lambda scene: observe_actor(world, actor, scene)
    cfg = ObserverConfig(generations=60, trajectories=3)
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


def test_checkpointed_eea_killed_part_way_resumes_to_the_same_result(tmp_path):
    world = make_world("car")
    actor, _ = learn_actor(world, np.random.default_rng(0))
    observe = lambda scene: observe_actor(world, actor, scene)
    cfg = ObserverConfig(generations=60, trajectories=4)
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
