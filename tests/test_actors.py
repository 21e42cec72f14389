"""Actors given as controller files or MODULE:NAME: loaded, checked, run; the observer sees only poses."""

import signal
import threading
import time

import numpy as np
import pytest

from robotom.actors import CallableActor, load_actor, observe_actor
from robotom.controller import Controller
from robotom.errors import ActorError
from robotom.worlds import Scene, make_world
from click.testing import CliRunner
from robotom.cli import main

NEEDS_ALARM = pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="the actor timeout needs SIGALRM")


def test_a_controller_file_and_a_callable_load_and_run(tmp_path, learned_actor):
    world = make_world("car")
    ctrl, _ = learned_actor("car")
    ctrl.save(tmp_path / "actor.json")
    loaded = load_actor(str(tmp_path / "actor.json"), world)
    assert isinstance(loaded, Controller)
    scene = Scene.make([[40.0, 10.0]])
    np.testing.assert_array_equal(observe_actor(world, loaded, scene), observe_actor(world, ctrl, scene))
    seeker = load_actor("helper_actors:seeker", world)
    assert isinstance(seeker, CallableActor) and seeker.name == "helper_actors:seeker"
    traj = observe_actor(world, seeker, scene)
    assert traj.shape == (1, world.steps + 1, 3)
    # It drives towards the light.
    assert np.linalg.norm(traj[0, -1, :2] - [40, 10]) < np.linalg.norm(traj[0, 0, :2] - [40, 10]) - 10


@pytest.mark.parametrize(
    "spec, message",
    [
        ("helper_actors:raises", "raised RuntimeError: motor driver failure"),
        ("helper_actors:wrong_shape", "returned 3 values, expected 2"),
        ("helper_actors:returns_nan", "non-finite"),
        ("helper_actors:not_callable", "is not callable"),
        ("helper_actors:missing", "has no attribute"),
    ],
)
def test_a_misbehaving_actor_is_named_in_one_line(spec, message):
    with pytest.raises(ActorError, match=message) as info:
        load_actor(spec, make_world("car"))
    assert "\n" not in str(info.value)


def test_an_actor_failing_mid_trajectory_is_caught_by_the_world():
    world = make_world("car")
    actor = load_actor("helper_actors:late_nan", world)  # passes the probe
    with pytest.raises(ActorError, match="non-finite"):
        observe_actor(world, actor, Scene.make([[40.0, 0.0]]))


# -- actors are untrusted code: whatever they do ends in one line naming them ---
@pytest.mark.parametrize(
    "spec, message",
    [
        ("helper_actors:returns_none", "returned None, expected 2 numbers"),
        ("helper_actors:returns_complex", "returned a complex number"),
        ("helper_actors:returns_complex_array", "returned a complex number"),
        ("helper_actors:returns_huge_int", "returned an integer out of float range"),
        ("helper_actors:bad_float", r"returned a _BadFloat whose float\(\) raised ArithmeticError: no float for you"),
        ("helper_actors:returns_nested", "returned a nested sequence"),
        ("helper_actors:returns_strings", r"returned a str \(value 0\), expected 2 numbers"),
        ("helper_actors:returns_bools", "returned a boolean"),
        ("helper_actors:exits_five", r"called sys.exit\(5\)"),
        ("helper_actors:raises_multiline", "raised ValueError: first line second line xxx"),
        ("helper_exit_at_import:actor", r"importing 'helper_exit_at_import' called sys.exit\(3\)"),
    ],
)
def test_untrusted_actors_get_one_line_errors(spec, message):
    with pytest.raises(ActorError, match=message) as info:
        load_actor(spec, make_world("car"))
    text = str(info.value)
    assert text.startswith(f"actor {spec}") and "\n" not in text and len(text) < 300, text


def test_an_actor_exiting_mid_run_is_an_error_not_an_exit():
    world = make_world("car")
    actor = load_actor("helper_actors:exits_zero", world)  # passes the probe
    with pytest.raises(ActorError, match=r"^actor helper_actors:exits_zero called sys.exit\(0\)$"):
        observe_actor(world, actor, Scene.make([[40.0, 0.0]]))


@NEEDS_ALARM
def test_an_actor_that_never_returns_is_stopped_by_its_timeout():
    world = make_world("car")
    handler = signal.getsignal(signal.SIGALRM)
    actor = load_actor("helper_actors:sleeps_forever", world, timeout=0.2)  # the probe returns
    assert actor.timeout == 0.2
    t0 = time.monotonic()
    with pytest.raises(ActorError, match=r"^actor helper_actors:sleeps_forever did not return within 0.2 s$"):
        observe_actor(world, actor, Scene.make([[40.0, 0.0]]))
    assert time.monotonic() - t0 < 5
    # The previous handler is back and no timer is left running.
    assert signal.getsignal(signal.SIGALRM) is handler
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


@NEEDS_ALARM
def test_the_timeout_leaves_a_callers_own_timer_and_handler_alone():
    fired = []
    previous = signal.signal(signal.SIGALRM, lambda *a: fired.append(1))
    try:
        signal.setitimer(signal.ITIMER_REAL, 30.0)
        world = make_world("car")
        actor = load_actor("helper_actors:seeker", world, timeout=0.5)
        observe_actor(world, actor, Scene.make([[40.0, 0.0]]))
        left, _ = signal.getitimer(signal.ITIMER_REAL)
        assert 25 < left <= 30 and not fired
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_actors_run_off_the_main_thread_without_a_timeout():
    world = make_world("car")
    result = []
    thread = threading.Thread(target=lambda: result.append(observe_actor(world, load_actor("helper_actors:seeker", world), Scene.make([[40.0, 0.0]]))))
    thread.start()
    thread.join()
    assert result and result[0].shape == (1, world.steps + 1, 3)


@NEEDS_ALARM
def test_keyboard_interrupt_stays_an_interruption():
    world = make_world("car")
    with pytest.raises(KeyboardInterrupt):
        observe_actor(world, CallableActor(_interrupted, "m:f"), Scene.make([[40.0, 0.0]]))
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


def _interrupted(sensors):
    raise KeyboardInterrupt


def test_what_an_actor_prints_goes_to_standard_error(capsys):
    world = make_world("car")
    actor = load_actor("helper_actors:prints", world)
    observe_actor(world, actor, Scene.make([[40.0, 0.0]]), steps=3)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("actor says hello") == 4  # the probe and three steps


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("spec", ["helper_actors:seeker", "file"])
def test_a_simulation_that_overflows_is_an_error_that_says_so(spec, tmp_path, learned_actor):
    world = make_world("car")
    if spec == "file":  # a network: the kernel path
        learned_actor("car")[0].save(tmp_path / "a.json")
        spec = str(tmp_path / "a.json")
    actor = load_actor(spec, world)
    from robotom.errors import RobotomError

    with pytest.raises(RobotomError, match="left the range of floating point") as info:
        observe_actor(world, actor, Scene.make([[-1e308, 0.0]], starts=[[1e308, 0.0, 0.0]]))
    assert not isinstance(info.value, ActorError)  # the simulator's overflow, not the actor's fault


def test_a_factory_gives_every_trajectory_a_fresh_actor():
    from robotom.worlds import Scene

    world = make_world("car")
    scene = Scene.make([[100.0, 50.0], [100.0, 50.0]])  # the same experiment twice
    made = load_actor("helper_actors:counter()", world)
    traj = observe_actor(world, made, scene)
    np.testing.assert_array_equal(traj[0], traj[1])  # each starts with its own, fresh state
    shared = load_actor("helper_actors:shared_counter", world)
    traj = observe_actor(world, shared, scene)
    assert not np.allclose(traj[0], traj[1])  # without a factory the state carries over


def test_the_lagged_delayed_and_slow_seekers_are_not_the_memoryless_one():
    from robotom.worlds import Scene

    world = make_world("car")
    scene = Scene.make([[100.0, 50.0]])
    plain = observe_actor(world, load_actor("robotom.braitenberg:car_seeker", world), scene)
    for spec in ("robotom.braitenberg:car_seeker_lag()", "robotom.braitenberg:car_seeker_delay()",
                 "robotom.braitenberg:car_seeker_slow()"):
        other = observe_actor(world, load_actor(spec, world), scene)
        assert np.abs(other - plain).max() > 1.0, spec
        np.testing.assert_array_equal(other, observe_actor(world, load_actor(spec, world), scene))


@pytest.mark.parametrize("spec, fragment", [
    ("helper_actors:factory_raises()", "making an actor raised RuntimeError"),
    ("helper_actors:factory_not_callable()", "is not callable"),
    ("helper_actors:nope()", "has no attribute"),
])
def test_a_bad_factory_is_a_one_line_error(spec, fragment):
    r = CliRunner().invoke(main, ["simulate", "--env", "car", "--controller", spec, "--light", "100", "50"])
    assert r.exit_code == 2 and fragment in r.stderr and "Traceback" not in r.output, r.output
    assert len(r.stderr.strip().splitlines()) == 1


def test_slow_sensors_filter_the_readings():
    from robotom.braitenberg import SensorLag

    seen = []
    slow = SensorLag(lambda s: seen.append(np.array(s)) or [0.0, 0.0], 0.8)
    for reading in ([1.0, 0.0], [0.0, 1.0], [0.0, 1.0]):
        slow(np.array(reading))
    np.testing.assert_allclose(seen, [[1.0, 0.0], [0.8, 0.2], [0.64, 0.36]])
    with pytest.raises(ValueError):
        SensorLag(lambda s: s, 1.0)
