"""The car in PhysX through SAPIEN 3 (robotom.engines.physx): poses, calibration, batches, determinism.

The tolerances are the measured values (in the comments) with margin.
Skipped where SAPIEN is not installed, unless ROBOTOM_REQUIRE_ENGINES is set
(as `.ci/run` does).
"""

import dataclasses
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import os

with warnings.catch_warnings():  # sapien's import warns that there is no system libvulkan
    warnings.simplefilter("ignore")
    if os.environ.get("ROBOTOM_REQUIRE_ENGINES"):  # CI: a missing engine fails, it is not skipped
        import sapien  # noqa: F401
    else:
        pytest.importorskip("sapien")

from robotom.engines import physx as physx_module  # noqa: E402
from robotom.engines.physx import PhysxCars  # noqa: E402
from robotom.errors import RobotomError  # noqa: E402
from robotom.worlds.car import CarTrapWorld, CarWorld  # noqa: E402

WORLD = CarWorld()
T = WORLD.steps  # 60
t = np.arange(T)
#: name -> (outputs (T, 2), tolerance on the mean per-step gap to CarWorld.move (cm), measured)
SEQUENCES = {
    "straight": (np.tile([1.0, 0.0], (T, 1)), 0.5),  # 0.20
    "left 0.3": (np.tile([1.0, 0.3], (T, 1)), 3.5),  # 2.61
    "right 0.6": (np.tile([1.0, -0.6], (T, 1)), 3.5),  # 2.59
    "full left": (np.tile([1.0, 1.0], (T, 1)), 3.5),  # 2.45
    "reverse left": (np.tile([-0.5, 0.5], (T, 1)), 2.0),  # 1.16
    "sinusoids": (np.stack([0.6 + 0.4 * np.sin(0.3 * t), 0.8 * np.sin(0.45 * t + 1.0)], 1), 2.5),  # 1.46
    "sinusoids 2": (np.stack([np.sin(0.2 * t), np.cos(0.7 * t)], 1), 2.5),  # 1.65
}
#: the same over constant outputs, against the exact kinematic tricycle (0.12-0.28 measured)
TRICYCLE_TOLERANCE = 0.6


def run(starts, outputs, world=WORLD):
    """Poses ``(steps + 1, B, 3)`` of cars at ``starts`` under ``outputs`` ``(steps, B, 2)``."""
    cars = PhysxCars(world, np.asarray(starts, dtype=float), 0, False)
    try:
        poses = [cars.poses()]
        for out in outputs:
            cars.step(out)
            poses.append(cars.poses())
    finally:
        cars.close()
    return np.array(poses)


def fast(starts, outputs, world=WORLD):
    poses = [np.asarray(starts, dtype=float)]
    for out in outputs:
        poses.append(world.move(poses[-1], out))
    return np.array(poses)


def tricycle(starts, outputs, world=WORLD):
    """The exact kinematic tricycle the car is built to be: arcs at the heuristic's turn rate."""
    poses = [np.asarray(starts, dtype=float)]
    for out in outputs:
        x, y, h = poses[-1].T
        v = world.max_speed * out[:, 0]
        rate = np.abs(v) * world.max_steering * out[:, 1] * world.dt  # rad/s
        turn = rate * world.dt
        # The chord of the arc: v dt sinc(turn / 2), along the heading half-way round.
        chord = v * world.dt * np.sinc(turn / (2 * np.pi))
        poses.append(np.c_[x + chord * np.cos(h + turn / 2), y + chord * np.sin(h + turn / 2), h + turn])
    return np.array(poses)


def gap(a, b):
    return np.linalg.norm(a[1:, :, :2] - b[1:, :, :2], axis=-1)  # (steps, B)


def test_poses_before_any_step_are_the_starts_and_the_heading_keeps_their_branch():
    starts = np.array([[12.5, -7.25, 2.4], [-30.0, 15.0, -1.1], [3.0, 4.0, 7.5]])
    cars = PhysxCars(WORLD, starts, 0, False)
    try:
        first = cars.poses()
        assert first.dtype == np.float64 and first.shape == (3, 3)
        np.testing.assert_array_equal(first, starts)
        cars.step(np.zeros((3, 2)))
        np.testing.assert_allclose(cars.poses(), starts, atol=0.05)  # standing still (7.5 rad stays 7.5)
    finally:
        cars.close()


@pytest.mark.parametrize("world", [WORLD, dataclasses.replace(CarTrapWorld(), dt=0.05, max_speed=20.0)])
def test_full_speed_straight_ahead_covers_max_speed_dt_per_step(world):
    h = 2.4
    poses = run([[12.5, -7.25, h]], np.tile([1.0, 0.0], (20, 1, 1)), world)[:, 0]
    step = world.max_speed * world.dt
    along = np.diff(poses[:, :2], axis=0) @ [np.cos(h), np.sin(h)]
    assert along[0] > 0.85 * step  # 0.97 (4 cm) and 0.95 (1 cm): the car accelerates from rest
    np.testing.assert_allclose(along[1:], step, rtol=0.01)  # 0.16 % fast, then steady
    lateral = (poses[:, :2] - poses[0, :2]) @ [-np.sin(h), np.cos(h)]
    assert np.abs(lateral).max() < 0.5  # 0.11 cm over 80 cm
    assert np.abs(poses[:, 2] - h).max() < 0.02  # 0.003 rad


def test_the_car_follows_the_fast_worlds_heuristic_to_the_stated_tolerance():
    names = list(SEQUENCES)
    outputs = np.stack([SEQUENCES[n][0] for n in names], 1)
    rng = np.random.default_rng(3)
    starts = np.c_[rng.uniform(-20, 20, (len(names), 2)), rng.uniform(-np.pi, np.pi, len(names))]
    poses = run(starts, outputs)
    to_fast = gap(poses, fast(starts, outputs)).mean(axis=0)
    for i, name in enumerate(names):
        assert to_fast[i] < SEQUENCES[name][1], (name, to_fast[i])
    # Constant outputs: within a few mm of the tricycle (the rest of the gap is the heuristic's Euler step).
    constant = [i for i, n in enumerate(names) if not n.startswith("sinusoids")]
    to_tricycle = gap(poses, tricycle(starts, outputs)).mean(axis=0)
    assert to_tricycle[constant].max() < TRICYCLE_TOLERANCE, to_tricycle
    # Reversing with positive steering turns left (counter-clockwise), as the heuristic's |speed| says.
    i = names.index("reverse left")
    turned = poses[-1, i, 2] - poses[0, i, 2]
    assert turned == pytest.approx(fast(starts, outputs)[-1, i, 2] - starts[i, 2], abs=0.5)  # 17.93 of 18 rad
    assert turned > 0


def test_a_car_is_the_same_alone_and_anywhere_in_a_batch_of_others():
    rng = np.random.default_rng(7)
    start = np.array([10.0, -5.0, 0.7])
    mine = SEQUENCES["sinusoids"][0][:30]
    alone = run(start[None], mine[:, None])[:, 0]
    n = 45  # three PhysX scenes of 20
    starts = np.tile(start, (n, 1))  # all on top of each other, as an ES batch starts
    starts[1::3] = rng.uniform(-20, 20, (15, 3))  # the others elsewhere, or on top of it
    outputs = rng.uniform(-1, 1, (30, n, 2))
    for where in (0, 27, n - 1):
        batch_outputs = outputs.copy()
        batch_outputs[:, where] = mine
        batch = run(starts, batch_outputs)
        np.testing.assert_array_equal(batch[:, where], alone)


#: the determinism check's cars and outputs, which a fresh process imports from here too
DETERMINISM_STARTS = np.array([[1.0, 2.0, 0.3], [-4.0, 0.0, 3.0]])
DETERMINISM_OUTPUTS = np.stack([SEQUENCES["sinusoids 2"][0][:30], SEQUENCES["reverse left"][0][:30]], 1)


def test_the_same_inputs_give_the_same_poses_in_fresh_cars_and_a_fresh_process():
    first = run(DETERMINISM_STARTS, DETERMINISM_OUTPUTS)
    np.testing.assert_array_equal(run(DETERMINISM_STARTS, DETERMINISM_OUTPUTS), first)
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_engine_physx as t; "
        "sys.stdout.write(t.run(t.DETERMINISM_STARTS, t.DETERMINISM_OUTPUTS).tobytes().hex())"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # nothing from sapien (its libvulkan warning is filtered)
    assert proc.stdout == first.tobytes().hex()


def test_close_then_new_cars_work():
    outputs = np.tile([0.8, -0.1], (10, 1, 1))
    cars = PhysxCars(WORLD, np.zeros((1, 3)), 0, False)
    cars.step(outputs[0])
    cars.close()
    assert cars.poses().shape == (0, 3)
    again = run(np.zeros((1, 3)), outputs)
    np.testing.assert_array_equal(again, run(np.zeros((1, 3)), outputs))
    assert np.linalg.norm(again[-1, 0, :2]) > 20.0


def test_outputs_of_the_wrong_shape_are_refused():
    cars = PhysxCars(WORLD, np.zeros((2, 3)), 0, False)
    try:
        with pytest.raises(ValueError, match=r"\(2, 2\)"):
            cars.step(np.zeros((3, 2)))
    finally:
        cars.close()


def test_importing_the_backend_does_not_import_sapien():
    code = "import sys, robotom.engines.physx; print('sapien' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == "False", proc.stderr


def test_a_missing_sapien_is_a_one_line_error_saying_how_to_install_it(monkeypatch):
    monkeypatch.setattr(physx_module, "_sapien", None)
    monkeypatch.setitem(sys.modules, "sapien", None)  # import sapien raises ImportError
    with pytest.raises(RobotomError, match=r"pip install 'robotom\[physx\]'") as info:
        PhysxCars(WORLD, np.zeros((1, 3)), 0, False)
    assert "\n" not in str(info.value)
