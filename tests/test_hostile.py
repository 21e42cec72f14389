"""Property-based: whatever is thrown at the loaders and the command line, the contract holds.

The contract (README, "What robotom promises"): exit status 2, one line
``robotom: error: ...`` on standard error, no traceback, nothing written;
or, for input that is valid, the command gets to its work with a finite,
in-range value.
"""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robotom import cli
from robotom.actors import CallableActor, observe_actor
from robotom.controller import Controller
from robotom.errors import ActorError
from robotom.worlds import Scene, make_world

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def assert_one_line_error(result):
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    err = result.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("robotom: error: "), result.stderr
    assert "Traceback" not in result.output


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=20,
)


@pytest.fixture(scope="module")
def valid_controller(learned_actor):
    return learned_actor("car")[0].to_dict()


def simulate(path):
    return CliRunner().invoke(cli.main, ["simulate", "--env", "car", "--controller", str(path), "--light", "30", "10",
                                         "--steps", "5"])


@SETTINGS
@given(data=st.binary(max_size=3000))
def test_any_bytes_as_a_controller_file(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("bytes") / "actor.json"
    path.write_bytes(data)
    r = simulate(path)
    assert_one_line_error(r)
    assert r.stdout == ""
    assert str(path) in r.stderr


@SETTINGS
@given(doc=json_values)
def test_any_json_document_as_a_controller_file(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("json") / "actor.json"
    path.write_text(json.dumps(doc))
    assert_one_line_error(simulate(path))


@SETTINGS
@given(key=st.sampled_from(["format", "version", "world", "layers", "weights", "biases", "transfer"]), value=json_values,
       where=st.integers(0, 3))
def test_a_valid_controller_with_one_field_replaced(tmp_path_factory, valid_controller, key, value, where):
    doc = json.loads(json.dumps(valid_controller))
    if key in ("weights", "biases") and isinstance(doc[key], list) and where < len(doc[key]):
        doc[key][where] = value  # one layer's matrix or vector
    else:
        doc[key] = value
    path = tmp_path_factory.mktemp("mutated") / "actor.json"
    path.write_text(json.dumps(doc))
    r = simulate(path)
    if r.exit_code == 0:  # still a valid controller: then it is the right shape and finite
        ctrl = Controller.from_dict(doc)
        assert np.all(np.isfinite(ctrl.params))
        rows = r.stdout.strip().splitlines()
        assert rows[0] == "t,x,y,heading" and len(rows) == 7
        assert all(math.isfinite(float(v)) for row in rows[1:] for v in row.split(","))
    else:
        assert_one_line_error(r)


actor_outputs = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(), st.complex_numbers(), st.text(max_size=5),
    st.lists(st.one_of(st.integers(), st.floats(), st.complex_numbers(), st.text(max_size=3), st.none(),
                       st.lists(st.floats(), max_size=3)), max_size=4),
    st.tuples(st.floats(), st.floats()),
    st.builds(lambda a, b: np.array([a, b]), st.floats(), st.floats()),
    st.just(object()),
)


@SETTINGS
@given(out=actor_outputs)
def test_whatever_an_actor_returns_is_a_clean_actor_error_or_a_finite_path(out):
    world = make_world("car")
    actor = CallableActor(lambda s: out, "tests:generated")
    try:
        traj = observe_actor(world, actor, Scene.make([[30.0, 10.0]]), steps=3)
    except ActorError as exc:
        assert "\n" not in str(exc) and "tests:generated" in str(exc)
        return
    assert traj.shape == (1, 4, 3) and np.all(np.isfinite(traj))


class ReachedWork(Exception):
    """The command validated everything and started its work."""


def _reached(*args, **kwargs):
    raise ReachedWork


NUMERIC = {
    "run": ("--seed",),
    "observe": ("--seed", "--trajectories", "--generations", "--iterations"),
    "study": ("--seeds", "--threshold", "--trajectories", "--iterations"),
    "reproduce": ("--runs", "--seed", "--workers"),
    "simulate": ("--light", "--start", "--steps", "--trap"),
}
BASE = {
    "run": ["--env", "car", "--scale", "smoke"],
    "observe": ["--env", "car", "--actor", "helper_actors:seeker", "--scale", "smoke"],
    "study": ["--env", "car", "--scale", "smoke"],
    "reproduce": ["--envs", "car", "--scale", "smoke"],
    "simulate": ["--env", "car", "--controller", "helper_actors:seeker"],
}
NARGS = {"--light": 2, "--start": 3, "--trap": 2}
odd_numbers = st.one_of(
    st.sampled_from(["nan", "-nan", "inf", "-inf", "1e400", "-1e400", "1e308", "1e-400", "-0", "0", "-1", "", " ",
                     "0x10", "1_000", "١", "True", "None", "3.5", "1e6", "1000001", "2**64"]),
    st.integers(-(10**30), 10**30).map(str),
    st.floats().map(repr),
    st.text(max_size=6),
)


@SETTINGS
@given(command=st.sampled_from(sorted(NUMERIC)), data=st.data())
def test_any_value_of_a_numeric_option(tmp_path_factory, monkeypatch, command, data):
    from robotom import pipeline, reproduce, study
    from robotom import actors as actors_module

    for mod, name in ((pipeline, "run"), (pipeline, "observe"), (study, "study"), (reproduce, "reproduce"),
                      (actors_module, "observe_actor")):
        monkeypatch.setattr(mod, name, _reached)
    option = data.draw(st.sampled_from(NUMERIC[command]))
    values = [data.draw(odd_numbers) for _ in range(NARGS.get(option, 1))]
    out = tmp_path_factory.mktemp("opt") / "out"
    args = [command, *BASE[command], option, *values]
    if command == "simulate":
        if option != "--light":
            args += ["--light", "30", "10"]
    else:
        args += ["--out", str(out)]
    r = CliRunner().invoke(cli.main, args)
    if isinstance(r.exception, ReachedWork):  # valid: every value finite and in its documented range
        for v in values:
            x = float(v)
            assert math.isfinite(x)
            if option in ("--light", "--start", "--trap"):
                assert abs(x) <= 1e6
            if option in ("--threshold",):
                assert x > 0
            if option in ("--seeds", "--runs", "--workers", "--steps", "--trajectories", "--iterations", "--generations"):
                assert x >= 1
            if option == "--seed":
                assert x >= 0
    else:
        assert_one_line_error(r)
    assert not out.exists()  # nothing written, valid or not (the work never ran)
