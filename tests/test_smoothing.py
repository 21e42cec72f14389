"""Smoothing a tracked path (src/robotom/smoothing.py)."""

import numpy as np
import pytest

from robotom.errors import RobotomError
from robotom.observation import ObservationConfig, observe_track
from robotom.smoothing import smooth_track, step_headings


def _arc(steps=150, radius=20.0, turn=0.01):
    """A slow spiral like an e-puck's: positions and the heading of travel at every step."""
    t = np.arange(steps + 1)
    a = turn * t
    r = radius * (1 - 0.002 * t)
    x, y = r * np.sin(a), radius - r * np.cos(a)
    h = np.arctan2(np.gradient(y), np.gradient(x))
    return np.stack([x, y, h], axis=-1)[None]


def test_a_smooth_path_comes_back_with_its_heading():
    poses = _arc()
    got = smooth_track(poses)
    assert np.abs(got[..., :2] - poses[..., :2]).max() < 1e-3
    dh = np.angle(np.exp(1j * (got[..., 2] - poses[..., 2])))
    assert np.abs(dh[:, 1:-1]).max() < 1e-3  # (the ends are one-sided)


def test_tracking_noise_is_smoothed_away_and_the_heading_inferred():
    poses = _arc()
    rng = np.random.default_rng(0)
    track = observe_track(poses, ObservationConfig(position_noise=0.5, positions_only=True), 1.0, rng)
    assert np.isnan(track[:, 1:, 2]).all()  # no heading reported after the known start
    got = smooth_track(track)
    raw = np.sqrt(((track[..., :2] - poses[..., :2]) ** 2).sum(-1)).mean()
    smoothed = np.sqrt(((got[..., :2] - poses[..., :2]) ** 2).sum(-1)).mean()
    assert smoothed < 0.5 * raw, (smoothed, raw)
    dh = np.abs(np.angle(np.exp(1j * (got[..., 2] - poses[..., 2]))))
    assert np.median(dh) < 0.2  # where consecutive positions (0.2 cm apart, 0.5 cm noise) say nothing
    step = np.diff(track[..., :2], axis=1)
    naive = np.abs(np.angle(np.exp(1j * (np.arctan2(step[..., 1], step[..., 0]) - poses[:, :-1, 2]))))
    assert np.median(naive) > 3 * np.median(dh)


def test_unreported_frames_are_filled_from_the_reported_ones():
    poses = _arc()
    track = poses.copy()
    track[:, 1::3] = np.nan  # every third frame missing, heading too
    track[..., 2] = np.nan
    got = smooth_track(track)
    assert np.isfinite(got).all()
    assert np.abs(got[..., :2] - poses[..., :2]).max() < 1e-3


@pytest.mark.parametrize("track", [np.zeros((4, 3)), np.full((1, 3, 3), np.nan), np.zeros((1, 10, 2))])
def test_what_cannot_be_smoothed_is_a_clear_error(track):
    with pytest.raises(RobotomError):
        smooth_track(track)


def test_oe_warm_races_on_when_a_track_is_too_sparse_to_smooth():
    from robotom.strategies.oe_warm import smoothable

    sparse = np.full((2, 30, 3), np.nan)
    sparse[:, 0] = 0.0
    sparse[:, ::10, :2] = np.arange(3)[:, None]  # three reported frames: no quadratic to trust
    assert smoothable(sparse) is None
    assert smoothable(_arc()) is not None


def _reversing_car(steps=60):
    """A body that moves along its heading: forwards, to a standstill, backwards, turning up to a
    radian per step (a learned car near the light), and forwards again."""
    rng = np.random.default_rng(4)
    speed = np.concatenate([np.full(15, 3.5), np.zeros(5), np.full(20, -3.0), np.full(steps - 40, 2.0)])
    turn = np.where(speed != 0.0, rng.uniform(-1.0, 1.0, steps), 0.0)  # a car turns only while it moves
    turn[14] = 0.0  # (nor in the step that brings it to a standstill, so its heading there is the last one)
    poses = np.zeros((1, steps + 1, 3))
    poses[0, 0, 2] = 0.3
    for t in range(steps):
        x, y, h = poses[0, t]
        poses[0, t + 1] = x + speed[t] * np.cos(h), y + speed[t] * np.sin(h), h + turn[t]
    poses[..., 2] = np.angle(np.exp(1j * poses[..., 2]))
    return poses, speed


def test_step_headings_give_a_reversing_car_its_headings_back():
    poses, speed = _reversing_car()
    track = poses.copy()
    track[:, 1:, 2] = np.nan  # what a camera reports: positions only
    got = step_headings(track, poses[:, 0, 2], standstill=1e-6)
    dh = np.abs(np.angle(np.exp(1j * (got[..., 2] - poses[..., 2]))))
    assert dh[:, :-1].max() < 1e-9  # backwards and at a standstill too (the last pose has no step after it)
    assert np.array_equal(got[..., :2], track[..., :2])
    # the direction of travel alone is wrong by pi on every backward step
    step = np.diff(poses[..., :2], axis=1)
    travel = np.arctan2(step[..., 1], step[..., 0])
    off = np.abs(np.angle(np.exp(1j * (travel - poses[:, :-1, 2]))))
    assert np.allclose(off[0, speed < 0], np.pi) and off[0, speed > 0].max() < 1e-9


def test_step_headings_hold_the_heading_where_the_body_barely_moves():
    poses, speed = _reversing_car()
    jitter = poses.copy()
    jitter[0, 16:20, :2] += np.array([[0.3, -0.2], [-0.1, 0.25], [0.2, 0.1], [-0.3, -0.1]])  # noise at rest
    got = step_headings(jitter, poses[:, 0, 2], standstill=0.8)
    assert np.allclose(got[0, 15:21, 2], poses[0, 15, 2])  # held through the standstill, not turned by the noise


@pytest.mark.parametrize("args", [(np.zeros((5, 3)), np.zeros(1)), (np.zeros((2, 5, 3)), np.zeros(1)),
                                  (np.zeros((1, 5, 3)), np.zeros(1), -1.0)])
def test_what_step_headings_cannot_use_is_a_clear_error(args):
    with pytest.raises(RobotomError):
        step_headings(*args)
