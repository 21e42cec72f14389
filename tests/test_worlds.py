"""Contract tests over every registered world."""

import dataclasses

import numpy as np
import pytest

from robotom.errors import RobotomError
from robotom.worlds import WORLDS, Scene, make_world, register_world

NAMES = sorted(WORLDS)


@pytest.mark.parametrize("name", NAMES)
def test_sensor_values_in_unit_interval_and_brighter_when_closer(name):
    w = make_world(name)
    rng = np.random.default_rng(0)
    poses = np.c_[rng.uniform(-80, 80, (500, 2)), rng.uniform(-np.pi, np.pi, 500)]
    src = rng.uniform(-80, 80, (500, 2))
    s = w.sense(poses, src, src)
    assert s.shape == (500, w.n_inputs)
    assert np.all((s >= 0) & (s <= 1))
    # Straight ahead: closer is brighter, on both sides equally.
    pose = np.zeros(3)
    near = w.sense(pose, np.array([20.0, 0]), np.array([20.0, 0]))
    far = w.sense(pose, np.array([60.0, 0]), np.array([60.0, 0]))
    assert np.all(near > far)
    assert near[0] == pytest.approx(near[1])


@pytest.mark.parametrize("name", NAMES)
def test_left_sensor_reads_a_light_on_the_left_brighter(name):
    w = make_world(name)
    s = w.sense(np.zeros(3), np.array([10.0, 30.0]), np.array([10.0, 30.0]))
    assert s[0] > s[1]
    if w.trap_sensors:
        assert s[2] > s[3]


@pytest.mark.parametrize("name", NAMES)
def test_positive_turn_command_turns_left_and_robot_starts_facing_x(name):
    w = make_world(name)
    left_turn = np.array([0.5, 1.0]) if name != "epuck" else np.array([0.2, 0.8])
    pose = np.zeros(3)
    for _ in range(5):
        pose = w.move(pose, left_turn)
    assert pose[2] > 0  # counter-clockwise
    assert pose[0] > 0  # moved forwards along +x first
    straight = w.move(np.zeros(3), np.array([1.0, 0.0]) if name != "epuck" else np.array([1.0, 1.0]))
    assert straight[1] == pytest.approx(0.0) and straight[0] > 0


def test_car_heading_follows_the_papers_heuristic():
    w = make_world("car")
    out = np.array([0.5, -0.25])
    p = w.move(np.array([0.0, 0.0, 0.3]), out)
    v = w.max_speed * 0.5  # cm/s, i.e. 100 x speed in m/s
    steer = w.max_steering * -0.25
    assert p[2] - 0.3 == pytest.approx(v * steer * w.dt**2)  # d_alpha = 100 |speed| steer dt^2
    # Turning radius is 1 / (steer dt) cm whatever the speed.
    for frac in (0.25, 1.0):
        pose, pts = np.zeros(3), []
        for _ in range(2000):
            pose = w.move(pose, np.array([frac, 0.1]))
            pts.append(pose[:2])
        pts = np.array(pts)
        diameter = pts[:, 1].max() - pts[:, 1].min()
        assert diameter / 2 == pytest.approx(1 / (w.max_steering * 0.1 * w.dt), rel=0.05)


def test_epuck_has_enkis_dimensions():
    w = make_world("epuck")
    assert (w.axle, w.max_wheel_speed, w.body_radius) == (5.1, 12.8, 3.7)
    p = w.move(np.zeros(3), np.array([-1.0, 1.0]))  # spin on the spot
    assert p[2] == pytest.approx(2 * 12.8 / 5.1 * w.dt)
    assert np.allclose(p[:2], 0)


def test_make_world_overrides_and_rejects_unknown_names():
    w = make_world("car", dt=0.05)
    assert w.dt == 0.05 and dataclasses.is_dataclass(w)
    with pytest.raises(RobotomError, match="unknown world 'nope'"):
        make_world("nope")
    with pytest.raises(RobotomError, match="already registered"):
        register_world("car", type(w))


def test_scene_defaults():
    sc = Scene.make([[10.0, 0.0], [0.0, 5.0]])
    assert len(sc) == 2 and np.all(sc.starts == 0) and np.all(sc.traps > 1e8)
