"""EEA: observer learning learns, exploration chooses informative lights, hooks and checkpoints."""

import sys

import numpy as np
import pytest

from robotom.actors import observe_actor

from robotom.eea import HeldoutHook, Observer
from robotom.errors import RobotomError
from robotom.observer_config import ObserverConfig
from robotom.strategies import Bank
from robotom.placement import decode, placement_dim, random_placements
from robotom.prediction import prediction_error
from robotom.rollout import rollout
from robotom.worlds import make_world


@pytest.mark.parametrize("name", ["car", "car-trap"])
def test_exploration_finds_more_disagreement_than_random_lights(name, learned_actor):
    world = make_world(name)
    obs = Observer(world, ObserverConfig(strategy="restarts"))
    rng = np.random.default_rng(0)
    # Five different, partly trained models (one ES population).
    actor, _ = learned_actor(name, 1)
    scene = decode(world, random_placements(world, 2, rng))
    traj = observe_actor(world, actor, scene)
    states = obs.estimate([obs.init_island(rng)], Bank(scene, traj), rng, budget=30)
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
    models = np.random.default_rng(0).uniform(-4, 4, (5, 22))
    u1, _ = obs.explore(models, np.random.default_rng(7))
    u2 = random_placements(world, 1, np.random.default_rng(7))[0]
    np.testing.assert_array_equal(u1, u2)

@pytest.mark.parametrize(
    "kw, msg",
    [
        ({"metric": "l2"}, "unknown metric"),
        ({"exploration": "x"}, "unknown exploration"),
        ({"n_models": 101}, "n_models"),
        ({"n_models": 6}, "n_models"),  # lm: five islands of one model
        ({"strategy": "x"}, "unknown strategy"),
        ({"trajectories": 0}, "trajectories"),
        ({"islands": 0}, "islands"),
        ({"hidden": (0,)}, "hidden"),
    ],
)
def test_bad_observer_config_fails_when_built(kw, msg):
    with pytest.raises(RobotomError, match=msg):
        ObserverConfig(**kw)

def test_heldout_hook_records_the_best_models_error_per_cycle(learned_actor):
    world = make_world("epuck")
    actor, _ = learned_actor("epuck")
    observe = lambda scene: observe_actor(world, actor, scene)
    held = decode(world, random_placements(world, 5, np.random.default_rng(1)))
    actual = observe(held)
    cfg = ObserverConfig(trajectories=3, lm_iterations=10)
    res = Observer(world, cfg).run(observe, np.random.default_rng(2), [HeldoutHook(held, actual)])
    errs = [h["heldout_best"] for h in res.history]
    pred = rollout(world, res.cycle_best, res.layers, held)
    assert errs == pytest.approx([prediction_error(p, actual).mean() for p in pred], rel=1e-12)
    # Without the hook the loop knows nothing of held-out lights.
    assert "heldout_best" not in Observer(world, cfg).run(observe, np.random.default_rng(2)).history[0]

def test_lm_strategy_identifies_a_learned_trap_sensing_actor(learned_actor):
    # The default observer on a budget of seconds: its best model predicts
    # the actor's paths on lights it never saw to within 2 % of their extent.
    world = make_world("car-trap")
    actor, _ = learned_actor("car-trap")
    observe = lambda scene: observe_actor(world, actor, scene)
    held = decode(world, random_placements(world, 10, np.random.default_rng(1)))
    actual = observe(held)
    extent = np.linalg.norm(actual[..., :2], axis=-1).max(axis=1).mean()
    res = Observer(world, ObserverConfig(trajectories=8, lm_iterations=30)).run(observe, np.random.default_rng(2))
    errs = [prediction_error(rollout(world, m[None], res.layers, held)[0], actual).mean() for m in res.models]
    assert errs[0] < 0.02 * extent
    # more than one island (independent random starts) identifies the actor
    assert sum(e < 0.02 * extent for e in errs) >= 2

def test_cmaes_strategy_without_pycma_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "cma", None)  # import cma now raises ImportError
    with pytest.raises(RobotomError, match=r"pip install 'robotom\[cma\]'"):
        ObserverConfig(strategy="cmaes")  # when the configuration is built, before any work
    from robotom.cli import main
    from click.testing import CliRunner

    r = CliRunner().invoke(main, ["observe", "--env", "car", "--actor", "helper_actors:seeker", "--strategy", "cmaes", "--out", "x"])
    assert r.exit_code == 2 and "pip install 'robotom[cma]'" in r.output and "Traceback" not in r.output

def test_observer_learning_reduces_trajectory_error(learned_actor):
    world = make_world("car")
    actor, _ = learned_actor("car", 1)
    observe = lambda scene: observe_actor(world, actor, scene)
    held = decode(world, random_placements(world, 10, np.random.default_rng(2)))
    actual = observe(held)
    obs = Observer(world, ObserverConfig(generations=600, trajectories=4))
    res = obs.run(observe, np.random.default_rng(3), [HeldoutHook(held, actual)])
    assert len(res.trajectories) == 4 and res.models.shape == (5, 22)
    assert res.trace[-1] < 0.5 * res.trace[0]
    rng = np.random.default_rng(3)
    initial = np.concatenate([obs.strategy.candidates(obs.init_island(rng))[0] for _ in range(20)])
    before = prediction_error(rollout(world, initial, obs.layers, held), actual).mean(axis=1).min()
    after = prediction_error(rollout(world, res.models[:1], obs.layers, held)[0], actual).mean()
    assert after < before
    assert res.history[-1]["heldout_best"] == pytest.approx(after)
