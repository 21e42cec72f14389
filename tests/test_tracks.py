"""Recorded tracks: the CSV format, its errors, and fitting an actor from noisy tracks."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from robotom.actors import observe_actor
from robotom.cli import main
from robotom.controller import Controller
from robotom.errors import RobotomError
from robotom.observation import ObservationConfig, observe_track
from robotom.placement import decode, random_placements
from robotom.prediction import prediction_error
from robotom.rollout import rollout
from robotom.tracks import read_tracks, write_tracks
from robotom.worlds import make_world

HEADER = "trajectory,t,x,y,light_x,light_y"


def _write(tmp_path, text, name="t.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_tracks_round_trip_with_missing_frames_and_headings(tmp_path):
    world = make_world("car-trap")
    scene = decode(world, random_placements(world, 3, np.random.default_rng(0)))
    poses = np.random.default_rng(1).normal(size=(3, world.steps + 1, 3))
    poses[:, 0] = scene.starts
    track = observe_track(poses, ObservationConfig(frame_interval=0.3, heading_noise=0.1), world.dt, np.random.default_rng(2))
    write_tracks(tmp_path / "t.csv", scene, track, world.dt, labels=["a", "b", "c"])
    got = read_tracks(tmp_path / "t.csv", world)
    assert got.labels == ("a", "b", "c") and got.steps == world.steps and got.headings
    np.testing.assert_array_equal(np.isnan(got.tracks), np.isnan(track))
    np.testing.assert_allclose(np.nan_to_num(got.tracks), np.nan_to_num(track), rtol=0, atol=0)
    np.testing.assert_array_equal(got.scene.lights, scene.lights)
    np.testing.assert_array_equal(got.scene.traps, scene.traps)
    assert got.frames == int((~np.isnan(track[..., 0])).sum())


def test_frames_off_the_step_are_interpolated_where_they_are_dense(tmp_path):
    # a camera at 30 frames a second, moving at 10 cm/s along x, then a gap of 0.5 s, then one frame on a step
    rows = [f"0,{i / 30:.6f},{10 * i / 30:.6f},0,30,0" for i in range(0, 10)]  # t = 0 .. 0.3
    rows += ["0,0.8,8,0,30,0"]
    got = read_tracks(_write(tmp_path, HEADER + "\n" + "\n".join(rows) + "\n"), make_world("epuck"))
    assert got.steps == 8
    np.testing.assert_allclose(got.tracks[0, :4, 0], [0.0, 1.0, 2.0, 3.0], atol=1e-4)
    assert np.isnan(got.tracks[0, 4:8, 0]).all() and got.tracks[0, 8, 0] == 8.0


def test_a_track_without_headings_starts_facing_x_and_may_be_of_any_length(tmp_path):
    p = _write(tmp_path, f"{HEADER}\n1,0,0,0,30,0\n1,0.1,1,0,30,0\n1,0.3,3,0.1,30,0\n2,0,0,0,0,40\n2,0.2,0,2,0,40\n")
    got = read_tracks(p, make_world("epuck"))
    assert got.steps == 3 and not got.headings
    np.testing.assert_array_equal(got.scene.starts, [[0, 0, 0], [0, 0, 0]])
    assert np.isnan(got.tracks[0, 2]).all() and np.isnan(got.tracks[1, 3]).all()  # not reported
    assert got.tracks[1, 2, 1] == 2.0


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("", "empty"),
        ("trajectory,t,x,y,light_x\n", "row 1: missing column(s) light_y"),
        (f"{HEADER},speed\n", "row 1: unknown column 'speed'"),
        (f"{HEADER},x\n", "row 1: column 'x' appears twice"),
        (f"{HEADER}\n", "no frames after the header"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,zero,30,0\n", "row 3: y 'zero' is not a number"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,nan,30,0\n", "row 3: y must be finite"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,-Infinity,30,0\n", "row 3: y must be finite"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,1e999,30,0\n", "row 3: y must be finite"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,1_000,30,0\n", "row 3: y '1_000' is not a number"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,\u0661\u0662,30,0\n", "row 3: y '\u0661\u0662' is not a number"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,0x10,30,0\n", "row 3: y '0x10' is not a number"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.25,1,0,30,0\n", "row 2: trajectory '0' has no frame at a step of the world"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,0,30\n", "row 3: 5 cells, the header has 6"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,0,31,0\n", "row 3: the light of trajectory '0' moved"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,0,30,0\n0,0.1,2,0,30,0\n", "row 4: t 0.1 of trajectory '0' does not come after"),
        (f"{HEADER}\n0,0.1,0,0,30,0\n0,0.2,1,0,30,0\n", "row 2: trajectory '0' starts at t 0.1"),
        (f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,0,30,0\n1,0,0,0,9,9\n1,0.1,0,0,9,9\n0,0.2,1,0,30,0\n", "row 6: trajectory '0' continues after other rows"),
        (f"{HEADER}\n0,0,0,0,30,0\n1,0,0,0,30,0\n1,0.1,0,0,30,0\n", "row 2: trajectory '0' has only its start"),
        (f"{HEADER}\n0,-0.1,0,0,30,0\n", "row 2: t -0.1 is negative"),
        (f"{HEADER}\n,0,0,0,30,0\n", "row 2: empty trajectory label"),
        (f"{HEADER}\n0,0,0,0,3e7,0\n0,0.1,0,0,3e7,0\n", "row 2: light_x 3e+07 is over 1e6 cm"),
        (f"{HEADER},trap_x\n0,0,0,0,30,0,1\n", "give both trap_x and trap_y"),
        (f"{HEADER},heading\n0,0,0,0,30,0,0\n0,0.1,1,0,30,0,1e300\n", "row 3: heading 1e+300 is over 1e6 rad"),
    ],
)
def test_a_malformed_track_file_is_one_line_naming_the_row(tmp_path, text, fragment):
    p = _write(tmp_path, text)
    with pytest.raises(RobotomError) as exc:
        read_tracks(p, make_world("epuck"))
    msg = str(exc.value)
    assert fragment in msg and "\n" not in msg and str(p) in msg


def test_a_file_too_large_to_fit_at_once_is_refused_before_its_grid_is_built(tmp_path):
    rows = "".join(f"{k},0,0,0,30,0\n{k},10000,1,1,30,0\n" for k in range(11))  # 11 x 100001 poses
    p = _write(tmp_path, f"{HEADER}\n{rows}")
    with pytest.raises(RobotomError, match="11 trajectories of up to 100000 steps are 1100011 poses") as exc:
        read_tracks(p, make_world("epuck"))
    assert "\n" not in str(exc.value)
    p = _write(tmp_path, f"{HEADER}\n" + "".join(f"{k},0,0,0,30,0\n{k},10000,1,1,30,0\n" for k in range(9)))
    assert read_tracks(p, make_world("epuck")).tracks.shape == (9, 100001, 3)  # just under: read


def test_a_trap_world_needs_the_traps_and_a_missing_file_is_named(tmp_path):
    p = _write(tmp_path, f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,0,30,0\n")
    with pytest.raises(RobotomError, match="senses traps: the file needs trap_x and trap_y"):
        read_tracks(p, make_world("car-trap"))
    with pytest.raises(RobotomError, match="no such file"):
        read_tracks(tmp_path / "none.csv", make_world("car"))
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(RobotomError, match="not a text file"):
        read_tracks(tmp_path / "bin.csv", make_world("car"))


def test_fit_says_when_a_world_without_trap_sensors_leaves_the_trap_columns_unused(tmp_path):
    rows = "".join(f"{k},{i / 10:g},{i},{k},30,{k},15,5\n" for k in range(3) for i in range(6))
    p = _write(tmp_path, f"{HEADER},trap_x,trap_y\n{rows}")
    r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(p), "--scale", "smoke", "--out", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    assert "car has no trap sensors, so the file's trap_x and trap_y are not used" in r.stderr
    r = CliRunner().invoke(main, ["fit", "--env", "car-trap", "--tracks", str(p), "--scale", "smoke", "--out", str(tmp_path / "o2")])
    assert r.exit_code == 0, r.output
    assert "not used" not in r.stderr


def test_fit_refuses_a_bad_file_before_any_work(tmp_path):
    p = _write(tmp_path, f"{HEADER}\n0,0,0,0,30,0\n0,0.1,1,x,30,0\n")
    r = CliRunner().invoke(main, ["fit", "--env", "epuck", "--tracks", str(p), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "row 3: y 'x' is not a number" in r.stderr and "Traceback" not in r.output
    assert not (tmp_path / "out").exists()


def test_fit_recovers_an_actor_from_noisy_positions_only_tracks(tmp_path, learned_actor):
    """Tracks of a known e-puck actor, positions only with 0.5 cm noise, written to CSV and fitted:
    the model predicts the actor on lights it never saw to a fraction of the straight line's error."""
    world = make_world("epuck")
    actor, _ = learned_actor("epuck")
    rng = np.random.default_rng(11)
    scene = decode(world, random_placements(world, 8, rng))
    poses = observe_actor(world, actor, scene)
    track = observe_track(poses, ObservationConfig(position_noise=0.5, positions_only=True), world.dt, rng)
    write_tracks(tmp_path / "filmed.csv", scene, track, world.dt)
    r = CliRunner().invoke(main, ["fit", "--env", "epuck", "--tracks", str(tmp_path / "filmed.csv"), "--out", str(tmp_path / "fit")],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "fit" / "report.json").read_text())
    assert report["command"] == "fit" and report["tracks"]["trajectories"] == 8 and not report["tracks"]["headings"]
    assert report["config"]["observer"]["strategy"] == "oe-warm"
    # on the tracks themselves the fit is at the noise's level (mean distance of 2-D noise: 0.63 cm)
    assert report["fit"]["tom_single"]["mean"] < 1.0 < report["fit"]["straight_line"]["mean"]
    model = Controller.load(tmp_path / "fit" / "models" / "best.json", world)
    held = decode(world, random_placements(world, 20, np.random.default_rng(99)))
    truth = observe_actor(world, actor, held)
    err = prediction_error(rollout(world, model.params[None], model.layers, held)[0], truth)
    assert np.median(err) < 0.5


@pytest.mark.slow
def test_fit_recovers_a_car_from_a_sparse_noisy_track_of_uneven_lengths(tmp_path, learned_actor):
    """A learned trap car, positions only with 0.5 cm noise, reported every other step and cut to
    uneven lengths, fitted with the car's own default (``oe-pf``; the tracker's accuracy not given,
    its warm fits start as ``oe-eiv``'s, errors in variables from the track's steps): the model
    predicts the actor's approach to lights it never saw to a fraction of the straight line's."""
    from robotom.prediction import approach_error, mean_step_length, straight_line

    world = make_world("car-trap")
    actor, _ = learned_actor("car-trap")
    rng = np.random.default_rng(5)
    scene = decode(world, random_placements(world, 10, rng))
    track = observe_track(observe_actor(world, actor, scene),
                          ObservationConfig(position_noise=0.5, positions_only=True, frame_interval=0.2), world.dt, rng)
    for k, end in enumerate(rng.integers(world.steps // 2, world.steps + 1, size=len(scene))):
        track[k, end + 1:] = np.nan  # the tracker lost it here
    write_tracks(tmp_path / "filmed.csv", scene, track, world.dt)
    r = CliRunner().invoke(main, ["fit", "--env", "car-trap", "--tracks", str(tmp_path / "filmed.csv"),
                                  "--out", str(tmp_path / "fit")], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "fit" / "report.json").read_text())
    assert report["config"]["observer"]["strategy"] == "oe-pf" and "observer: oe-pf" in r.stderr
    assert report["config"]["observer"]["track_noise"] is None
    model = Controller.load(tmp_path / "fit" / "models" / "best.json", world)
    held = decode(world, random_placements(world, 20, np.random.default_rng(99)))
    truth = observe_actor(world, actor, held)
    guess = rollout(world, model.params[None], model.layers, held)[0]
    err = approach_error(guess, truth, held.lights)
    line = approach_error(straight_line(held, world.steps, mean_step_length(truth)), truth, held.lights)
    assert np.median(err) < 0.1 * np.median(line)


def test_fit_takes_the_trackers_accuracy_for_the_particle_smoother(tmp_path):
    rows = "".join(f"{k},{i / 10:g},{i},{k},30,{k}\n" for k in range(3) for i in range(6))
    p = _write(tmp_path, f"{HEADER}\n{rows}")
    r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(p), "--scale", "smoke", "--strategy", "oe-pf",
                                  "--track-noise", "0.4", "--out", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["config"]["observer"]["strategy"] == "oe-pf" and report["config"]["observer"]["track_noise"] == 0.4
    # with the tracker's accuracy the fit is judged against what the data allow: 0.4 sqrt(pi / 2) cm
    assert report["fit"]["noise_floor"] == pytest.approx(0.4 * np.sqrt(np.pi / 2))
    assert report["fit"]["over_noise_floor"] == pytest.approx(report["fit"]["tom_single"]["mean"] / report["fit"]["noise_floor"])
    assert "noise floor" in r.stderr and "times as far" in r.stderr
    # none, and noises whose floor overflows or whose likelihood is all or nothing in floating point
    for bad in ("0", "1.44e308", "1e20", "1e-200"):
        r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(p), "--track-noise", bad, "--out", str(tmp_path / "o2")])
        assert r.exit_code == 2 and "--track-noise" in r.stderr and "Traceback" not in r.output
        assert len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "o2").exists()


def _straight(times, light=(30, 0)):
    """Rows of one trajectory moving along x at 10 cm/s, at ``times`` (s)."""
    return [f"0,{t:.6f},{10 * t:.6f},0,{light[0]},{light[1]}" for t in times]


def test_a_jittering_clock_and_a_slower_camera_lose_no_frames(tmp_path):
    """A camera at the world's rate whose timestamps jitter by milliseconds, and one at 7 frames a
    second: the step nearest each frame is interpolated between the frames around it, so every
    frame counts (a rule that took only frames on the grid kept 30 % of the jittered ones)."""
    world = make_world("car")
    jitter = np.random.default_rng(3).uniform(-0.002, 0.002, 40)
    jitter[0] = 0.0
    for times in (np.arange(40) * 0.1 + jitter, np.arange(28) / 7):
        got = read_tracks(_write(tmp_path, HEADER + "\n" + "\n".join(_straight(times)) + "\n"), world)
        # the step nearest each frame (the last frame's, past the grid's end, is its last step)
        steps = np.unique(np.clip(np.rint(times / world.dt).astype(int), 0, got.steps))
        assert got.unused == 0 and got.given == times.size
        np.testing.assert_array_equal(np.flatnonzero(~np.isnan(got.tracks[0, :, 0])), steps)
        np.testing.assert_allclose(got.tracks[0, steps, 0], steps * 1.0, atol=1e-4)  # 10 cm/s: 1 cm a step (rows of 6 decimals)


def test_fit_says_which_frames_it_could_not_use_and_that_headings_are_not_fitted(tmp_path):
    # frames 0.33 s apart off the grid (too far apart to interpolate), then one on a step
    rows = _straight([0.0, 0.33, 0.66, 1.0]) + ["1" + r[1:] for r in _straight([0.0, 0.1, 0.2, 0.3, 0.4])]
    p = _write(tmp_path, HEADER + "\n" + "\n".join(rows) + "\n")
    got = read_tracks(p, make_world("car"))
    assert (got.given, got.unused) == (9, 2) and np.isnan(got.tracks[0, [3, 7], 0]).all() and got.tracks[0, 10, 0] == 10.0
    r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(p), "--scale", "smoke", "--out", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    assert "note: 2 of the file's 9 frames are at no step of the world (0.1 s)" in r.stderr
    tracks = json.loads((tmp_path / "out" / "report.json").read_text())["tracks"]
    assert (tracks["frames_in_file"], tracks["frames_unused"], tracks["headings_used"]) == (9, 2, False)
    # headings after the start: read, and said to be unused by a strategy that fits positions
    head = _write(tmp_path, "trajectory,t,x,y,light_x,light_y,heading\n"
                  + "".join(f"{k},{i / 10:g},{i},{k},30,{k},0.1\n" for k in range(3) for i in range(6)), "h.csv")
    r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(head), "--scale", "smoke", "--out", str(tmp_path / "h")])
    assert r.exit_code == 0, r.output
    assert "fits positions, so the file's headings after each start are not used" in r.stderr
    assert json.loads((tmp_path / "h" / "report.json").read_text())["tracks"]["headings_used"] is False
    r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(head), "--scale", "smoke", "--strategy", "lm",
                                  "--out", str(tmp_path / "h-lm")])
    assert r.exit_code == 0, r.output
    assert "headings after each start are not used" not in r.stderr and "frames are at no step" not in r.stderr
    assert json.loads((tmp_path / "h-lm" / "report.json").read_text())["tracks"]["headings_used"] is True


def test_one_long_recording_is_fitted_with_a_runs_budget(tmp_path):
    """A file of one trajectory gets EEA's number of estimation phases (the scale's trajectories),
    the later ones refitting the whole bank, not the budget of a run's first cycle alone (with
    which the hand-written seeker's one track was fitted to 2.4 cm)."""
    from robotom.actors import load_actor
    from robotom.config import scale_config

    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker", world)
    scene = decode(world, random_placements(world, 1, np.random.default_rng(7)))
    write_tracks(tmp_path / "one.csv", scene, observe_actor(world, actor, scene), world.dt)
    r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(tmp_path / "one.csv"), "--out", str(tmp_path / "fit")],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "fit" / "report.json").read_text())
    history = report["history"]
    assert len(history) == scale_config("quick", "car").observer.trajectories and {h["trajectories"] for h in history} == {1}
    assert report["fit"]["tom_single"]["mean"] < 0.5 < report["fit"]["straight_line"]["mean"]


def test_frames_far_apart_get_a_note_that_times_are_read_in_seconds(tmp_path):
    """A file in milliseconds is a valid file of a very slow tracker: its frames land 1000 times as
    many steps apart, and the fit is that much longer. Frames sparser than SPARSE_GAP_STEPS steps in
    the median are noted before the work; a camera's file is not."""
    from robotom.tracks import SPARSE_GAP_STEPS, read_tracks

    world = make_world("car")
    every = _write(tmp_path, f"{HEADER}\n" + "".join(f"0,{i / 10:g},{i},0,30,0\n" for i in range(7)), "every.csv")
    assert read_tracks(every, world).median_gap == 1.0
    sparse_rows = "".join(f"{k},{3 * i:g},{4 * i},{k},30,{k}\n" for k in range(2) for i in range(3))  # a frame every 3 s
    sparse = _write(tmp_path, f"{HEADER}\n{sparse_rows}", "sparse.csv")
    assert read_tracks(sparse, world).median_gap == 30.0 > SPARSE_GAP_STEPS
    noted = []
    for p in (every, sparse):
        r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(p), "--scale", "smoke", "--out", str(tmp_path / p.stem)])
        assert r.exit_code == 0, r.output
        noted.append("read in seconds" in r.stderr)
    assert noted == [False, True]
