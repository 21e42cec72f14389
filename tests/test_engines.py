"""The actor in the engines the paper used (Enki here; PhysX in test_engine_physx.py).

Skipped where Enki is not installed, unless ROBOTOM_REQUIRE_ENGINES is set
(as `.ci/run` does), where a missing engine fails.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from robotom.cli import main
from robotom.config import RunConfig, embodied
from robotom.engines import ENGINES, engine_world
from robotom.errors import RobotomError
from robotom.rollout import rollout
from robotom.worlds import make_world
from robotom.worlds.base import Scene


def _need(engine):
    try:
        ENGINES[engine].bodies()
        from robotom.engines import require_engine

        require_engine(engine)
    except (ImportError, RobotomError) as exc:
        if os.environ.get("ROBOTOM_REQUIRE_ENGINES"):
            raise
        pytest.skip(f"{engine} is not installed here: {exc}")


@pytest.fixture(scope="module")
def physx():
    _need("physx")


@pytest.fixture(scope="module")
def enki():
    _need("enki")
    from robotom.engines import enki

    return enki


EPUCK = make_world("epuck")
LAYERS = (2, 4, 2)


def _nets(n, seed=0, scale=1.0):
    return np.random.default_rng(seed).normal(0.0, scale, (n, 22))


def _scene(k, seed=1):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-np.pi, np.pi, k)
    return Scene.make(40 * np.c_[np.cos(a), np.sin(a)], starts=np.c_[rng.normal(0, 3, (k, 2)), rng.uniform(-3, 3, k)])


def test_without_noise_enki_realises_the_commanded_wheel_speeds(enki):
    b = enki.EnkiEpucks(EPUCK, np.zeros((3, 3)), np.array([1, 2, 3], dtype=np.uint64), noise=False)
    u = np.array([[1.0, 1.0], [-0.3, 0.7], [0.25, -1.0]])
    for _ in range(5):
        b.step(u)
        np.testing.assert_allclose(b.encoders(), 12.8 * u, rtol=0, atol=1e-12)
    # full speed straight ahead: 12.8 cm/s for 0.1 s per step, exactly as Enki integrates it
    np.testing.assert_allclose(b.poses()[0], [5 * 1.28, 0.0, 0.0], atol=1e-12)


def test_with_noise_each_wheel_is_off_by_up_to_five_percent_as_enki_says(enki):
    b = enki.EnkiEpucks(EPUCK, np.zeros((50, 3)), np.arange(50, dtype=np.uint64), noise=True)
    ratios = []
    for _ in range(4):
        b.step(np.full((50, 2), 0.5))
        ratios.append(b.encoders() / 6.4)
    r = np.array(ratios)
    assert r.min() >= 0.95 and r.max() < 1.05
    assert r.std() > 0.02  # uniform on +-5 %: std 0.029
    # the factors Enki applied are the ones its generator gives for the seeds robotom chose
    seeds = np.array([1234567, 2**63 - 25], dtype=np.uint64)
    f = enki.noise_factors(seeds)
    c = enki.EnkiEpucks(EPUCK, np.zeros((2, 3)), seeds, noise=True)
    c._streams = [_Fixed(int(s)) for s in seeds]
    c.step(np.full((2, 2), 0.5))
    np.testing.assert_allclose(c.encoders(), 6.4 * f, rtol=1e-15)


class _Fixed:
    def __init__(self, value):
        self.value = value

    def integers(self, lo, hi):
        return self.value


def test_the_same_seed_gives_the_same_path_and_a_robot_does_not_depend_on_its_batch(enki):
    world = engine_world(EPUCK, "enki", noise=True)
    nets, scene = _nets(3), _scene(4)
    a = rollout(world, nets, LAYERS, scene)
    assert np.array_equal(a, rollout(world, nets, LAYERS, scene))
    alone = rollout(world, nets[2:3], LAYERS, scene.subset([1]))
    assert np.array_equal(alone[0, 0], a[2, 1])
    quiet = rollout(engine_world(EPUCK, "enki", noise=False), nets, LAYERS, scene)
    assert not np.array_equal(a, quiet)  # the noise is on by default and off when asked


def test_paths_are_the_same_in_a_fresh_process(enki, tmp_path):
    code = (
        "import numpy as np, sys\n"
        "from robotom.engines import engine_world\nfrom robotom.rollout import rollout\n"
        "from robotom.worlds import make_world\nfrom robotom.worlds.base import Scene\n"
        "w = engine_world(make_world('epuck'), 'enki', True)\n"
        "p = np.random.default_rng(0).normal(0, 1, (2, 22))\n"
        "np.save(sys.argv[1], rollout(w, p, (2, 4, 2), Scene.make([[30.0, 20.0], [-10.0, 35.0]])))\n"
    )
    paths = [tmp_path / f"{i}.npy" for i in range(2)]
    for p in paths:
        subprocess.run([sys.executable, "-c", code, str(p)], check=True)
    here = rollout(engine_world(EPUCK, "enki", True), np.random.default_rng(0).normal(0, 1, (2, 22)), LAYERS,
                   Scene.make([[30.0, 20.0], [-10.0, 35.0]]))
    assert np.load(paths[0]).tobytes() == np.load(paths[1]).tobytes() == here.tobytes()


# Measured on 20 random networks x 8 lights (robotom compare-worlds --env epuck): mean per-step gap
# 0.33 cm free running (Enki moves along the heading half a step ahead, with the last step's turn
# rate), 0.019 cm one step from Enki's pose. The tolerances leave a margin of about 1.5.
FREE_RUN_TOLERANCE_CM = 0.5
ONE_STEP_TOLERANCE_CM = 0.03


def test_the_fast_epuck_agrees_with_enki_to_the_stated_tolerance(enki):
    from robotom.engines.calibrate import Probe, agreement

    a = agreement(EPUCK, "enki", Probe(controllers=10, lights=4, seed=3))
    assert a["noise_off"]["mean_cm"] < FREE_RUN_TOLERANCE_CM
    assert a["onestep"]["mean_cm"] < ONE_STEP_TOLERANCE_CM
    assert a["noise_on"]["mean_cm"] > a["noise_off"]["mean_cm"]  # Enki's noise moves paths further


def test_calibration_recovers_enkis_epuck_constants(enki):
    from robotom.engines.calibrate import Probe, calibrate

    c = calibrate(EPUCK, "enki", Probe(controllers=10, lights=4, seed=5))
    assert c["fitted"]["max_wheel_speed"] == pytest.approx(12.8, rel=5e-3)
    assert c["fitted"]["axle"] == pytest.approx(5.1, rel=5e-3)
    # and a fast world with a wrong body is put back
    wrong = make_world("epuck", axle=6.0, max_wheel_speed=11.0)
    from robotom.engines.calibrate import _transitions, _residual

    p, layers, scene = Probe(controllers=6, lights=3, seed=5).make(EPUCK)
    traj = rollout(engine_world(EPUCK, "enki", False), p, layers, scene)
    pose, y, nxt = _transitions(EPUCK, p, layers, scene, traj)
    assert np.abs(_residual(wrong, pose, y, nxt)).mean() > 5 * np.abs(_residual(EPUCK, pose, y, nxt)).mean()


def test_a_python_actor_and_a_stateful_one_live_in_enki(enki):
    from robotom.actors import load_actor, observe_actor
    from robotom.embodiment import EmbodimentConfig, actor_world

    world = actor_world(EPUCK, EmbodimentConfig(engine="enki"))
    scene = Scene.make([[35.0, 10.0], [-20.0, 30.0]])
    for spec in ("robotom.braitenberg:epuck_seeker", "robotom.braitenberg:epuck_seeker_lag()"):
        actor = load_actor(spec, world)
        traj = observe_actor(world, actor, scene)
        assert traj.shape == (2, EPUCK.steps + 1, 3)
        closest = np.linalg.norm(traj[..., :2] - scene.lights[:, None], axis=-1).min(axis=1)
        assert (closest < 8).all(), closest  # the seekers reach the light in Enki too
        assert np.array_equal(traj, observe_actor(world, actor, scene))


# Measured on 20 random networks x 8 lights (robotom compare-worlds --env car, --env car-trap): mean
# per-step gap 1.37 and 1.76 cm free running, 0.34 and 0.25 cm one step from PhysX's pose; nearly all of it is the heuristic's Euler
# step, which an exact kinematic tricycle misses by as much (src/robotom/engines/physx.py).
CAR_FREE_RUN_TOLERANCE_CM = 2.0
CAR_ONE_STEP_TOLERANCE_CM = 0.5


def test_the_fast_car_agrees_with_physx_and_calibrates_to_its_body(physx):
    from robotom.engines.calibrate import Probe, agreement, calibrate

    probe = Probe(controllers=6, lights=3, seed=3)
    for env in ("car", "car-trap"):
        a = agreement(make_world(env), "physx", probe)
        assert a["noise_off"]["mean_cm"] < CAR_FREE_RUN_TOLERANCE_CM, env
        assert a["onestep"]["mean_cm"] < CAR_ONE_STEP_TOLERANCE_CM, env
        assert "noise_on" not in a  # PhysX has no noise of its own
    car = make_world("car")
    c = calibrate(car, "physx", probe)
    assert c["fitted"]["max_speed"] == pytest.approx(40.0, rel=0.06)
    assert c["fitted"]["max_steering"] == pytest.approx(3.0, rel=0.06)
    # a car built for another body is seen as that body
    fast = make_world("car", max_speed=30.0)
    c = calibrate(fast, "physx", probe)
    assert c["fitted"]["max_speed"] == pytest.approx(30.0, rel=0.06)


def test_a_python_actor_lives_in_physx(physx):
    from robotom.actors import load_actor, observe_actor
    from robotom.embodiment import EmbodimentConfig, actor_world

    car = make_world("car")
    world = actor_world(car, EmbodimentConfig(engine="physx"))
    scene = Scene.make([[40.0, 15.0], [-25.0, 30.0]])
    actor = load_actor("robotom.braitenberg:car_seeker", world)
    traj = observe_actor(world, actor, scene)
    fast = observe_actor(car, actor, scene)
    closest = np.linalg.norm(traj[..., :2] - scene.lights[:, None], axis=-1).min(axis=1)
    assert (closest < 8).all(), closest
    assert not np.array_equal(traj, fast)  # it is PhysX, not the fast world


def test_world_options_are_checked_in_one_line():
    r = CliRunner().invoke(main, ["run", "--env", "car", "--world", "enki", "--scale", "smoke", "--out", "x"])
    assert r.exit_code != 0 and "enki holds only epuck, not car" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(main, ["run", "--env", "car", "--world", "bullet", "--out", "x"])
    assert r.exit_code == 2 and "bullet" in r.output
    with pytest.raises(RobotomError, match="unknown world 'bullet'"):
        embodied(RunConfig(), engine="bullet")
    for where in ("fast", "physx"):  # nothing to turn off: said, not silently recorded
        r = CliRunner().invoke(main, ["run", "--env", "car", "--world", where, "--no-engine-noise", "--out", "x"])
        assert r.exit_code != 0 and "has no noise of its own" in r.output and "Traceback" not in r.output


def test_a_body_the_engine_cannot_have_is_refused_before_any_work(tmp_path):
    r = CliRunner().invoke(main, ["run", "--env", "epuck", "--world", "enki", "--actor-body", "axle=4.5",
                                  "--scale", "smoke", "--out", str(tmp_path / "x")])
    assert r.exit_code != 0 and "axle 5.1, which --actor-body cannot change" in r.output
    assert "Traceback" not in r.output and not (tmp_path / "x").exists()


def test_a_missing_enki_is_a_one_line_error_saying_how_to_install_it(monkeypatch):
    from robotom.engines import enki

    monkeypatch.setitem(sys.modules, "pyenki", None)  # import pyenki fails
    monkeypatch.setattr(enki, "SYSTEM_DIRS", ())
    with pytest.raises(RobotomError, match="apt-get install python3-enki2"):
        enki.load_pyenki()


def test_compare_worlds_prints_the_gap_and_the_calibration(enki):
    r = CliRunner().invoke(main, ["compare-worlds", "--env", "epuck", "--controllers", "4", "--lights", "2", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)["engines"]["enki"]
    assert d["agreement"]["noise_off"]["mean_cm"] < FREE_RUN_TOLERANCE_CM
    assert set(d["calibration"]["fitted"]) == {"max_wheel_speed", "axle"}
    r = CliRunner().invoke(main, ["compare-worlds", "--env", "epuck", "--controllers", "3", "--lights", "2"])
    assert r.exit_code == 0 and "epuck in enki" in r.output and "calibration" in r.output
    r = CliRunner().invoke(main, ["compare-worlds", "--env", "car", "--controllers", "10000", "--lights", "10000"])
    assert r.exit_code == 2 and "at most 40000 paths" in r.output and "Traceback" not in r.output


def test_bench_times_the_engine_beside_the_fast_kernel(enki):
    from robotom.bench import BenchConfig, bench_world, format_table

    rows = [r for r in bench_world("epuck", BenchConfig(lights=(1,), candidates=2, min_seconds=0.0, jax=False))
            if r["what"] == "engine"]
    assert len(rows) == 1 and rows[0]["engine_name"] == "enki" and (rows[0]["P"], rows[0]["K"]) == (20, 8)
    r = rows[0]
    assert r["robotom"] > r["engine"] > 0 and r["us_per_robot_step"] == pytest.approx(1e6 / r["engine"])
    assert "| epuck | enki | 20 | 8 | 150 |" in format_table(rows)


@pytest.mark.slow
@pytest.mark.parametrize("env, engine", [("epuck", "enki"), ("car", "physx")])
def test_run_with_the_actor_in_an_engine_beats_the_straight_line(env, engine, request, tmp_path):
    request.getfixturevalue(engine)
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "robotom", "run", "--env", env, "--world", engine, "--scale", "quick",
                        "--seed", "1", "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["config"]["embodiment"]["engine"] == engine
    assert rep["actor"]["world"]["engine"] == engine and rep["actor"]["checked_in"] == engine
    assert rep["actor"]["reach_check"]["passed"]  # it reaches the light where it lives
    e = rep["errors"]
    assert e["tom_ensemble"]["mean"] < 0.5 * e["straight_line"]["mean"]
    assert rep["heldout"]["approach"]["tom_single"]["mean"] < rep["heldout"]["approach"]["straight_line"]["mean"]


@pytest.mark.slow
@pytest.mark.parametrize("env, engine", [("epuck", "enki"), ("car", "physx")])
def test_a_reproduce_in_an_engine_killed_part_way_resumes_to_the_same_result(env, engine, request, tmp_path):
    from killing import kill_when

    request.getfixturevalue(engine)
    cmd = [sys.executable, "-m", "robotom.cli", "reproduce", "--scale", "smoke", "--runs", "1", "--world", engine,
           "--envs", env, "--workers", "1"]
    kill_when(cmd + ["--out", str(tmp_path / "killed")],
              tmp_path / f".killed.robotom-partial/checkpoints/{env}/run_00/eea.ckpt.npz")
    subprocess.run(cmd + ["--out", str(tmp_path / "killed")], check=True, capture_output=True)
    subprocess.run(cmd + ["--out", str(tmp_path / "whole")], check=True, capture_output=True)
    for f in (f"runs/{env}/run_00/report.json", f"runs/{env}/run_00/data.npz", "table3.json"):
        assert (tmp_path / "killed" / f).read_bytes() == (tmp_path / "whole" / f).read_bytes(), f
    t3 = json.loads((tmp_path / "whole" / "table3.json").read_text())
    assert t3[env]["actor_world"] == engine
