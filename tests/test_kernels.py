"""The Numba kernels agree with the NumPy reference for every world."""

import dataclasses

import numpy as np
import pytest

from robotom import kernels
from robotom.controller import forward, layer_sizes, n_params
from robotom.errors import RobotomError
from robotom.rollout import (
    bank_distance,
    distance,
    distance_reference,
    onestep_residuals,
    onestep_residuals_reference,
    rollout,
    rollout_reference,
)
from robotom.worlds import WORLDS, CarWorld, EpuckWorld, Scene, make_world

# Stated tolerances.
#
# STEP_TOL (cm, rad): one step of kernel and reference from the same pose.
# The physics is the same, only the order of floating-point operations
# differs (measured: at most 1.5e-14). Checked for every pair and every step
# of the kernel's own paths, by putting the reference at the kernel's pose
# (test_kernel_steps_match_reference): no error compounds along the path.
#
# TOL (cm, rad): whole free-running paths. A free run also amplifies the
# 1e-15 per-step differences wherever neighbouring paths part; the clearest
# case is a car that stops where its speed output crosses zero, so that the
# sign of a rounding error decides whether and which way it moves on. We
# measured 40 seeds x 3 layouts x 100 random pairs per world: e-puck paths
# never differed by more than 3e-12; car and car-trap pairs left TOL in
# 0.5 % and 1.4 % of pairs (at most 7 of 100 for one seed, at most 1 of 100
# for the seed used here), never before step 27 of 60, and by up to 15 cm at
# the end (a stopped car driving off). So every pair must agree to TOL over
# the first third of its path, and at most MAX_DIVERGING of the pairs may
# leave TOL later; their every step is held to STEP_TOL by the per-step check.
STEP_TOL = 1e-12
TOL = 1e-9
MAX_DIVERGING = 0.05


def random_case(world, rng, hidden=(4,), p=6, k=5):
    layers = layer_sizes(world.n_inputs, hidden, world.n_outputs)
    params = rng.normal(0, 2.0, (p, n_params(layers)))
    ang = rng.uniform(0, 2 * np.pi, k)
    lights = rng.uniform(20, 70, k)[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    traps = rng.uniform(5, 40, k)[:, None] * np.c_[np.cos(ang + 0.4), np.sin(ang + 0.4)]
    starts = np.c_[rng.uniform(-5, 5, (k, 2)), rng.uniform(-np.pi, np.pi, k)]
    return layers, params, Scene.make(lights, traps, starts)


def reference_steps(world, params, layers, scene, traj):
    """The reference's next pose from every pose of ``traj[p]`` under controller ``p``.

    ``traj`` is ``(P, K, T + 1, 3)``; returns ``(P, K, T, 3)``, headings not wrapped.
    """
    poses = traj[:, :, :-1]
    lead = poses.shape[:-1]
    lights = np.broadcast_to(scene.lights[None, :, None], lead + (2,))
    traps = np.broadcast_to(scene.traps[None, :, None], lead + (2,))
    outputs = forward(params[:, None, None, :], layers, world.sense(poses, lights, traps))
    return world.move(poses, outputs)


def assert_steps_match_reference(world, params, layers, scene, traj):
    """Every step of the paths ``traj`` is a step of the reference physics, to STEP_TOL."""
    np.testing.assert_array_equal(traj[:, :, 0], np.broadcast_to(scene.starts, traj[:, :, 0].shape))
    err = np.abs(reference_steps(world, params, layers, scene, traj) - traj[:, :, 1:])
    assert err.max() < STEP_TOL, (err.max(), np.unravel_index(err.argmax(), err.shape))


@pytest.mark.parametrize("name", sorted(WORLDS))
@pytest.mark.parametrize("hidden", [(), (4,), (3, 5)])
def test_kernel_steps_match_reference(name, hidden):
    # Strict: every pair, every step, the reference put at the kernel's pose.
    world = make_world(name)
    rng = np.random.default_rng(1)
    layers, params, scene = random_case(world, rng, hidden, p=10, k=10)
    fast = rollout(world, params, layers, scene)
    assert_steps_match_reference(world, params, layers, scene, fast)
    # The paths are not trivial: they move and turn.
    assert np.abs(fast[..., -1, :2] - fast[..., 0, :2]).max() > 1.0
    assert np.abs(np.diff(fast[..., 2], axis=-1)).max() > 0.1


@pytest.mark.parametrize("name", sorted(WORLDS))
@pytest.mark.parametrize("hidden", [(), (4,), (3, 5)])
def test_kernel_matches_reference(name, hidden):
    world = make_world(name)
    rng = np.random.default_rng(1)
    layers, params, scene = random_case(world, rng, hidden, p=10, k=10)
    one_fast = rollout(world, params, layers, scene, steps=1)
    one_slow = rollout_reference(world, params, layers, scene, steps=1)
    np.testing.assert_allclose(one_fast, one_slow, rtol=0, atol=STEP_TOL)
    fast = rollout(world, params, layers, scene)
    slow = rollout_reference(world, params, layers, scene)
    assert fast.shape == (10, 10, world.steps + 1, 3)
    err = np.abs(fast - slow).max(axis=3)  # (P, K, T + 1)
    # Free runs: every pair agrees over the first third of its path ...
    early = world.steps // 3
    assert err[..., : early + 1].max() < TOL, err[..., : early + 1].max()
    # ... and few sensitive pairs (see MAX_DIVERGING) leave TOL later.
    diverging = err.max(axis=2) >= TOL
    assert diverging.mean() <= MAX_DIVERGING, err.max(axis=2)


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_onestep_kernel_matches_reference_and_is_zero_for_the_generating_network(name):
    world = make_world(name)
    rng = np.random.default_rng(3)
    layers, params, scene = random_case(world, rng, p=8, k=6)
    traj = rollout(world, params[:1], layers, scene)[0]
    fast = onestep_residuals(world, params, layers, scene, traj)
    slow = onestep_residuals_reference(world, params, layers, scene, traj)
    assert fast.shape == (8, 6, world.steps, 3)
    # one step from the same pose; the heading residual is scaled by HEADING_SCALE = 10
    np.testing.assert_allclose(fast, slow, rtol=0, atol=STEP_TOL * 10)
    # The network that made the trajectories predicts every next pose.
    assert np.abs(fast[0]).max() < 1e-9
    assert np.abs(fast[1:]).max() > 1.0
    onestep = bank_distance(world, params, layers, scene, traj, "onestep")
    np.testing.assert_allclose(onestep, np.abs(fast).sum(axis=(1, 2, 3)))
    assert onestep[0] < 1e-6 < onestep[1:].min()


@pytest.mark.parametrize("name", sorted(WORLDS))
@pytest.mark.parametrize("hidden", [(), (4,), (3, 5)])
def test_rollout_and_onestep_kernels_share_the_step(name, hidden):
    # Both kernels take the body's step through the same code: each network,
    # put at the poses of its own rollout, predicts every next pose exactly.
    world = make_world(name)
    rng = np.random.default_rng(5)
    layers, params, scene = random_case(world, rng, hidden, p=8, k=6)
    traj = rollout(world, params, layers, scene)
    for p in range(len(params)):
        res = onestep_residuals(world, params[p], layers, scene, traj[p])
        assert np.count_nonzero(res) == 0, (p, np.abs(res).max())


def test_onestep_heading_residual_wraps_around():
    world = make_world("car")
    rng = np.random.default_rng(4)
    layers, params, scene = random_case(world, rng, p=1, k=2)
    traj = rollout(world, params, layers, scene)[0]
    turned = traj.copy()
    turned[..., 2] += 2 * np.pi  # the same headings, one turn on
    np.testing.assert_allclose(onestep_residuals(world, params, layers, scene, turned), 0.0, atol=1e-9)


@pytest.mark.parametrize("metric", ["delta", "position", "blend"])
@pytest.mark.parametrize("stride", [1, 3])
def test_distance_kernel_matches_reference(metric, stride):
    world = make_world("car")
    rng = np.random.default_rng(2)
    layers, params, scene = random_case(world, rng)
    model = rollout(world, params, layers, scene)
    actor = model[0] + rng.normal(0, 0.5, model[0].shape)
    if stride > 1:  # a tracker reporting every third frame: the others are NaN
        actor[:, 1:][:, (np.arange(1, actor.shape[1]) % stride != 0)] = np.nan
    d = distance(model, actor, metric)
    assert np.all(np.isfinite(d))
    np.testing.assert_allclose(d, distance_reference(model, actor, metric), rtol=1e-12)


def test_distance_skips_unreported_frames_and_compares_displacements_between_reported_ones():
    # model moves (1, 0) per step; the actor is seen at frames 0 and 2 only, at (1, 0):
    # position: |(2,0)-(1,0)| = 1; delta: between frames 0 and 2, |2 - 1| + 0 = 1
    model = np.zeros((1, 1, 3, 3))
    model[0, 0, :, 0] = [0.0, 1.0, 2.0]
    actor = np.zeros((1, 3, 3))
    actor[0, 1] = np.nan
    actor[0, 2, 0] = 1.0
    for metric, want in (("position", 1.0), ("delta", 1.0), ("blend", 2.0)):
        assert distance(model, actor, metric)[0] == pytest.approx(want)
        assert distance_reference(model, actor, metric)[0] == pytest.approx(want)


def test_delta_distance_is_the_papers_figure_3():
    # One scene, two steps: the model moves (1, 0) then (1, 1); the actor (0, 0) then (1, 0).
    model = np.array([[[[0, 0, 0], [1, 0, 0], [2, 1, 0]]]], dtype=float)
    actor = np.array([[[0, 0, 0], [0, 0, 0], [1, 0, 0]]], dtype=float)
    assert distance(model, actor, "delta")[0] == pytest.approx(1 + 0 + 0 + 1)
    assert distance(model, actor, "position")[0] == pytest.approx(1 + np.hypot(1, 1))


@dataclasses.dataclass(frozen=True)
class SlowCar(CarWorld):
    """A user's world with no kernel: runs on the reference path."""

    kernel_body = None


def test_world_without_kernel_uses_reference_path():
    world = SlowCar()
    car = make_world("car")
    assert world.kernel_spec() is None
    rng = np.random.default_rng(3)
    layers, params, scene = random_case(car, rng)
    slow = rollout(world, params, layers, scene)
    # It is the reference, bit for bit, and so steps as the kernel does.
    np.testing.assert_array_equal(slow, rollout_reference(car, params, layers, scene))
    assert_steps_match_reference(car, params, layers, scene, rollout(car, params, layers, scene))
    traj = slow[0]
    np.testing.assert_array_equal(
        onestep_residuals(world, params, layers, scene, traj),
        onestep_residuals_reference(car, params, layers, scene, traj),
    )


def test_worlds_take_their_body_codes_from_the_kernels():
    assert CarWorld.kernel_body == kernels.CAR_BODY
    assert EpuckWorld.kernel_body == kernels.EPUCK_BODY
    assert set(kernels.BODIES) == {kernels.CAR_BODY, kernels.EPUCK_BODY}
    for name in WORLDS:
        assert make_world(name).kernel_spec()[0] in kernels.BODIES


@dataclasses.dataclass(frozen=True)
class OddBody(CarWorld):
    """A world that asks the kernels for a body they do not have."""

    name = "odd-body"
    kernel_body = 7


def test_unknown_body_code_is_a_clear_error():
    world = OddBody()
    rng = np.random.default_rng(3)
    layers, params, scene = random_case(world, rng, p=2, k=2)
    traj = rollout(make_world("car"), params[:1], layers, scene)[0]
    for run in (
        lambda: rollout(world, params, layers, scene),
        lambda: onestep_residuals(world, params, layers, scene, traj),
    ):
        with pytest.raises(RobotomError, match=r"world 'odd-body' .* code 7\b.*known: 0 \(car\), 1 \(e-puck\)") as info:
            run()
        assert "\n" not in str(info.value)


def test_kernels_give_nan_for_an_unknown_body_code():
    # Never silently another body's physics.
    world = make_world("car")
    rng = np.random.default_rng(3)
    layers, params, scene = random_case(world, rng, p=2, k=2)
    _, body_p, sensor_p, n_trap = world.kernel_spec()
    lay = np.asarray(layers, dtype=np.int64)
    out = np.zeros((2, 2, 4, 3))
    kernels.rollout_kernel(params, lay, scene.lights, scene.traps, scene.starts, 7, body_p, sensor_p, n_trap, 3, out)
    assert np.isnan(out[:, :, 1:]).all()
    traj = rollout(world, params[:1], layers, scene, steps=3)[0]
    res = np.zeros((2, 2, 3, 3))
    kernels.onestep_kernel(params, lay, traj, scene.lights, scene.traps, 7, body_p, sensor_p, n_trap, 10.0, res)
    assert np.isnan(res).all()


def _lagged_case(world, rng, p=6, k=5):
    layers, params, scene = random_case(world, rng, p=p, k=k)
    lags = rng.uniform(-2.5, 2.5, (p, 2))  # folded into [0, 0.99]
    lags[0] = 0.0  # no lag: the plain network
    return layers, np.concatenate([params, lags], axis=1), scene


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_lagged_networks_run_the_same_in_the_kernel_and_the_reference(name):
    world = make_world(name)
    layers, params, scene = _lagged_case(world, np.random.default_rng(4))
    fast = rollout(world, params, layers, scene)
    slow = rollout_reference(world, params, layers, scene)
    early = world.steps // 3
    assert np.abs(fast - slow)[..., : early + 1, :].max() < TOL
    # lag 0 is the plain network, bit for bit
    n = n_params(layers)
    np.testing.assert_array_equal(fast[0], rollout(world, params[:1, :n], layers, scene)[0])
    # a lag changes the path (the motors start from rest and follow their commands late)
    assert np.abs(fast[1:] - rollout(world, params[1:, :n], layers, scene)).max() > 1.0
    # the one-step residuals carry the motor state along the observed poses
    _assert_onestep_predicts_its_own_path(world, params, layers, scene, fast, 2)


def _assert_onestep_predicts_its_own_path(world, params, layers, scene, paths, p):
    """One-step residuals of every model on model ``p``'s paths: the kernel's are the reference's,
    model ``p`` predicts every step of its own path (its state carried along the observed poses),
    and the models after it do not."""
    traj = paths[p]
    one = onestep_residuals(world, params, layers, scene, traj)
    np.testing.assert_allclose(one, onestep_residuals_reference(world, params, layers, scene, traj), rtol=0, atol=1e-9)
    assert np.abs(one[p]).max() < 1e-9
    assert np.abs(one[p + 1:]).max() > 1.0


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_delayed_networks_run_the_same_in_the_kernel_and_the_reference(name):
    from robotom.braitenberg import SensorDelay
    from robotom.controller import Controller

    world = make_world(name)
    layers, params, scene = random_case(world, np.random.default_rng(5), p=6, k=5)
    n = n_params(layers)
    delays = np.array([0.0, 2.0, 0.6, 3.3, -1.7, 9.1])  # folded into [0, 4]: 1.7 and 1.1
    params = np.c_[params, delays]
    fast = rollout(world, params, layers, scene)
    slow = rollout_reference(world, params, layers, scene)
    early = world.steps // 3
    assert np.abs(fast - slow)[..., : early + 1, :].max() < TOL
    # delay 0 is the plain network, bit for bit
    np.testing.assert_array_equal(fast[0], rollout(world, params[:1, :n], layers, scene)[0])
    # delay 2 is the plain network acting on the reading of two steps before (the first until then)
    late = Controller(name, layers, params[1, :n])
    poses = world.observe(_Fresh(lambda: SensorDelay(late, 2)), scene)  # a fresh SensorDelay per trajectory
    assert np.abs(poses - fast[1])[:, : early + 1].max() < TOL
    # a delay changes the path
    assert np.abs(fast[1:] - rollout(world, params[1:, :n], layers, scene)).max() > 1.0
    # the one-step residuals read the observed poses' readings the delay before
    _assert_onestep_predicts_its_own_path(world, params, layers, scene, fast, 2)
    if world.n_outputs == 2:  # with motor lags too ("lag+delay": the lags, then the delay)
        both = np.c_[params[:, :n], np.full((6, 2), 0.7), delays]
        fast = rollout(world, both, layers, scene)
        assert np.abs(fast - rollout_reference(world, both, layers, scene))[..., : early + 1, :].max() < TOL
        np.testing.assert_array_equal(rollout(world, np.c_[params[:1, :n], [[0.0, 0.0, 0.0]]], layers, scene),
                                      rollout(world, params[:1, :n], layers, scene))
        one = onestep_residuals(world, both, layers, scene, fast[3])
        assert np.abs(one[3]).max() < 1e-9 and np.abs(one[:3]).max() > 1.0


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_clipped_networks_run_the_same_in_the_kernel_and_the_reference(name):
    from robotom.controller import Controller

    world = make_world(name)
    plain, params, scene = random_case(world, np.random.default_rng(6), p=6, k=5)
    params = 0.5 * params  # linear outputs within the limits on some steps, clipped on others
    layers = layer_sizes(world.n_inputs, (4,), world.n_outputs, "clip")
    assert layers != plain and hash(layers) != hash(plain)  # never taken for the paper's network
    fast = rollout(world, params, layers, scene)
    assert_steps_match_reference(world, params, layers, scene, fast)
    early = world.steps // 3
    assert np.abs(fast - rollout_reference(world, params, layers, scene))[..., : early + 1, :].max() < TOL
    # the outputs are the output layer's weighted sums, clipped at [-1, 1], and both regimes occur
    poses = fast[:, :, :-1]
    lead = poses.shape[:-1]
    sensed = world.sense(poses, np.broadcast_to(scene.lights[None, :, None], lead + (2,)),
                         np.broadcast_to(scene.traps[None, :, None], lead + (2,)))
    hidden = forward(params[:, None, None, : n_params(plain[:2])], plain[:2], sensed)
    n0 = n_params(plain[:2])
    w = params[:, n0 : n0 + plain[1] * plain[2]].reshape(-1, plain[2], plain[1])
    z = np.einsum("poi,pkti->pkto", w, hidden) + params[:, None, None, -plain[2]:]
    np.testing.assert_allclose(forward(params[:, None, None], layers, sensed), np.clip(z, -1, 1), atol=1e-12)
    assert 0.1 < np.mean(np.abs(z) > 1) < 0.9
    # it is not the arctan network
    assert np.abs(fast - rollout(world, params, plain, scene)).max() > 1.0
    # the one-step residuals are the clipped network's
    _assert_onestep_predicts_its_own_path(world, params, layers, scene, fast, 2)
    # a controller file says so, and reads back as the clipped network
    ctrl = Controller(name, layers, params[0])
    assert ctrl.model == "clip" and "clipped outputs" in ctrl.name
    back = Controller.from_dict(ctrl.to_dict())
    assert back.layers == layers and back.model == "clip"
    assert np.abs(world.observe(back, scene) - fast[0])[:, : early + 1].max() < TOL


class _Fresh:
    """An actor factory: ``fresh()`` gives the actor of one trajectory (robotom.actors)."""

    def __init__(self, make):
        self.fresh = make


def test_a_model_that_fits_neither_class_is_refused():
    world = make_world("car")
    layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
    with pytest.raises(RobotomError, match="fits neither layers"):
        rollout(world, np.zeros((1, n_params(layers) + 4)), layers, Scene.make([[30.0, 0.0]]))


@pytest.mark.parametrize("n_pairs", [1, 7, 8, 40, 41, 79, 480, 800, 4001])
@pytest.mark.parametrize("n_threads", [1, 2, 3, 16])
def test_rollout_blocks_cover_every_pair_and_share_out_evenly(n_pairs, n_threads):
    lanes = kernels._lanes(n_pairs, n_threads)
    n_blocks = -(-n_pairs // lanes)
    assert 8 <= lanes <= max(8, kernels.BLOCK) and lanes % 8 == 0
    assert n_blocks * lanes >= n_pairs > (n_blocks - 1) * lanes  # every pair, no empty block



@pytest.mark.parametrize("n_lights", [1, 2, 4, 12, 20])
def test_the_observers_banks_share_out_evenly_on_two_threads(n_lights):
    # 40 candidates (the observer's islands x starts) on a bank of K lights: no thread waits
    lanes = kernels._lanes(40 * n_lights, 2)
    assert -(-40 * n_lights // lanes) % 2 == 0


@pytest.mark.parametrize("name", ["car-trap", "epuck"])
def test_a_pair_path_does_not_depend_on_its_block(name):
    # the block width follows the number of pairs and threads (kernels._lanes): a pair's path must not
    world = make_world(name)
    rng = np.random.default_rng(11)
    layers, params, scene = random_case(world, rng, p=9, k=7)
    body, body_p, sensor_p, n_trap = world.kernel_spec()
    lay = np.asarray(layers, dtype=np.int64)
    paths = []
    for n_threads in (1, 2, 5, 64):
        out = np.empty((9, 7, world.steps + 1, 3))
        kernels.rollout_kernel(params, lay, scene.lights, scene.traps, scene.starts, body, body_p, sensor_p, n_trap,
                               world.steps, out, -1, n_threads)
        paths.append(out)
    alone = rollout(world, params[4:5], layers, Scene.make(scene.lights[2:3], scene.traps[2:3], scene.starts[2:3]))
    for out in paths[1:]:
        np.testing.assert_array_equal(out, paths[0])
    np.testing.assert_array_equal(alone[0, 0], paths[0][4, 2])
