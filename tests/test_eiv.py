"""Errors in variables: weights and poses fitted together (src/robotom/eiv.py, ``oe-eiv``)."""

import dataclasses

import numpy as np
import pytest

from robotom import eiv, pipeline
from robotom.actors import observe_actor
from robotom.config import ObserverConfig, RunConfig, configure
from robotom.errors import RobotomError
from robotom.lm import lm_iterate
from robotom.observation import ObservationConfig, observe_track
from robotom.placement import decode, random_placements
from robotom.prediction import prediction_error
from robotom.rollout import rollout
from robotom.smoothing import STEP_HALF_WINDOW, smooth_track, step_headings
from robotom.strategies import Bank, Problem, get_strategy
from robotom.strategies.lm import onestep_residual_fn
from robotom.strategies.oe_warm import carried_poses
from robotom.worlds import make_world
from robotom.worlds.car import CarWorld


def test_block_elimination_agrees_with_a_dense_solve():
    rng = np.random.default_rng(0)
    lead, n_t, m = (2, 3), 9, 5
    g = rng.normal(size=(*lead, n_t, 3, 3))
    diag = g @ np.swapaxes(g, -1, -2) + 3.0 * np.eye(3)
    upper = 0.5 * rng.normal(size=(*lead, n_t - 1, 3, 3))
    rhs = rng.normal(size=(*lead, n_t, 3, m))
    got = eiv.block_tridiagonal_solve(diag, upper, rhs)
    np.testing.assert_allclose(got, eiv.block_tridiagonal_solve_reference(diag, upper, rhs), rtol=1e-10, atol=1e-12)
    # and it is a solution: A x = rhs, A applied block by block
    back = diag @ got
    back[..., :-1, :, :] += upper @ got[..., 1:, :, :]
    back[..., 1:, :, :] += np.swapaxes(upper, -1, -2) @ got[..., :-1, :, :]
    np.testing.assert_allclose(back, rhs, atol=1e-10)


def film(world, actor):
    """``actor`` filmed from above (positions only, 0.5 cm of noise) on six lights: the world, the
    actor, the scene, its exact poses, the track, a reconstruction from it, and ten held-out
    lights with the actor's paths there."""
    rng = np.random.default_rng(5)
    scene = decode(world, random_placements(world, 6, rng))
    held_scene = decode(world, random_placements(world, 10, rng))
    true = observe_actor(world, actor, scene)
    track = observe_track(true, ObservationConfig(position_noise=0.5, positions_only=True), world.dt, rng)
    rebuilt = step_headings(smooth_track(track, STEP_HALF_WINDOW), scene.starts[:, 2])
    return world, actor, scene, true, track, rebuilt, held_scene, observe_actor(world, actor, held_scene)


@pytest.fixture(scope="module")
def filmed(learned_actor):
    """A learned car, filmed (:func:`film`)."""
    return film(make_world("car"), learned_actor("car", 1)[0])


def heading_error(poses, true):
    return float(np.median(np.abs(np.angle(np.exp(1j * (poses[..., 1:, 2] - true[:, 1:, 2]))))))


def position_error(poses, true):
    return float(np.linalg.norm(poses[..., 1:, :2] - true[:, 1:, :2], axis=-1).mean())


def test_the_actors_own_model_recovers_the_poses_the_track_hides(filmed):
    world, actor, scene, true, track, rebuilt, _, _ = filmed
    _, poses, cost = eiv.eiv_fit(world, actor.layers, scene, actor.params[None], track, rebuilt)
    assert poses.shape == (1, *true.shape) and np.isfinite(cost).all()
    np.testing.assert_array_equal(poses[0, :, 0], scene.starts)  # the known start stays
    # headings the track never reported, and positions nearer the actor's than the tracker's
    assert heading_error(poses[0], true) < 0.6 * heading_error(rebuilt, true)
    assert position_error(poses[0], true) < 0.75 * position_error(track, true)


def test_the_joint_fit_removes_a_one_step_fits_bias(filmed):
    """A one-step fit to reconstructed poses, even one started at the actor itself, moves away
    from it (noisy inputs bias it); fitting the poses too brings it back nearer."""
    world, actor, scene, _, track, rebuilt, held_scene, held = filmed
    problem = Problem(world, actor.layers, configure(RunConfig(), "oe-eiv").observer)
    biased, _, _ = lm_iterate(actor.params[None], np.full(1, 1e-2),
                              onestep_residual_fn(problem, Bank(scene, track), rebuilt), 60, problem.config.lm)
    fitted, _, _ = eiv.eiv_fit(world, actor.layers, scene, biased, track, rebuilt)

    def error(w):
        return float(prediction_error(rollout(world, w, actor.layers, held_scene), held[None]).mean())

    assert error(fitted) < 0.95 * error(biased), (error(fitted), error(biased))


def test_the_fit_is_deterministic_and_fits_every_model_on_its_own(filmed):
    world, actor, scene, _, track, rebuilt, _, _ = filmed
    starts = np.random.default_rng(3).uniform(-1, 1, (3, actor.params.size))
    a = eiv.eiv_fit(world, actor.layers, scene, starts, track, rebuilt, iterations=4)
    b = eiv.eiv_fit(world, actor.layers, scene, starts, track, rebuilt, iterations=4)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    alone = eiv.eiv_fit(world, actor.layers, scene, starts[1:2], track, rebuilt, iterations=4)
    np.testing.assert_allclose(alone[0][0], a[0][1], rtol=1e-9, atol=1e-12)
    with pytest.raises(RobotomError):
        eiv.eiv_fit(world, actor.layers, scene, starts, track, rebuilt[:, :-1])


@dataclasses.dataclass(frozen=True)
class SlowCar(CarWorld):
    """A user's world with no kernel."""

    kernel_body = None


def test_a_world_without_kernels_gets_the_same_derivatives_by_differences(filmed):
    _, actor, scene, _, track, rebuilt, _, _ = filmed
    w = actor.params[None]
    fast = eiv._terms(make_world("car"), w, actor.layers, scene, rebuilt[None])
    slow = eiv._terms(SlowCar(), w, actor.layers, scene, rebuilt[None])
    np.testing.assert_allclose(slow[0], fast[0], rtol=1e-9, atol=1e-9)
    for s, f in zip(slow[1:], fast[1:]):
        np.testing.assert_allclose(s, f, rtol=1e-3, atol=1e-4 * np.abs(f).max())


def test_oe_eiv_fits_a_model_with_state_as_oe_steps_does(filmed):
    world, actor, scene, _, track, rebuilt, _, _ = filmed
    cfg = configure(RunConfig(), "oe-eiv", model="lag").observer
    problem = Problem(world, actor.layers, cfg)
    bank = Bank(scene, track)
    start = np.random.default_rng(4).uniform(0, 0.9, (2, problem.n_weights))
    got = get_strategy("oe-eiv").fit_warm(problem, bank, rebuilt, start, np.full(2, 1e-2), 3)
    want = get_strategy("oe-steps").fit_warm(problem, bank, rebuilt, start, np.full(2, 1e-2), 3)
    for g, w in zip(got[:2], want[:2]):
        np.testing.assert_array_equal(g, w)
    assert got[2] is None and want[2] is None  # no poses fitted: none to carry
    # a memoryless model is fitted jointly instead: not the one-step fit
    plain = Problem(world, actor.layers, configure(RunConfig(), "oe-eiv").observer)
    start = start[:, : plain.n_weights]
    joint = get_strategy("oe-eiv").fit_warm(plain, bank, rebuilt, start, np.full(2, 1e-2), 3)[0]
    one_step = get_strategy("oe-steps").fit_warm(plain, bank, rebuilt, start, np.full(2, 1e-2), 3)[0]
    assert not np.allclose(joint, one_step)


def test_a_step_is_the_dense_levenberg_marquardt_step(filmed):
    """The structured solve against the whole Jacobian by differences, assembled densely."""
    world, actor, scene, _, track, rebuilt, _, _ = filmed
    steps = 7
    sub = track[:2, : steps + 1]
    scene2 = scene.subset([0, 1])
    sub = sub.copy()
    sub[0, 3, :2] = np.nan  # a frame the tracker did not report
    poses = rebuilt[:2, : steps + 1].copy()
    w = actor.params + 0.05 * np.random.default_rng(2).normal(size=actor.params.size)
    seen = ~np.isnan(sub[..., 0])
    z = np.where(seen[..., None], sub[..., :2], 0.0)
    q, damping = 0.6, 0.01
    dw, dp, ok = eiv.lm_step(world, actor.layers, scene2, w[None], poses[None], z, seen, q, np.array([damping]))
    assert ok.all()
    n = w.size

    def residuals(x):
        wx, px = x[:n], poses.copy()
        px[:, 1:] = x[n:].reshape(2, steps, 3)
        dyn = eiv._residuals(world, wx[None], actor.layers, scene2, px[None])[0] / q
        obs = (px[:, 1:, :2] - z[:, 1:]) * seen[:, 1:, None]
        return np.concatenate([dyn.ravel(), obs.ravel()])

    x0 = np.concatenate([w, poses[:, 1:].ravel()])
    h = 1e-6
    jac = np.stack([(residuals(x0 + h * e) - residuals(x0 - h * e)) / (2 * h) for e in np.eye(x0.size)], axis=1)
    a = jac.T @ jac
    step = -np.linalg.solve(a + damping * np.diag(np.diag(a)), jac.T @ residuals(x0))
    np.testing.assert_allclose(dw[0], step[:n], rtol=1e-4, atol=1e-6 * np.abs(step).max())
    np.testing.assert_allclose(dp[0].ravel(), step[n:], rtol=1e-4, atol=1e-6 * np.abs(step).max())


@pytest.fixture(scope="module")
def trap_car_filmed():
    """The trap car of seed 3 (weights up to 92: it turns up to a radian a step and reverses),
    filmed (:func:`film`)."""
    world = make_world("car-trap")
    return film(world, pipeline.actor_phase(world, RunConfig(), pipeline.generators(3)["actor"])[0])


def test_a_warm_model_keeps_the_poses_its_last_fit_found(trap_car_filmed):
    """Started again from the reconstruction, the joint fit drags even the actor's own weights to a
    one-step fit of the reconstruction's errors; started from poses that agree with them (here the
    exact poses of the first five trajectories, as a previous phase's fit leaves them, and the
    reconstruction's for the sixth, new one), it keeps them."""
    world, actor, scene, true, track, rebuilt, held_scene, held = trap_car_filmed
    problem = Problem(world, actor.layers, configure(RunConfig(), "oe-eiv").observer)
    bank, w, d = Bank(scene, track), actor.params[None], np.full(1, 1e-3)
    strategy = get_strategy("oe-eiv")
    fresh, _, fresh_poses = strategy.fit_warm(problem, bank, rebuilt, w, d, 40)
    kept, _, kept_poses = strategy.fit_warm(problem, bank, rebuilt, w, d, 40, (np.array([True]), true[None, :5]))
    assert fresh_poses.shape == kept_poses.shape == (1, *true.shape)

    def error(w):
        return float(prediction_error(rollout(world, w, actor.layers, held_scene), held[None]).mean())

    assert error(kept) < 0.3 * error(fresh), (error(kept), error(fresh))
    assert heading_error(kept_poses[0], true) < 0.5 * heading_error(fresh_poses[0], true)
    # a model without poses of its own (mask False) is fitted from the reconstruction, as a fresh one
    again = strategy.fit_warm(problem, bank, rebuilt, w, d, 40, (np.array([False]), true[None, :5]))
    np.testing.assert_array_equal(again[0], fresh)


def test_the_islands_carry_their_poses_to_the_next_phase_and_a_restart_has_none(trap_car_filmed):
    world, actor, scene, true, track, _, _, _ = trap_car_filmed
    cfg = configure(RunConfig(observer=ObserverConfig(trajectories=6, lm_iterations=2, islands=2, n_models=2, oe_starts=2)), "oe-eiv").observer
    problem = Problem(world, actor.layers, cfg)
    strategy = get_strategy("oe-eiv")
    rng = np.random.default_rng(0)
    islands = [strategy.init_island(problem, rng) for _ in range(2)]
    small = Bank(scene.subset([0, 1, 2]), track[:3])
    islands = strategy.estimate(problem, islands, small, 2, rng)
    assert all(s.warm_poses.shape == (s.warm.shape[0], 3, *true.shape[1:]) for s in islands)
    grown = Bank(scene.subset([0, 1, 2, 3]), track[:4])
    mask, before = carried_poses(islands, grown)
    assert mask.all() and before.shape == (2 * islands[0].warm.shape[0], 3, *true.shape[1:])
    restarted = [islands[0], strategy.init_island(problem, rng)]
    mask, _ = carried_poses(restarted, grown)
    assert mask.tolist() == [True] * islands[0].warm.shape[0] + [False] * restarted[1].warm.shape[0]
    # poses of another bank (other starts) are not carried
    other = Bank(scene.subset([3, 4, 5, 0]), track[[3, 4, 5, 0]])
    assert carried_poses(islands, other) is None
    after = strategy.estimate(problem, restarted, grown, 2, rng)
    assert all(s.warm_poses.shape[1] == 4 for s in after)
    # and they survive a checkpoint
    back = strategy.from_arrays(strategy.to_arrays(after[0]))
    np.testing.assert_array_equal(back.warm_poses, after[0].warm_poses)


@pytest.mark.slow
def test_a_run_resumed_after_a_carried_phase_ends_where_it_would_have(learned_actor, tmp_path):
    """The contract test's resume, over enough cycles that the joint fit has carried poses when
    the run is killed: they are in the checkpoint, and the resumed run is bit for bit the same."""
    from robotom.checkpoint import Checkpoint
    from killing import KillAfter, Killed
    from robotom.eea import Observer

    world = make_world("car")
    actor = learned_actor("car", 0)[0]
    cfg = configure(RunConfig(observer=ObserverConfig(trajectories=5, lm_iterations=3, islands=2, n_models=2,
                                                      oe_starts=2)), "oe-eiv").observer
    rng = np.random.default_rng(1)

    def observe(s):
        return observe_track(observe_actor(world, actor, s), ObservationConfig(position_noise=0.5, positions_only=True),
                             world.dt, rng)

    a = Observer(world, cfg).run(observe, np.random.default_rng(9))
    rng = np.random.default_rng(1)
    ckpt = tmp_path / "eea.ckpt.npz"
    with pytest.raises(Killed):
        Observer(world, cfg).run(observe, np.random.default_rng(9), [Checkpoint(ckpt), KillAfter(4)])
    resumed = Observer(world, cfg).run(observe, np.random.default_rng(777), [Checkpoint(ckpt)])
    np.testing.assert_array_equal(resumed.models, a.models)
    np.testing.assert_array_equal(resumed.trajectories, a.trajectories)
