"""The command line: outputs users rely on, and every error path."""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from robotom.cli import main
from robotom.controller import Controller


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def assert_clean_error(result, *fragments):
    assert result.exit_code == 2, result.output
    text = result.stderr
    assert "Traceback" not in text
    for f in fragments:
        assert f in text, text


def test_info_json_lists_the_world():
    r = invoke("info", "--env", "epuck", "--json")
    assert r.exit_code == 0
    d = json.loads(r.stdout)
    assert d["axle"] == 5.1 and d["inputs"] == ["left_light", "right_light"] and d["dt"] == 0.1
    r = invoke("info", "--env", "car-trap")
    assert "left_trap" in r.stdout and "max_steering" in r.stdout


def test_simulate_prints_csv():
    r = invoke("simulate", "--env", "car", "--controller", "helper_actors:seeker", "--light", 40, 20, "--steps", 30)
    assert r.exit_code == 0, r.output
    lines = r.stdout.strip().splitlines()
    assert lines[0] == "t,x,y,heading" and len(lines) == 32
    t, x, y, h = map(float, lines[-1].split(","))
    assert t == pytest.approx(3.0) and y > 0 and h > 0  # it turned left, towards the light
    assert lines[1] == "0,0.000000,0.000000,0.000000"


def test_simulate_a_saved_controller_with_start_and_trap(tmp_path):
    layers = (4, 4, 2)
    c = Controller("car-trap", layers, np.random.default_rng(0).normal(size=30))
    c.save(tmp_path / "c.json")
    r = invoke("simulate", "--env", "car-trap", "--controller", tmp_path / "c.json", "--light", 30, 0, "--start", 1, 2, 0.5, "--trap", 10, 0, "--steps", 5)
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines()[1].startswith("0,1.000000,2.000000,0.500000")
    assert "no trap sensors" not in r.stderr


def test_simulate_says_a_trap_changes_nothing_in_a_world_without_trap_sensors():
    args = ("simulate", "--controller", "helper_actors:seeker", "--light", 40, 20, "--steps", 5)
    with_trap = invoke(*args, "--env", "car", "--trap", 10, 0)
    assert with_trap.exit_code == 0, with_trap.output
    assert "car has no trap sensors, so --trap changes nothing" in with_trap.stderr
    assert with_trap.stdout == invoke(*args, "--env", "car").stdout  # the same path, as said


@pytest.mark.parametrize(
    "spec, fragment",
    [
        ("helper_actors:raises", "actor helper_actors:raises raised RuntimeError: motor driver failure"),
        ("helper_actors:wrong_shape", "returned 3 values, expected 2"),
        ("helper_actors:returns_nan", "returned a non-finite output"),
        ("helper_actors:late_nan", "actor helper_actors:late_nan returned a non-finite output"),
        ("helper_actors:not_callable", "is not callable"),
        ("helper_actors:missing", "has no attribute 'missing'"),
        ("no_such_module_xyz:f", "cannot import 'no_such_module_xyz'"),
        ("nonsense", "expected a controller file or MODULE:NAME"),
        ("missing.json", "cannot read controller missing.json"),
    ],
)
def test_bad_actors_get_one_line_errors(spec, fragment):
    r = invoke("simulate", "--env", "car", "--controller", spec, "--light", 40, 0)
    assert_clean_error(r, fragment)
    assert len(r.stderr.strip().splitlines()) == 1


def test_mismatched_controller_file(tmp_path):
    Controller("car", (2, 2), np.zeros(6)).save(tmp_path / "c.json")
    r = invoke("simulate", "--env", "car-trap", "--controller", tmp_path / "c.json", "--light", 1, 1)
    assert_clean_error(r, "made for world 'car', not 'car-trap'")
    (tmp_path / "bad.json").write_text("{not json")
    r = invoke("simulate", "--env", "car", "--controller", tmp_path / "bad.json", "--light", 1, 1)
    assert_clean_error(r, "not valid JSON")


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["info", "--env", "mars"], "unknown world 'mars'"),
        (["simulate", "--env", "car", "--controller", "helper_actors:seeker", "--light", "1", "nan"], "not a finite number"),
        (["simulate", "--env", "car", "--controller", "helper_actors:seeker", "--light", "1", "inf"], "not a finite number"),
        (["simulate", "--env", "car", "--controller", "helper_actors:seeker", "--light", "1", "1", "--steps", "0"], "--steps"),
        (["run", "--env", "car", "--seed", "-1", "--out", "x"], "--seed"),
        (["run", "--env", "car", "--scale", "huge", "--out", "x"], "--scale"),
        (["run", "--env", "car"], "--out"),
        (["observe", "--env", "car", "--actor", "helper_actors:seeker", "--trajectories", "0", "--out", "x"], "--trajectories"),
        (["observe", "--env", "car", "--actor", "helper_actors:seeker", "--strategy", "paper", "--trajectories", "5", "--generations", "3", "--out", "x"], "generations (3) must be at least the number of trajectories (5)"),
        (["observe", "--env", "car", "--actor", "helper_actors:seeker", "--metric", "l7", "--out", "x"], "--metric"),
        (["run", "--env", "car", "--hidden", "0", "--out", "x"], "--hidden"),
        (["study", "--env", "car", "--hidden", "4,x", "--out", "x"], "--hidden"),
        (["fit", "--env", "car", "--tracks", "t.csv", "--hidden", "65", "--out", "x"], "--hidden"),
    ],
)
def test_bad_options_exit_2_without_traceback(args, fragment, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = invoke(*args)
    assert_clean_error(r, fragment)
    assert not (tmp_path / "x").exists()


def test_observe_writes_report_and_models_and_is_deterministic(tmp_path):
    args = ["observe", "--env", "car", "--actor", "helper_actors:seeker", "--trajectories", 3, "--generations", 150, "--seed", 4]
    r = invoke(*args, "--out", tmp_path / "a")
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["env"] == "car" and report["seed"] == 4 and report["command"] == "observe"
    for k in ("straight_line", "tom_single", "tom_ensemble"):
        assert np.isfinite(report["heldout"][k]["mean"])
    assert report["config"]["observer"]["trajectories"] == 3
    assert report["actor"]["spec"] == "helper_actors:seeker"
    best = Controller.load(tmp_path / "a" / "models" / "best.json")
    assert best.layers == (2, 4, 2)
    assert len(list((tmp_path / "a" / "models").glob("model_*.json"))) == 5
    invoke(*args, "--out", tmp_path / "b")
    for f in ("report.json", "models/best.json", "models/model_4.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()


def test_actor_failing_mid_run_leaves_no_output(tmp_path):
    r = invoke("observe", "--env", "car", "--actor", "helper_actors:late_nan", "--trajectories", 2, "--generations", 10, "--out", tmp_path / "o")
    assert_clean_error(r, "late_nan", "non-finite")
    assert not (tmp_path / "o").exists()


def test_console_script_runs_as_installed():
    r = subprocess.run([sys.executable, "-m", "robotom.cli", "info", "--env", "nope"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "robotom: error: unknown world 'nope' (known: car, car-trap, epuck)"


@pytest.mark.slow
def test_run_quick_end_to_end(tmp_path):
    r = invoke("run", "--env", "car", "--seed", 1, "--out", tmp_path)
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["scale"] == "quick" and report["version"]
    errors = report["errors"]
    for k in ("straight_line", "tom_single", "tom_ensemble"):
        assert len(errors[k]["per_trap"]) == 100
        assert errors[k]["mean"] == pytest.approx(np.mean(errors[k]["per_trap"]))
    assert report["actor"]["reach_check"]["passed"]
    Controller.load(tmp_path / "actor.json")
    Controller.load(tmp_path / "models" / "best.json")
    assert "tom_single" in r.stderr and "ratio to straight line" in r.stderr
    # The default observer identifies the actor, so its models lure it
    # closer to the traps than the straight line (seeds 0-19 all do).
    assert errors["tom_single"]["mean"] < 0.5 * errors["straight_line"]["mean"]
    assert errors["tom_ensemble"]["mean"] < 0.5 * errors["straight_line"]["mean"]
    assert report["heldout"]["tom_single"]["mean"] < 0.1 * report["heldout"]["path_extent"]


def test_observe_takes_the_lm_iterations_and_the_strategy(tmp_path):
    base = ["observe", "--env", "car", "--actor", "helper_actors:seeker", "--trajectories", 2]
    r = invoke(*base, "--iterations", 3, "--out", tmp_path / "lm")
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "lm" / "report.json").read_text())
    assert report["config"]["observer"]["strategy"] == "lm"
    assert report["config"]["observer"]["lm_iterations"] == 3
    assert [h["iteration"] for h in report["history"]] == [3, 6]
    r = invoke(*base, "--strategy", "paper", "--generations", 20, "--out", tmp_path / "es")
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "es" / "report.json").read_text())
    assert [h["generation"] for h in report["history"]] == [10, 20]
    assert_clean_error(invoke(*base, "--iterations", 0, "--out", tmp_path / "x"), "--iterations")


def test_the_command_line_takes_its_choices_from_the_registries(tmp_path):
    from robotom.strategies import STRATEGIES, register_strategy
    from robotom.strategies.restarts import RestartsStrategy

    class Mine(RestartsStrategy):
        name = "mine-restarts"
        description = "a user's strategy"

    register_strategy(Mine(), overwrite=True)
    try:
        help_text = invoke("observe", "--help").output
        for name in STRATEGIES:
            assert name in help_text
        r = invoke("observe", "--env", "car", "--actor", "helper_actors:seeker", "--trajectories", 2, "--generations", 4,
                   "--strategy", "mine-restarts", "--scale", "smoke", "--out", tmp_path / "mine")
        assert r.exit_code == 0, r.output
        report = json.loads((tmp_path / "mine" / "report.json").read_text())
        assert report["config"]["observer"]["strategy"] == "mine-restarts"
    finally:
        STRATEGIES.pop("mine-restarts")
    assert_clean_error(invoke("observe", "--env", "car", "--actor", "helper_actors:seeker", "--strategy", "mine-restarts",
                              "--out", tmp_path / "x"), "mine-restarts")
    assert_clean_error(invoke("run", "--env", "car", "--metric", "l3", "--out", tmp_path / "y"), "l3")


# -- actors are untrusted code: one line, exit 2, clean standard output ---------
NEEDS_ALARM = pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="the actor timeout needs SIGALRM")
UNTRUSTED = [
    ("helper_actors:returns_none", [], "returned None, expected 2 numbers"),
    ("helper_actors:returns_complex", [], "returned a complex number"),
    ("helper_actors:returns_huge_int", [], "returned an integer out of float range"),
    ("helper_actors:bad_float", [], "whose float() raised ArithmeticError"),
    ("helper_actors:returns_nested", [], "returned a nested sequence"),
    ("helper_actors:exits_zero", [], "called sys.exit(0)"),
    ("helper_actors:exits_five", [], "called sys.exit(5)"),
    ("helper_actors:raises_multiline", [], "raised ValueError: first line second line"),
    pytest.param("helper_actors:sleeps_forever", ["--actor-timeout", 0.2], "did not return within 0.2 s", marks=NEEDS_ALARM),
    ("helper_exit_at_import:actor", [], "importing 'helper_exit_at_import' called sys.exit(3)"),
]


def assert_one_line_actor_error(result, spec, fragment):
    assert_clean_error(result, fragment)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"robotom: error: actor {spec}"), result.stderr


@pytest.mark.parametrize("spec, extra, fragment", UNTRUSTED)
def test_simulate_with_an_untrusted_actor_fails_in_one_line(spec, extra, fragment):
    r = invoke("simulate", "--env", "car", "--controller", spec, "--light", 40, 0, *extra)
    assert_one_line_actor_error(r, spec, fragment)
    assert r.stdout == ""


@pytest.mark.parametrize("spec, extra, fragment", UNTRUSTED)
def test_observe_with_an_untrusted_actor_fails_in_one_line_and_writes_nothing(tmp_path, spec, extra, fragment):
    r = invoke("observe", "--env", "car", "--actor", spec, "--trajectories", 2, "--generations", 10, "--out", tmp_path / "o", *extra)
    assert_one_line_actor_error(r, spec, fragment)
    assert not (tmp_path / "o").exists()


@NEEDS_ALARM
def test_study_takes_the_actor_timeout():
    r = invoke("study", "--env", "car", "--seeds", 1, "--scale", "smoke", "--actor", "helper_actors:sleeps_forever", "--actor-timeout", 0.2)
    assert_one_line_actor_error(r, "helper_actors:sleeps_forever", "did not return within 0.2 s")


def test_what_an_actor_prints_goes_to_stderr_and_the_csv_stays_clean():
    r = invoke("simulate", "--env", "car", "--controller", "helper_actors:prints", "--light", 40, 0, "--steps", 5)
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[0] == "t,x,y,heading" and len(lines) == 7
    assert all(len([float(v) for v in line.split(",")]) == 4 for line in lines[1:])
    assert r.stderr.count("actor says hello") == 6  # the probe and five steps


def _run_installed(*args, cwd):
    import os
    from pathlib import Path

    import robotom

    paths = [str(Path(robotom.__file__).parents[1]), str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}
    return subprocess.run([sys.executable, "-m", "robotom.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd, env=env, timeout=120)


@NEEDS_ALARM
def test_a_real_process_keeps_its_csv_clean_and_stops_untrusted_actors(tmp_path):
    r = _run_installed("simulate", "--env", "car", "--controller", "helper_prints_at_import:actor", "--light", 40, 0, "--steps", 3, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "t,x,y,heading" and len(r.stdout.splitlines()) == 5
    assert "imported, says hello" in r.stderr and r.stderr.count("called, says hello") == 4
    for spec, extra, fragment in [
        ("helper_exit_at_import:actor", [], "called sys.exit(3)"),
        ("helper_actors:exits_zero", [], "called sys.exit(0)"),
        ("helper_actors:sleeps_forever", ["--actor-timeout", 0.3], "did not return within 0.3 s"),
    ]:
        r = _run_installed("simulate", "--env", "car", "--controller", spec, "--light", 40, 0, *extra, cwd=tmp_path)
        assert r.returncode == 2 and r.stdout == "", (spec, r.stdout, r.stderr)
        assert r.stderr.splitlines() == [r.stderr.strip()] and r.stderr.startswith(f"robotom: error: actor {spec}") and fragment in r.stderr, r.stderr


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "soon"])
def test_the_actor_timeout_must_be_a_positive_finite_number(value):
    r = invoke("simulate", "--env", "car", "--controller", "helper_actors:seeker", "--light", 40, 0, "--actor-timeout", value)
    assert_clean_error(r, "--actor-timeout")
    assert r.stdout == ""


def test_simulate_stdout_is_the_csv_whatever_the_actor_writes_to_file_descriptor_1():
    r = subprocess.run([sys.executable, "-m", "robotom", "simulate", "--env", "car", "--controller", "helper_actors:fd_writer",
                        "--light", "30", "10", "--steps", "3"], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=os.path.dirname(__file__) + os.pathsep + os.environ.get("PYTHONPATH", "")))
    assert r.returncode == 0, r.stderr
    rows = r.stdout.splitlines()
    assert rows[0] == "t,x,y,heading" and len(rows) == 5, r.stdout
    assert "junk on fd 1" in r.stderr and "thread spam" in r.stderr


@pytest.mark.parametrize("command", ["observe", "study"])
def test_what_an_actor_writes_to_file_descriptor_1_goes_to_standard_error(tmp_path, command):
    args = ["--out", str(tmp_path / "o")] if command == "observe" else ["--seeds", "1"]
    r = subprocess.run([sys.executable, "-m", "robotom", command, "--env", "car", "--actor", "helper_actors:fd_writer_seeker",
                        "--scale", "smoke", *args], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=os.path.dirname(__file__) + os.pathsep + os.environ.get("PYTHONPATH", "")))
    assert r.returncode == 0, r.stderr
    assert "junk on fd 1" in r.stderr and "junk on fd 1" not in r.stdout
    if command == "study":  # standard output is the table, and nothing else
        assert r.stdout.startswith("| world |"), r.stdout[:300]


@pytest.mark.parametrize("hidden", ["\u00b2", "4,\u00b3", "\u0664", "\x1c4", "9" * 5000])
def test_hidden_sizes_are_ascii_whole_numbers(hidden, tmp_path):
    r = invoke("run", "--env", "car", "--out", tmp_path / "o", "--hidden", hidden)
    assert_clean_error(r, "--hidden", *(["layer sizes"] if len(hidden) < 100 else []))  # a long value is cut short
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_running_out_of_memory_is_one_line(tmp_path, monkeypatch):
    from robotom import pipeline

    def too_big(*args, **kwargs):
        raise MemoryError("Unable to allocate 1.18 GiB for an array with shape (24, 3, 50000, 2, 22)")

    monkeypatch.setattr(pipeline, "run", too_big)
    r = CliRunner().invoke(main, ["run", "--env", "car", "--scale", "smoke", "--out", str(tmp_path / "o")])
    assert_clean_error(r, "out of memory (Unable to allocate 1.18 GiB")
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_a_fifo_or_device_as_a_controller_file_is_refused_not_waited_on(tmp_path):
    fifo = tmp_path / "actor.json"
    os.mkfifo(fifo)
    for spec, fragment in ((str(fifo), "not a regular file"), ("/dev/zero", "expected a controller file")):
        r = invoke("simulate", "--env", "car", "--controller", spec, "--light", 30, 10)
        assert_clean_error(r, fragment)


def test_plain_robotom_shows_the_help():
    r = subprocess.run([sys.executable, "-m", "robotom"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("Usage: robotom") and "Commands:" in r.stdout and r.stderr == ""


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["study", "--env", "car", "--strategy", "lm,lm"], "names lm more than once"),
        (["study", "--env", "car", "--metric", "position, position"], "names position more than once"),
        (["study", "--env", "car", "--strategy", "lm,,oe"], "'lm,,oe' has an empty name between commas"),
        (["study", "--env", "car", "--exploration", "eea,"], "'eea,' has an empty name between commas"),
        (["reproduce", "--envs", "car,,epuck", "--scale", "smoke"], "'car,,epuck' has an empty name between commas"),
        (["reproduce", "--envs", "car,car", "--scale", "smoke"], "names a world twice"),
        (["reproduce", "--envs", "car", "--executor", "ray", "--address", "127.0.0.1:1", "--scale", "smoke"],
         "no Ray cluster answers there"),
        (["observe", "--env", "car", "--actor", "helper_actors:seeker", "--iterations", str(10**7)], "--iterations"),
        (["observe", "--env", "car", "--actor", "helper_actors:seeker", "--generations", str(10**10)], "--generations"),
        (["observe", "--env", "car", "--actor", "helper_actors:seeker", "--actor-timeout", "1e30"], "--actor-timeout"),
        (["run", "--env", "car", "--seed", str(2**64)], "--seed"),
        (["run", "--env", "car", "--seed", "9" * 5000], "..."),  # a huge value is not repeated whole
        (["observe", "--env", "car", "--actor", "helper_actors:control_chars"], "bad\\x00byte \\x1b[31mred"),
    ],
)
def test_more_bad_input_gets_one_line(args, fragment, tmp_path):
    if args[0] == "study" or "--out" not in args:
        args = [*args, "--out", str(tmp_path / "out")]
    r = invoke(*args)
    assert_clean_error(r, fragment)
    assert len(r.stderr.strip().splitlines()) == 1 and "\x1b" not in r.stderr and "\x00" not in r.stderr
    assert len(r.stderr) < 700
    assert not (tmp_path / "out").exists()


def test_observe_with_the_delayed_network_writes_a_delay_that_simulate_runs(tmp_path):
    """--model delay: the models written carry their sensor delay, report.json names the class,
    and simulate runs a saved delayed model as the kernel's rollout does."""
    from robotom.rollout import rollout
    from robotom.worlds import Scene, make_world

    r = invoke("observe", "--env", "car", "--actor", "robotom.braitenberg:car_seeker_delay()", "--trajectories", 3,
               "--model", "delay", "--out", tmp_path / "d")
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "d" / "report.json").read_text())
    assert report["config"]["observer"]["model"] == "delay"
    best = json.loads((tmp_path / "d" / "models" / "best.json").read_text())
    assert 0.0 <= best["sensor_delay"] <= 4.0
    model = Controller.load(tmp_path / "d" / "models" / "best.json")
    assert model.delayed
    r = invoke("simulate", "--env", "car", "--controller", tmp_path / "d" / "models" / "best.json",
               "--light", 40, 20, "--steps", 30)
    assert r.exit_code == 0, r.output
    printed = np.array([list(map(float, line.split(",")))[1:] for line in r.stdout.strip().splitlines()[1:]])
    fast = rollout(make_world("car"), model.params[None], model.layers, Scene.make([[40.0, 20.0]]), 30)[0, 0]
    np.testing.assert_allclose(printed, fast, atol=1e-5)  # the CSV's six decimals


def test_the_models_hidden_layers_are_an_option(tmp_path):
    """--hidden 8: the observer's models are 2-8-2 networks, recorded as such, and predict."""
    r = invoke("observe", "--env", "car", "--actor", "helper_actors:seeker", "--trajectories", 3, "--hidden", "8",
               "--out", tmp_path / "h")
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "h" / "report.json").read_text())
    assert report["config"]["observer"]["hidden"] == [8]
    model = Controller.load(tmp_path / "h" / "models" / "best.json")
    assert model.layers == (2, 8, 2)
    held = report["heldout"]
    assert held["tom_single"]["mean"] < held["straight_line"]["mean"]


def test_the_noisy_default_is_the_worlds_own_for_networks_and_oe_warm_for_state(tmp_path):
    """Without --strategy a camera's track gets oe-pf in the cars and oe-warm in the e-puck
    (docs/camera.md, "The particle smoother"); a model with state (which errors in variables cannot
    fit) and a user's world without a choice of its own get oe-warm, --model auto the strategy of
    its EEA's class, the plain network; exact poses keep lm. A world whose strategy fits
    every class (oe) gets it for models with state too."""
    import dataclasses

    from robotom.worlds import WORLDS, register_world
    from robotom.worlds.car import CarWorld

    def strategy(env, *extra):
        out = tmp_path / f"{env}-{len(list(tmp_path.iterdir()))}"
        r = invoke("observe", "--env", env, "--actor", "helper_actors:seeker", "--trajectories", 1, "--iterations", 1,
                   "--scale", "smoke", *extra, "--out", out)
        assert r.exit_code == 0, r.output
        got = json.loads((out / "report.json").read_text())["config"]["observer"]
        assert f"observer: {got['strategy']}" in r.stderr  # the summary says which observer ran
        return got["strategy"]

    noisy = ("--positions-only", "--position-noise", 0.5)
    assert strategy("car", *noisy) == "oe-pf" and strategy("car-trap", "--frame-interval", 0.2) == "oe-pf"
    assert strategy("car") == "lm"
    assert strategy("car", *noisy, "--model", "lag") == "oe-warm"
    assert strategy("epuck", *noisy) == "oe-warm"
    # --model auto runs the plain network's EEA, and takes the strategy that serves it
    assert strategy("car", *noisy, "--model", "auto") == "oe-pf"
    assert strategy("car-trap", *noisy, "--model", "auto+clip") == "oe-pf"
    assert strategy("epuck", *noisy, "--model", "auto") == "oe-warm"

    @dataclasses.dataclass(frozen=True)
    class Slow(CarWorld):
        max_speed: float = 20.0

    @dataclasses.dataclass(frozen=True)
    class Mine(CarWorld):
        noisy_strategy = "oe"

    def broken():
        raise RuntimeError("needs a licence server")

    register_world("slow-car", Slow)
    register_world("my-car", Mine)
    register_world("broken", broken)
    try:
        assert strategy("slow-car", *noisy) == "oe-pf"  # inherited with the body
        assert strategy("my-car", *noisy) == "oe"
        # the world's strategy is the default for the classes it serves: oe fits any class,
        # oe-pf only plain networks (Strategy.serves)
        assert strategy("my-car", *noisy, "--model", "lag") == "oe"
        assert strategy("slow-car", *noisy, "--model", "delay") == "oe-warm"
        # (compared without whitespace: the help wraps lines at hyphens, "slow-" / "car")
        assert "oe-pfforcarandcar-trapandslow-car" in "".join(invoke("run", "--help").output.split())
        assert json.loads(invoke("info", "--env", "my-car", "--json").output)["noisy_strategy"] == "oe"
    finally:
        WORLDS.pop("slow-car")
        WORLDS.pop("my-car")
        WORLDS.pop("broken")
