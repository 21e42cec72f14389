"""The contract every registered observer strategy keeps, a user's own included."""

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest

from robotom.actors import observe_actor
from robotom.checkpoint import Checkpoint
from robotom.config import configure, RunConfig
from robotom.eea import Observer
from robotom.errors import RobotomError
from robotom.observer_config import ObserverConfig
from robotom.placement import decode, random_placements
from robotom.rollout import bank_distance, rollout
from robotom.strategies import STRATEGIES, Bank, Strategy, get_strategy, register_strategy, strategy_names
from robotom.worlds import make_world
from robotom.worlds.base import Scene

from killing import KillAfter, Killed


@dataclass(frozen=True)
class ClimberIsland:
    weights: np.ndarray  #: (N_w,)
    fitness: float
    step: float


class HillClimb(Strategy):
    """A user's strategy: a (1 + 8) hill climber per island with a shrinking step."""

    name = "hillclimb"
    description = "a test's (1+8) hill climber"

    def island_size(self, config):
        return 1

    def init_island(self, problem, rng):
        return ClimberIsland(rng.uniform(-1, 1, problem.n_weights), np.inf, 0.5)

    def estimate(self, problem, islands, bank, budget, rng, trace=None):
        fit = problem.distance(bank)
        f0 = fit(np.stack([s.weights for s in islands]))
        islands = [ClimberIsland(s.weights, float(np.nan_to_num(f, nan=np.inf)), s.step) for s, f in zip(islands, f0)]
        for _ in range(budget):
            cand = np.concatenate([s.weights + s.step * rng.standard_normal((8, s.weights.size)) for s in islands])
            f = np.nan_to_num(fit(cand), nan=np.inf).reshape(len(islands), 8)
            out = []
            for i, s in enumerate(islands):
                j = int(np.argmin(f[i]))
                if f[i, j] < s.fitness:
                    out.append(ClimberIsland(cand[8 * i + j], float(f[i, j]), s.step * 1.2))
                else:
                    out.append(ClimberIsland(s.weights, s.fitness, s.step * 0.8))
            islands = out
            if trace is not None:
                trace.append(min(s.fitness for s in islands) / len(bank))
        return islands

    def candidates(self, island):
        return island.weights[None], np.array([island.fitness])

    def to_arrays(self, island):
        return {"weights": island.weights, "fitness": np.asarray(island.fitness), "step": np.asarray(island.step)}

    def from_arrays(self, a):
        return ClimberIsland(np.asarray(a["weights"], float), float(a["fitness"]), float(a["step"]))


register_strategy(HillClimb(), overwrite=True)

WORLD = "car"


def small_config(name):
    base = RunConfig(observer=ObserverConfig(generations=30, trajectories=3, lm_iterations=4, islands=3, n_models=3))
    return configure(base, name).observer


@pytest.fixture(scope="module")
def actor(learned_actor):
    return learned_actor(WORLD, 0)[0]


def observe_fn(actor):
    world = make_world(WORLD)
    return lambda scene: observe_actor(world, actor, scene)


def test_registry_lists_the_builtins_and_the_users_strategy():
    assert {"lm", "oe", "oe-warm", "oe-steps", "oe-eiv", "oe-pf", "oe-shrink", "paper", "islands", "restarts", "cmaes", "hillclimb"} <= set(strategy_names())
    assert strategy_names()[0] == "lm"
    assert get_strategy("hillclimb") is STRATEGIES["hillclimb"]
    with pytest.raises(RobotomError, match="unknown strategy 'nope'"):
        get_strategy("nope")
    with pytest.raises(RobotomError, match="already registered"):
        register_strategy(HillClimb())
    with pytest.raises(RobotomError, match="Strategy instance"):
        register_strategy(HillClimb)


@pytest.mark.parametrize("name", strategy_names())
def test_strategy_contract(name, actor, tmp_path):
    world = make_world(WORLD)
    cfg = small_config(name)
    strategy = get_strategy(name)
    observe = observe_fn(actor)

    # Determinism: the same seed gives the same result, bit for bit.
    a = Observer(world, cfg).run(observe, np.random.default_rng(9))
    b = Observer(world, cfg).run(observe, np.random.default_rng(9))
    np.testing.assert_array_equal(a.models, b.models)
    np.testing.assert_array_equal(a.fitness, b.fitness)
    np.testing.assert_array_equal(a.trace, b.trace)
    assert a.history == b.history
    c = Observer(world, cfg).run(observe, np.random.default_rng(10))
    assert not np.array_equal(a.models, c.models)  # and the seed matters

    # The history counts the strategy's own budget unit, cycle by cycle.
    per = cfg.budget_per_cycle()
    assert [h["trajectories"] for h in a.history] == [1, 2, 3]
    assert [h[strategy.budget_unit] for h in a.history] == [per, 2 * per, 3 * per]
    assert len(a.trace) == 3 * per

    # Ranking: the returned fitness is each model's real distance on the whole bank, best first.
    recomputed = bank_distance(world, a.models, a.layers, a.scene, a.trajectories, cfg.metric)
    np.testing.assert_allclose(a.fitness, recomputed, rtol=1e-12)
    assert np.all(np.diff(a.fitness) >= 0) and a.models.shape == (cfg.n_models, 22)

    # Learning: the best model beats the best of many fresh starts on the same bank.
    obs = Observer(world, cfg)
    rng = np.random.default_rng(0)
    fresh = np.concatenate([strategy.candidates(obs.init_island(rng))[0] for _ in range(10)])
    assert a.fitness[0] < bank_distance(world, fresh, a.layers, a.scene, a.trajectories, cfg.metric).min()

    # Checkpoint round trip of every island state: plain numeric arrays, nothing lost.
    bank = Bank(a.scene, a.trajectories)
    islands = obs.estimate([obs.init_island(rng) for _ in range(cfg.n_islands())], bank, rng, budget=2)
    for s in islands:
        arrays = strategy.to_arrays(s)
        assert all(isinstance(v, np.ndarray) and v.dtype.kind in "fiub" for v in arrays.values())
        back = strategy.to_arrays(strategy.from_arrays(arrays))
        assert back.keys() == arrays.keys()
        for k in arrays:
            np.testing.assert_array_equal(back[k], arrays[k])
        wa, fa = strategy.candidates(s)
        wb, fb = strategy.candidates(strategy.from_arrays(arrays))
        np.testing.assert_array_equal(wa, wb)
        np.testing.assert_array_equal(fa, fb)

    # Resume: a run killed after two cycles, resumed from its checkpoint with
    # another generator, ends exactly where the uninterrupted run ends.
    ckpt = tmp_path / "eea.ckpt.npz"
    with pytest.raises(Killed):
        Observer(world, cfg).run(observe, np.random.default_rng(9), [Checkpoint(ckpt), KillAfter(2)])
    assert ckpt.exists()
    resumed = Observer(world, cfg).run(observe, np.random.default_rng(12345), [Checkpoint(ckpt)])
    np.testing.assert_array_equal(resumed.models, a.models)
    np.testing.assert_array_equal(resumed.trajectories, a.trajectories)
    np.testing.assert_array_equal(resumed.trace, a.trace)
    assert resumed.history == a.history


@pytest.mark.parametrize("name", strategy_names())
def test_presets_and_costs(name):
    cfg = small_config(name)
    strategy = get_strategy(name)
    assert cfg.strategy == name
    for k, v in strategy.preset().items():
        assert getattr(cfg, k) == v
    world = make_world(WORLD)
    cost = strategy.cost(cfg, world, 22)
    assert cost > 0
    longer = configure(RunConfig(observer=cfg), trajectories=6, generations=60).observer
    assert strategy.cost(longer, world, 22) > cost


def test_oe_races_its_starts_and_halves_them_at_each_stage(actor):
    from robotom.strategies.oe import HORIZON_STAGES, race_size

    world = make_world(WORLD)
    cfg = dataclasses.replace(small_config("oe"), oe_starts=8, islands=2, n_models=2)
    obs = Observer(world, cfg)
    rng = np.random.default_rng(3)
    scene = decode(world, random_placements(world, 3, rng))
    bank = Bank(scene, observe_fn(actor)(scene))
    islands = [obs.init_island(rng) for _ in range(2)]
    assert [s.pool.shape[0] for s in islands] == [8, 8]
    sizes = []
    for _ in range(len(HORIZON_STAGES)):
        islands = obs.estimate(islands, bank, rng, budget=3)
        sizes.append([max(1, s.pool.shape[0]) for s in islands])
        for s in islands:  # the island's model is the best of its race
            if s.pool.shape[0]:
                np.testing.assert_array_equal(s.weights, s.pool[0])
    assert sizes == [[4, 4], [2, 2], [1, 1], [1, 1]]
    assert [race_size(8, p) for p in range(5)] == [8, 4, 2, 1, 1]
    # the race finds a better start than one start alone, on the same bank and budget
    single = dataclasses.replace(cfg, oe_starts=1)
    alone = Observer(world, single)
    one = [alone.init_island(np.random.default_rng(3)) for _ in range(2)]
    for _ in range(3):
        one = alone.estimate(one, bank, rng, budget=3)
    assert min(s.fitness for s in islands[:2]) <= min(s.fitness for s in one)


def test_the_ridge_falls_with_the_bank_and_counts_only_reported_frames():
    from robotom.strategies.oe import RIDGE_DECAY, RIDGE_NOISE, RIDGE_UNTIL, ridge_weight

    assert (RIDGE_DECAY, RIDGE_UNTIL, RIDGE_NOISE) == (0.5, 9, 0.5)  # the schedule the README and oe-shrink's studies give

    def bank(k, steps=20, every=1):
        traj = np.zeros((k, steps + 1, 3))
        traj[:, 1:][:, (np.arange(steps) % every) != every - 1] = np.nan  # reported every `every` steps
        return Bank(Scene.make(np.zeros((k, 2))), traj)

    assert ridge_weight(10.0, bank(1), 20) == pytest.approx(10.0 * 20 / 200)
    assert ridge_weight(10.0, bank(1), 10) == pytest.approx(10.0 * 10 / 200)  # the horizon's frames only
    assert ridge_weight(10.0, bank(1, every=4), 20) == pytest.approx(10.0 * 5 / 200)  # reported frames only
    assert ridge_weight(10.0, bank(3), 20) == pytest.approx(10.0 * RIDGE_DECAY**2 * 3 * 20 / 200)
    assert ridge_weight(10.0, bank(RIDGE_UNTIL - 1), 20) > 0
    assert ridge_weight(10.0, bank(RIDGE_UNTIL), 20) == 0.0 and ridge_weight(0.0, bank(1), 20) == 0.0
    # under a known tracking noise it scales with the noise's variance, as the actor's own output
    # error does; at the noise it was set at it is the ridge without a known noise, bit for bit
    assert ridge_weight(10.0, bank(1), 20, noise=0.1) == pytest.approx(10.0 * 20 / 200 * 0.04)
    assert ridge_weight(10.0, bank(3), 20, noise=1.0) == pytest.approx(4 * ridge_weight(10.0, bank(3), 20))
    assert ridge_weight(10.0, bank(1), 20, noise=RIDGE_NOISE) == ridge_weight(10.0, bank(1), 20)
    assert ridge_weight(10.0, bank(RIDGE_UNTIL), 20, noise=0.1) == 0.0


def test_the_ridged_residuals_jacobian_is_theirs():
    from robotom.strategies.oe import with_ridge

    a = np.random.default_rng(0).standard_normal((7, 3))
    res = lambda p: np.sin(p @ a.T)  # (P, 7)
    jac = lambda p: (res(p), np.cos(p @ a.T)[:, :, None] * a[None])
    r, j = with_ridge(res, jac, 0.3)
    p = np.random.default_rng(1).standard_normal((2, 3))
    got_r, got_j = j(p)
    np.testing.assert_array_equal(got_r, r(p))
    assert r(p).shape == (2, 10)
    np.testing.assert_allclose(np.einsum("pr,pr->p", r(p), r(p)), np.einsum("pr,pr->p", res(p), res(p)) + 0.3 * (p**2).sum(1))
    h = 1e-6
    diffs = np.stack([(r(p + h * np.eye(3)[i]) - r(p)) / h for i in range(3)], axis=-1)
    np.testing.assert_allclose(got_j, diffs, atol=1e-5)
    assert with_ridge(res, None, 0.3)[1] is None


def test_oe_shrink_keeps_the_race_small_while_the_bank_is_and_is_oe_pf_once_it_has_grown(actor):
    """``oe-shrink``'s race ends a phase with smaller weights than ``oe-pf``'s from the same islands
    on a small noisy bank, its survivors still ranked by their bank distance and its warm models
    ``oe-pf``'s; on a bank of RIDGE_UNTIL trajectories the two are the same, bit for bit."""
    from robotom.strategies.oe import RIDGE_UNTIL

    world = make_world(WORLD)
    rng = np.random.default_rng(5)
    scene = decode(world, random_placements(world, RIDGE_UNTIL, rng))
    traj = observe_fn(actor)(scene)
    traj[:, 1:, :2] += 0.5 * rng.standard_normal(traj[:, 1:, :2].shape)
    traj[:, 1:, 2] = np.nan  # positions only
    ends = {}
    for name in ("oe-pf", "oe-shrink"):
        cfg = dataclasses.replace(small_config(name), oe_starts=16, islands=2, n_models=2, track_noise=0.5)
        obs = Observer(world, cfg)
        for k in (2, RIDGE_UNTIL):
            # the same islands for both strategies, in their first phase (8 of 16 starts survive it)
            islands = [obs.init_island(np.random.default_rng(i)) for i in range(2)]
            ends[name, k] = obs.estimate(islands, Bank(scene.subset(slice(k)), traj[:k]), np.random.default_rng(0),
                                         budget=6)
    for k in (2, RIDGE_UNTIL):
        sub = scene.subset(slice(k))
        for s in ends["oe-shrink", k]:
            assert s.pool.shape[0] == 8
            d = bank_distance(world, s.pool, (2, 4, 2), sub, traj[:k], "position")
            assert np.all(np.diff(d) >= 0)  # the survivors in the order of their bank distance, not of the ridged cost
            np.testing.assert_array_equal(s.weights, s.pool[0])
            assert s.fitness == pytest.approx(d[0], rel=1e-12)
    for a, b in zip(ends["oe-pf", 2], ends["oe-shrink", 2]):  # the warm models' fits have no ridge
        np.testing.assert_array_equal(a.warm, b.warm)
    norm = {n: np.mean([np.linalg.norm(s.pool, axis=1).mean() for s in ends[n, 2]]) for n in ("oe-pf", "oe-shrink")}
    assert norm["oe-shrink"] < 0.8 * norm["oe-pf"]
    for a, b in zip(ends["oe-pf", RIDGE_UNTIL], ends["oe-shrink", RIDGE_UNTIL]):
        np.testing.assert_array_equal(a.pool, b.pool)
        np.testing.assert_array_equal(a.warm, b.warm)


def test_oe_shrinks_race_takes_the_ridge_of_the_tracking_noise_it_knows(actor, monkeypatch):
    """The race's ridge is that of the observer's ``track_noise`` (scaled by its variance: at 0.1 cm
    a 25th of the ridge at 0.5 cm), and that of 0.5 cm where the noise is not known."""
    from robotom.strategies import oe

    world = make_world(WORLD)
    rng = np.random.default_rng(5)
    scene = decode(world, random_placements(world, 2, rng))
    traj = observe_fn(actor)(scene)
    traj[:, 1:, :2] += 0.1 * rng.standard_normal(traj[:, 1:, :2].shape)
    traj[:, 1:, 2] = np.nan
    given = []
    real = oe.ridge_weight
    monkeypatch.setattr(oe, "ridge_weight", lambda *a: given.append((a[3], real(*a))) or real(*a))
    for noise in (0.1, None):
        cfg = dataclasses.replace(small_config("oe-shrink"), oe_starts=4, islands=1, n_models=1, track_noise=noise)
        obs = Observer(world, cfg)
        obs.estimate([obs.init_island(np.random.default_rng(0))], Bank(scene, traj), np.random.default_rng(0), budget=1)
    (low, lam_low), (none, lam_none) = given
    assert (low, none) == (0.1, None)
    assert lam_low == pytest.approx(lam_none / 25) and lam_none > 0


@pytest.mark.parametrize("model, state", [("lag", [0.8, 0.8]), ("delay", [2.0])], ids=["lag", "delay"])
def test_a_model_with_state_recovers_the_state_of_an_actor_that_has_it(actor, model, state):
    """A lagged actor (motor lag 0.8) and a delayed one (its readings two steps late): the class
    with that state identifies it and recovers the lag or the delay; the plain network cannot."""
    from robotom.controller import Controller, delays, lags, model_size

    world = make_world(WORLD)
    stateful = Controller(WORLD, actor.layers, np.concatenate([actor.params, state]))
    assert stateful.model == model
    observe = lambda scene: observe_actor(world, stateful, scene)
    base = RunConfig(observer=ObserverConfig(trajectories=6, lm_iterations=40))
    held = decode(world, random_placements(world, 10, np.random.default_rng(5)))
    truth = observe(held)
    err = {}
    for kind in ("network", model):
        cfg = configure(base, "lm", model=kind).observer
        res = Observer(world, cfg).run(observe, np.random.default_rng(1))
        pred = rollout(world, res.models[:1], res.layers, held)[0]
        err[kind] = float(np.linalg.norm(pred[..., :2] - truth[..., :2], axis=-1).mean())
        if kind == model:
            assert res.models.shape[1] == model_size(actor.layers, model)
            read = lags if model == "lag" else delays
            np.testing.assert_allclose(read(res.models[0], actor.layers), state, atol=0.05)
    assert err[model] < 0.5 < err["network"], err


@pytest.mark.parametrize("env, spec", [("epuck", "robotom.braitenberg:epuck_seeker"),
                                       ("epuck", "robotom.braitenberg:epuck_seeker_lag()"),
                                       ("car", "helper_actors:clipping_car")])
def test_the_clipped_network_identifies_a_hand_written_vehicle_the_arctan_network_only_approximates(env, spec):
    """``epuck_seeker`` clips its commands (``min(1, ...)``) on about half its steps: the clipped
    network (linear outputs clipped at the motors' limits) holds it with small weights and
    identifies it, with its motor lag for the lagged seeker, where the arctan network's search
    ends several times as far from it; so too a car that clips both commands, written for this
    test alone."""
    from robotom.actors import load_actor

    world = make_world(env)
    actor = load_actor(spec, world)
    factory = spec
    observe = lambda scene: observe_actor(world, actor, scene)
    base = RunConfig(observer=ObserverConfig(trajectories=6, lm_iterations=40))
    held = decode(world, random_placements(world, 10, np.random.default_rng(5)))
    truth = observe(held)
    lagged = factory.endswith("()")
    err = {}
    for kind in (("lag", "clip+lag") if lagged else ("network", "clip")):
        cfg = configure(base, "lm", model=kind).observer
        res = Observer(world, cfg).run(observe, np.random.default_rng(1))
        assert (res.layers.output == "clip") == kind.startswith("clip")
        pred = rollout(world, res.models[:1], res.layers, held)[0]
        err[kind] = float(np.linalg.norm(pred[..., :2] - truth[..., :2], axis=-1).mean())
    clipped, arctan = ("clip+lag", "lag") if lagged else ("clip", "network")
    # measured: seeker 0.058 against 0.36 cm, lagged seeker 0.048 against 0.33, the car 0.021 against 0.85
    assert err[clipped] < 0.15 and err[clipped] * 3 < err[arctan], err
