"""Predictions, the ensemble's mean and spread, and the straight-line baseline, on hand-checked cases."""

import numpy as np
import pytest

from robotom.prediction import (
    closest_approach,
    ensemble_mean,
    ensemble_spread,
    mean_step_length,
    prediction_error,
    straight_line,
)
from robotom.worlds import Scene


def test_straight_line_walks_to_the_light_at_the_observed_pace_and_stops_there():
    scene = Scene.make([[3.0, 4.0], [0.0, -2.0]], starts=[[0, 0, 0], [0, 1, 0]])
    path = straight_line(scene, steps=4, step_length=2.0)
    assert path.shape == (2, 5, 2)
    # 5 cm away at 2 cm per step: 0, 2, 4, then at the light.
    np.testing.assert_allclose(np.linalg.norm(path[0], axis=-1), [0, 2, 4, 5, 5])
    np.testing.assert_allclose(path[0, -1], [3, 4])
    # 3 cm away from (0, 1): reaches it in two steps, heading straight down.
    np.testing.assert_allclose(path[1], [[0, 1], [0, -1], [0, -2], [0, -2], [0, -2]])


def test_mean_step_length_and_prediction_error():
    traj = np.zeros((1, 4, 3))
    traj[0, :, 0] = [0, 1, 3, 6]  # steps of 1, 2, 3 cm
    assert mean_step_length(traj) == pytest.approx(2.0)
    pred = traj.copy()
    pred[0, 1:, 1] = [3.0, 4.0, 5.0]  # off by 3, 4, 5 cm at steps 1-3 (the start is not counted)
    assert prediction_error(pred, traj) == pytest.approx([4.0])
    assert prediction_error(traj, traj) == pytest.approx([0.0])


def test_ensemble_mean_and_spread():
    a = np.zeros((1, 3, 3))
    b = np.zeros((1, 3, 3))
    b[..., 1] = 2.0  # member b is 2 cm to the side all along
    pred = np.stack([a, b])  # (M=2, K=1, T+1=3, 3)
    np.testing.assert_allclose(ensemble_mean(pred)[0, :, 1], 1.0)
    # Each member is 1 cm from the mean at every step.
    assert ensemble_spread(pred) == pytest.approx([1.0])
    assert ensemble_spread(np.stack([a, a])) == pytest.approx([0.0])


def test_closest_approach():
    traj = np.array([[[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 0, 0], [0, 1, 0], [0, 5, 0]]], dtype=float)
    points = np.array([[1.0, 2.0], [3.0, 5.0]])
    assert closest_approach(traj, points) == pytest.approx([2.0, 3.0])
    # Batched over models: one more leading axis.
    assert closest_approach(np.stack([traj, traj]), points).shape == (2, 2)


def test_the_straight_lines_speed_is_not_lengthened_by_tracking_noise():
    from robotom.prediction import mean_step_length

    rng = np.random.default_rng(0)
    t = np.arange(151, dtype=float)
    poses = np.stack([0.3 * t, np.zeros_like(t), np.zeros_like(t)], axis=-1)[None].repeat(8, axis=0)
    noisy = poses + np.concatenate([np.zeros((8, 1, 3)), rng.normal(0, 0.5, (8, 150, 3))], axis=1)
    assert mean_step_length(poses) == pytest.approx(0.3)
    assert mean_step_length(noisy) > 0.6  # every noisy step is longer
    assert mean_step_length(noisy, window=15) == pytest.approx(0.3, rel=0.05)
    gaps = poses.copy()
    gaps[:, 1::2] = np.nan  # a tracker reporting every other frame
    assert mean_step_length(gaps) == pytest.approx(0.3)


def test_the_approach_error_counts_the_path_until_the_actor_first_nears_the_light():
    from robotom.prediction import approach_error, approach_mask

    t = np.arange(11.0)
    actual = np.zeros((2, 11, 3))
    actual[0, :, 0] = 10.0 * t  # reaches x = 50 (the light) at step 5, then goes on
    actual[1, :, 1] = t  # never comes near its light
    lights = np.array([[52.0, 0.0], [100.0, 100.0]])
    mask = approach_mask(actual, lights)
    assert mask[0].tolist() == [True] * 5 + [False] * 5  # steps 1..5: step 5 is 2 cm from the light
    assert mask[1].all()
    pred = actual.copy()
    pred[:, 1:6, 1] += 1.0  # 1 cm off during the approach of the first
    pred[:, 6:, 1] += 7.0  # far off once the first is at the light
    got = approach_error(pred, actual, lights)
    assert got[0] == pytest.approx(1.0)
    assert got[1] == pytest.approx(prediction_error(pred, actual)[1])
    assert prediction_error(pred, actual)[0] == pytest.approx(4.0)


def test_the_noise_floor_is_the_actors_own_mean_distance_from_a_noisy_track():
    """A path that is the actor's own, against its track with Gaussian noise of 0.5 cm on x and y,
    is 0.5 sqrt(pi / 2) cm away on average: about as close as a model of it can follow the track."""
    from robotom.prediction import noise_floor, track_distance

    rng = np.random.default_rng(3)
    path = np.cumsum(rng.normal(size=(40, 2001, 3)), axis=1)
    track = path + np.concatenate([rng.normal(scale=0.5, size=(40, 2001, 2)), np.zeros((40, 2001, 1))], axis=-1)
    assert track_distance(path, track).mean() == pytest.approx(noise_floor(0.5), rel=0.01)
    assert noise_floor(0.5) == pytest.approx(0.6267, abs=1e-4)
