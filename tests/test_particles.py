"""The particle smoother of a car's track (src/robotom/particles.py) and the strategy that uses it."""

import numpy as np
import pytest

from robotom.config import RunConfig, observing
from robotom.errors import RobotomError
from robotom.observation import ObservationConfig, observe_track
from robotom.observer_config import ObserverConfig
from robotom.particles import particle_track
from robotom.strategies import Bank, Problem, get_strategy
from robotom.worlds.base import Scene
from robotom.pipeline import knowing_its_tracker
from robotom.smoothing import STEP_HALF_WINDOW, smooth_track, step_headings
from robotom.worlds import make_world


def _drive(world, outputs, start=(0.0, 0.0, 0.3)):
    """Poses ``(1, T + 1, 3)`` of the car under motor outputs ``(T, 2)``."""
    poses = [np.asarray(start, dtype=np.float64)]
    for out in outputs:
        poses.append(world.move(poses[-1][None], np.asarray(out, dtype=np.float64)[None])[0])
    return np.array(poses)[None]


def _chattering(world, rng, steps=60):
    """A learned car near the light (seeds 3, 4, 7 of the trap world): full speed forwards, then
    forwards and backwards on alternate steps while it keeps turning, then a stop."""
    out = np.zeros((steps, 2))
    out[:15] = [0.95, -0.2]
    speed = np.where(np.arange(steps - 15) % 2 == 0, -0.95, 0.9)
    out[15:45, 0] = speed[:30]
    out[15:45, 1] = -0.5 + 0.1 * rng.standard_normal(30)
    out[45:] = [0.0, 0.3]
    return _drive(world, out)


def _filmed(env, seed, cars, noise):
    """``cars`` chattering cars in ``env`` and a camera's track of them: world, truth, track."""
    world = make_world(env)
    rng = np.random.default_rng(seed)
    truth = np.concatenate([_chattering(world, rng) for _ in range(cars)])
    return world, truth, observe_track(truth, ObservationConfig(position_noise=noise, positions_only=True), world.dt, rng)


def _flips(poses, truth):
    off = np.abs(np.angle(np.exp(1j * (poses[..., 2] - truth[..., 2]))))
    return float((off > np.pi / 2).mean())


def test_the_car_steps_within_its_kinematics():
    world = make_world("car")
    kin = world.kinematics()
    assert (kin.max_step, kin.max_turn) == pytest.approx((world.max_speed * world.dt, world.max_steering * world.dt))
    rng = np.random.default_rng(0)
    poses = _drive(world, rng.uniform(-1, 1, (200, 2)))[0]
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    turn = np.abs(np.diff(poses[:, 2]))
    assert step.max() <= kin.max_step + 1e-12 and np.all(turn <= kin.max_turn * step + 1e-12)
    assert make_world("epuck").kinematics() is None  # it turns on the spot: no particle model of its track


def test_a_chattering_car_keeps_its_heading_where_a_smoothed_track_loses_it():
    world, truth, track = _filmed("car-trap", 1, 4, 0.5)
    starts = truth[:, 0]
    smoothed = step_headings(smooth_track(track, STEP_HALF_WINDOW), starts[:, 2])
    poses = particle_track(track, starts, world.kinematics(), 0.5)
    assert _flips(smoothed, truth) > 0.15  # the smoothed track sees a car standing still, its heading held
    assert _flips(poses, truth) < 0.02
    off = np.abs(np.angle(np.exp(1j * (poses[..., 2] - truth[..., 2]))))
    assert np.median(off) < 0.2
    assert np.sqrt(((poses[..., :2] - truth[..., :2]) ** 2).sum(-1)).mean() < 0.6  # the reported positions: 0.63
    np.testing.assert_array_equal(poses[:, 0], starts)


def test_the_reconstruction_is_a_function_of_the_trajectory_alone():
    world, truth, track = _filmed("car", 2, 3, 0.3)
    starts = truth[:, 0]
    a = particle_track(track, starts, world.kinematics(), 0.3)
    b = particle_track(track[1:2], starts[1:2], world.kinematics(), 0.3)
    np.testing.assert_array_equal(a[1:2], b)  # whatever else is in the bank, and in every phase
    moved = track.copy()
    moved[1, 5, 0] += 0.01
    c = particle_track(moved, starts, world.kinematics(), 0.3)
    np.testing.assert_array_equal(c[[0, 2]], a[[0, 2]])
    assert not np.array_equal(c[1], a[1])
    # of its positions alone: a reported heading, which the particles do not use, draws nothing new
    assert np.isnan(track[:, 1:, 2]).all()  # positions only: the start alone has a heading
    told = track.copy()
    told[:, 1:, 2] = truth[:, 1:, 2]
    np.testing.assert_array_equal(particle_track(told, starts, world.kinematics(), 0.3), a)


def test_unreported_frames_weigh_nothing():
    world = make_world("car")
    rng = np.random.default_rng(3)
    # forwards, backwards and forwards again, turning (a chatter between frames could not be seen)
    out = np.zeros((60, 2))
    out[:, 1] = 0.4 * np.sin(np.arange(60) / 7.0)
    out[:20, 0], out[20:40, 0], out[40:, 0] = 0.8, -0.7, 0.9
    truth = np.concatenate([_drive(world, out), _drive(world, out * [1, -1], start=(0.0, 0.0, -1.0))])
    config = ObservationConfig(position_noise=0.5, positions_only=True, frame_interval=0.2)
    track = observe_track(truth, config, world.dt, rng)
    assert np.isnan(track[:, 1::2, 0]).all()  # every other frame unreported
    poses = particle_track(track, truth[:, 0], world.kinematics(), 0.5)
    assert np.isfinite(poses).all() and _flips(poses, truth) < 0.05


def test_oe_pf_starts_its_warm_fits_from_the_particles_where_it_knows_the_noise():
    world, truth, track = _filmed("car-trap", 4, 2, 0.5)
    bank = Bank(Scene.make(np.array([[40.0, 0.0], [0.0, 40.0]]), starts=truth[:, 0]), track)
    pf, eiv = get_strategy("oe-pf"), get_strategy("oe-eiv")
    layers = (4, 4, 2)
    known = Problem(world, layers, ObserverConfig(strategy="oe-pf", track_noise=0.5))
    np.testing.assert_array_equal(pf.warm_track(bank, known), particle_track(track, truth[:, 0], world.kinematics(), 0.5))
    assert _flips(pf.warm_track(bank, known), truth) < _flips(eiv.warm_track(bank, known), truth)
    # the noise not known, or a body that turns on the spot: oe-eiv's reconstruction
    unknown = Problem(world, layers, ObserverConfig(strategy="oe-pf"))
    np.testing.assert_array_equal(pf.warm_track(bank, unknown), eiv.warm_track(bank, unknown))
    epuck = make_world("epuck")
    on_spot = Problem(epuck, (2, 4, 2), ObserverConfig(strategy="oe-pf", track_noise=0.5))
    np.testing.assert_array_equal(pf.warm_track(bank, on_spot), eiv.warm_track(bank, on_spot))


def test_bad_input_is_a_clear_error():
    kin = make_world("car").kinematics()
    with pytest.raises(RobotomError, match="track and"):
        particle_track(np.zeros((2, 5, 2)), np.zeros((2, 3)), kin, 0.5)
    with pytest.raises(RobotomError, match="track and"):
        particle_track(np.zeros((2, 5, 3)), np.zeros((1, 3)), kin, 0.5)
    with pytest.raises(RobotomError, match="positive"):
        particle_track(np.zeros((1, 5, 3)), np.zeros((1, 3)), kin, 0.0)
    with pytest.raises(RobotomError, match="positive"):
        particle_track(np.zeros((1, 5, 3)), np.zeros((1, 3)), kin, float("nan"))
    with pytest.raises(RobotomError, match="positive"):  # its Gaussian weights all 0 in floating point: NaN
        particle_track(np.zeros((1, 5, 3)), np.zeros((1, 3)), kin, 1e-200)
    with pytest.raises(RobotomError, match="track_noise"):
        ObserverConfig(track_noise=-1.0)


def test_the_observer_assumes_the_tracking_noise_the_run_simulates():
    config = observing(RunConfig(), position_noise=0.5, positions_only=True)
    assert knowing_its_tracker(config).observer.track_noise == 0.5
    assert knowing_its_tracker(RunConfig()).observer.track_noise is None  # exact poses: nothing to assume
    told = RunConfig(observer=ObserverConfig(track_noise=0.2))
    assert knowing_its_tracker(observing(told, position_noise=0.5)).observer.track_noise == 0.2


def test_a_trajectorys_reconstruction_is_made_once_per_body_and_noise(monkeypatch):
    """``oe-pf`` reconstructs every trajectory of a growing bank in every phase: each is made once
    and served again, but never served for another body or another tracking noise."""
    from robotom.strategies import oe_warm
    from robotom.worlds.base import Kinematics

    world, truth, track = _filmed("car", 0, 2, 0.5)
    starts = truth[:, 0]
    kin = world.kinematics()
    made = []
    real = oe_warm.particle_track
    monkeypatch.setattr(oe_warm, "particle_track", lambda *a, **k: made.append(a[3]) or real(*a, **k))
    monkeypatch.setattr(oe_warm, "_PARTICLE_CACHE", type(oe_warm._PARTICLE_CACHE)())
    first = oe_warm.particle_poses(track, starts, kin, 0.5)
    np.testing.assert_array_equal(first, particle_track(track, starts, kin, 0.5))
    assert len(made) == 2
    np.testing.assert_array_equal(oe_warm.particle_poses(track, starts, kin, 0.5), first)  # served, not made
    assert len(made) == 2
    other_noise = oe_warm.particle_poses(track, starts, kin, 0.1)
    other_body = oe_warm.particle_poses(track, starts, Kinematics(kin.max_step * 1.1, kin.max_turn), 0.5)
    assert len(made) == 6 and not np.array_equal(other_noise, first) and not np.array_equal(other_body, first)
    # nor for another draw of the particles (a refit's, --redraw-particles): made once, and served again
    redrawn = oe_warm.particle_poses(track, starts, kin, 0.5, draw=1)
    assert len(made) == 8 and not np.array_equal(redrawn, first)
    np.testing.assert_array_equal(redrawn, particle_track(track, starts, kin, 0.5, draw=1))
    np.testing.assert_array_equal(oe_warm.particle_poses(track, starts, kin, 0.5, draw=1), redrawn)
    np.testing.assert_array_equal(oe_warm.particle_poses(track, starts, kin, 0.5), first)
    assert len(made) == 8


def test_each_draw_of_the_particles_is_its_own_reconstruction_and_follows_the_car():
    """``--redraw-particles``: draw 0 is the EEA's (the default), every other draw a reproducible
    reconstruction of its own, each a path the car drives near the truth; ``oe-pf`` takes the
    configuration's draw."""
    world, truth, track = _filmed("car-trap", 5, 2, 0.5)
    kin, starts = world.kinematics(), truth[:, 0]
    draws = [particle_track(track, starts, kin, 0.5, draw=d) for d in (0, 1, 2)]
    np.testing.assert_array_equal(draws[0], particle_track(track, starts, kin, 0.5))
    np.testing.assert_array_equal(draws[1], particle_track(track, starts, kin, 0.5, draw=1))
    assert not np.array_equal(draws[1], draws[0]) and not np.array_equal(draws[2], draws[1])
    def off(xy):  # mean distance from the car's true positions, over the steps after the start
        return float(np.hypot(*(xy[:, 1:, :2] - truth[:, 1:, :2]).reshape(-1, 2).T).mean())

    for poses in draws:  # each a path the car drives, nearer its positions than the track is
        assert _flips(poses, truth) < 0.05
        assert off(poses) < off(track)
    bank = Bank(Scene.make(np.array([[40.0, 0.0], [0.0, 40.0]]), starts=starts), track)
    second = Problem(world, (4, 4, 2), ObserverConfig(strategy="oe-pf", track_noise=0.5, particle_draw=1))
    np.testing.assert_array_equal(get_strategy("oe-pf").warm_track(bank, second), draws[1])
    for bad in (-1, 1.5, True):
        with pytest.raises(RobotomError, match="draw"):
            particle_track(track, starts, kin, 0.5, draw=bad)
        with pytest.raises(RobotomError, match="particle_draw"):
            ObserverConfig(particle_draw=bad)
