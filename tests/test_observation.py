"""The observation model: what the observer sees of the actor (src/robotom/observation.py)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from robotom.actors import load_actor, observe_actor
from robotom.cli import main
from robotom.config import RunConfig, observing, scale_config
from robotom.errors import RobotomError
from robotom.observation import ObservationConfig, fill_track, observe_track, seen_frames
from robotom.pipeline import heldout_phase, observe, tracker
from robotom.placement import decode, random_placements
from robotom.worlds import make_world


def _poses(k=4, seed=0):
    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker", world)
    scene = decode(world, random_placements(world, k, np.random.default_rng(seed)))
    return world, scene, observe_actor(world, actor, scene)


def test_the_default_sees_every_pose_exactly_and_draws_nothing():
    world, _, poses = _poses()
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    assert observe_track(poses, ObservationConfig(), world.dt, rng) is poses
    assert rng.bit_generator.state == before
    assert ObservationConfig().exact and not ObservationConfig(position_noise=0.1).exact


def test_noise_has_the_standard_deviation_asked_for_and_the_start_is_known():
    world, _, poses = _poses(k=40)
    cfg = ObservationConfig(position_noise=0.5, heading_noise=0.1)
    track = observe_track(poses, cfg, world.dt, np.random.default_rng(3))
    err = track - poses
    assert np.all(err[:, 0] == 0)  # the observer placed the actor: its start is exact
    assert np.std(err[:, 1:, :2]) == pytest.approx(0.5, rel=0.03)
    assert np.std(err[:, 1:, 2]) == pytest.approx(0.1, rel=0.03)
    again = observe_track(poses, cfg, world.dt, np.random.default_rng(3))
    np.testing.assert_array_equal(track, again)  # seeded


def test_positions_only_and_frame_interval_leave_out_what_a_tracker_does_not_report():
    world, _, poses = _poses()
    cfg = ObservationConfig(positions_only=True, frame_interval=3 * world.dt)
    track = observe_track(poses, cfg, world.dt, np.random.default_rng(0))
    assert np.all(np.isfinite(track[:, 0]))
    assert np.all(np.isnan(track[:, 1:, 2]))
    seen = seen_frames(track)
    assert seen[:, ::3].all() and not seen[:, 1::3].any() and not seen[:, 2::3].any()
    np.testing.assert_array_equal(track[:, ::3, :2], poses[:, ::3, :2])  # no noise asked for


@pytest.mark.parametrize(
    "kwargs",
    [{"position_noise": -1}, {"position_noise": float("nan")}, {"heading_noise": float("inf")},
     {"position_noise": True}, {"positions_only": 1}, {"frame_interval": 0}, {"frame_interval": -0.1},
     {"position_noise": 1e-200}, {"position_noise": 2e4}],
)
def test_bad_observation_settings_are_one_line_errors(kwargs):
    with pytest.raises(RobotomError):
        ObservationConfig(**kwargs)


def test_a_tracking_noise_is_none_or_within_the_range_the_particles_can_weigh():
    """Between none and MIN_NOISE a Gaussian likelihood is all or nothing in floating point (the
    particles' weights become NaN), and past MAX_NOISE the noise floor overflows: both refused, in
    what the observer sees and in what it assumes; the ends of the range are fine."""
    from robotom.observation import MAX_NOISE, MIN_NOISE
    from robotom.observer_config import ObserverConfig

    for ok in (MIN_NOISE, 0.5, MAX_NOISE):
        assert ObservationConfig(position_noise=ok).position_noise == ok
        assert ObserverConfig(track_noise=ok).track_noise == ok
    assert ObservationConfig(position_noise=0).exact
    for bad in (0.0, 1e-200, MIN_NOISE / 2, MAX_NOISE * 2, 1.44e308, float("inf"), True):
        with pytest.raises(RobotomError, match="track_noise"):
            ObserverConfig(track_noise=bad)


def test_a_frame_interval_must_be_a_multiple_of_the_step_and_fit_the_path():
    assert ObservationConfig(frame_interval=0.3).stride(0.1, 60) == 3
    with pytest.raises(RobotomError, match="multiple"):
        ObservationConfig(frame_interval=0.15).stride(0.1, 60)
    with pytest.raises(RobotomError, match="longer"):
        ObservationConfig(frame_interval=7.0).stride(0.1, 60)


def test_fill_track_interpolates_frames_and_infers_the_heading_of_forward_motion():
    t = np.arange(7, dtype=float)
    poses = np.stack([2 * t, t, np.full(7, np.arctan2(1, 2))], axis=-1)[None]
    track = poses.copy()
    track[0, 1:, 2] = np.nan
    track[0, 1::2, :2] = np.nan
    track[0, 6, :2] = poses[0, 6, :2]
    filled = fill_track(track)
    np.testing.assert_allclose(filled, poses, atol=1e-12)
    assert fill_track(poses) is poses


def test_the_tracker_gives_each_scene_its_own_noise_whatever_came_before():
    world, scene, poses = _poses()
    config = observing(RunConfig(), position_noise=0.5, positions_only=True)
    a = tracker(world, config, np.random.default_rng(5))
    b = tracker(world, config, np.random.default_rng(5))
    whole = a(scene, poses)
    late = b(scene.subset(slice(2, 4)), poses[2:4])  # as after a resume: scenes 2, 3 seen first
    np.testing.assert_array_equal(whole[2:4], late)
    assert not np.array_equal(whole[0, 1:, :2], whole[1, 1:, :2] - poses[1, 1:, :2] + poses[0, 1:, :2])


def test_held_out_errors_are_against_the_exact_actor_whatever_the_observer_sees():
    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker", world)
    clean = scale_config("smoke", "car")
    noisy = observing(clean, position_noise=2.0, positions_only=True)
    _, exact = heldout_phase(world, actor, clean, np.random.default_rng(0))
    _, also = heldout_phase(world, actor, noisy, np.random.default_rng(0))
    np.testing.assert_array_equal(exact, also)
    out = observe(world, actor, 0, noisy)
    assert np.all(np.isnan(out.eea.trajectories[:, 1:, 2]))  # the bank holds what was seen
    assert out.report["config"]["observation"]["position_noise"] == 2.0
    again = observe(world, actor, 0, noisy)
    assert json.dumps(out.report, sort_keys=True) == json.dumps(again.report, sort_keys=True)


def test_the_command_line_records_the_observation_and_refuses_a_bad_interval(tmp_path):
    r = CliRunner().invoke(main, ["observe", "--env", "car", "--actor", "robotom.braitenberg:car_seeker", "--scale",
                                  "smoke", "--positions-only", "--position-noise", "0.5", "--frame-interval", "0.2",
                                  "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    obs = json.loads((tmp_path / "o" / "report.json").read_text())["config"]["observation"]
    assert obs == {"position_noise": 0.5, "heading_noise": 0.0, "positions_only": True, "frame_interval": 0.2}
    for args in (["--frame-interval", "0.15"], ["--position-noise", "nan"], ["--heading-noise", "-1"]):
        r = CliRunner().invoke(main, ["run", "--env", "car", "--scale", "smoke", "--out", str(tmp_path / "x"), *args])
        assert r.exit_code == 2 and "Traceback" not in r.output and len(r.stderr.strip().splitlines()) == 1, r.output
        assert not (tmp_path / "x").exists()


def test_a_report_without_an_observation_reads_back_as_the_exact_one():
    d = RunConfig().to_dict()
    del d["observation"]
    assert RunConfig.from_dict(d).observation == ObservationConfig()


@pytest.mark.slow
def test_output_error_sees_through_tracking_noise_where_one_step_residuals_do_not(learned_actor):
    # An e-puck filmed from above: positions only, 0.5 cm of noise, steps of a few millimetres.
    # lm's one-step fit must infer headings from the noise and is far off; oe, fitting
    # what was seen, comes within millimetres of the actor on lights it never saw.
    from robotom.config import configure

    world = make_world("epuck")
    actor, _ = learned_actor("epuck", 0)
    base = observing(scale_config("quick", "epuck"), positions_only=True, position_noise=0.5)
    errors = {}
    for strategy in ("lm", "oe"):
        out = observe(world, actor, 0, configure(base, strategy, trajectories=6))
        errors[strategy] = out.report["heldout"]["tom_single"]["mean"]
        extent = out.report["heldout"]["path_extent"]
    assert errors["oe"] < 0.5 * errors["lm"], errors
    assert errors["oe"] < 0.1 * extent, errors


@pytest.mark.slow
def test_warm_starts_from_the_smoothed_track_find_what_random_starts_miss():
    # The hand-written e-puck seeker at 0.5 cm, positions only: a network fits it (lm on exact
    # poses: 0.18 cm), but none of oe's random starts reaches that basin; oe-warm's one-step fits
    # to the smoothed track do, and its race keeps them.
    from robotom.config import configure

    world = make_world("epuck")
    actor = load_actor("robotom.braitenberg:epuck_seeker", world)
    base = observing(scale_config("quick", "epuck"), positions_only=True, position_noise=0.5)
    errors = {}
    for strategy in ("oe", "oe-warm"):
        out = observe(world, actor, 0, configure(base, strategy))
        errors[strategy] = out.report["heldout"]["tom_single"]["mean"]
        extent = out.report["heldout"]["path_extent"]
    assert errors["oe-warm"] < 0.5 * errors["oe"], errors
    assert errors["oe-warm"] < 0.1 * extent, errors
