"""Controller files: round trip, and clear errors for bad files."""

import json
import math
import time

import numpy as np
import pytest

from robotom.controller import Controller, forward, layer_sizes, n_params
from robotom.errors import RobotomError
from robotom.worlds import make_world


def make(world="car", hidden=(4,), seed=0):
    w = make_world(world)
    layers = layer_sizes(w.n_inputs, hidden, w.n_outputs)
    return Controller(world, layers, np.random.default_rng(seed).normal(size=n_params(layers)))


def test_n_params_counts_weights_and_one_bias_per_neuron():
    assert n_params((2, 4, 2)) == 2 * 4 + 4 + 4 * 2 + 2
    assert n_params((4, 4, 2)) == 30


def test_forward_is_arctan_of_weighted_sum_plus_bias():
    c = make(hidden=())
    (w,), (b,) = c.unpack()
    x = np.array([0.3, 0.8])
    expected = 2 / math.pi * np.arctan(w @ x + b)
    np.testing.assert_allclose(c(x), expected)
    assert np.all(np.abs(forward(np.full(6, 50.0), (2, 2), x)) < 1)


def test_round_trip(tmp_path):
    c = make("car-trap", hidden=(3, 2))
    c.save(tmp_path / "c.json")
    data = json.loads((tmp_path / "c.json").read_text())
    assert data["layers"] == [4, 3, 2, 2] and data["world"] == "car-trap"
    assert len(data["weights"]) == 3 and len(data["weights"][0]) == 3 and len(data["weights"][0][0]) == 4
    d = Controller.load(tmp_path / "c.json", make_world("car-trap"))
    np.testing.assert_array_equal(d.params, c.params)
    assert d.layers == c.layers


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.update(format="other"), "not a robotom controller"),
        (lambda d: d.update(version=9), "unsupported version"),
        (lambda d: d.update(layers=[2, "x", 2]), "positive integers"),
        (lambda d: d["weights"].pop(), "need 2 weight matrices"),
        (lambda d: d["weights"][0].pop(), r"weights have shape \[3, 2\], expected \[4, 2\]"),
        (lambda d: d["biases"][1].append(1.0), r"biases have shape \[3\], expected \[2\]"),
        (lambda d: d["weights"][1][0].__setitem__(0, "a"), "layer 1, row 0, column 0: weights must be numbers, not a string"),
    ],
)
def test_malformed_files_get_clear_errors(tmp_path, mutate, message):
    data = make().to_dict()
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(RobotomError, match=message):
        Controller.load(path, make_world("car"))


def test_non_finite_and_non_json_and_wrong_world(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(make().to_dict().__repr__())
    with pytest.raises(RobotomError, match="not valid JSON"):
        Controller.load(path)
    data = make().to_dict()
    data["biases"][0][0] = float("nan")
    path.write_text(json.dumps(data))  # json writes NaN, which Python reads back
    with pytest.raises(RobotomError, match="non-finite"):
        Controller.load(path)
    make().save(path)
    with pytest.raises(RobotomError, match="made for world 'car', not 'epuck'"):
        Controller.load(path, make_world("epuck"))
    with pytest.raises(RobotomError, match="cannot read controller"):
        Controller.load(tmp_path / "missing.json")


# -- any bytes in a controller file: a controller or one line naming the file ---
def _good_text():
    return json.dumps(make().to_dict())


def _first_weight(replacement):
    """The file's text with its first weight written as ``replacement``."""
    data = make().to_dict()
    marker = 123.25
    data["weights"][0][0][0] = marker
    return json.dumps(data).replace(repr(marker), replacement, 1)


def _with(mutate):
    data = make().to_dict()
    mutate(data)
    return json.dumps(data)


BAD_FILES = {
    "garbage": (bytes(range(256)) * 8, r"not UTF-8 text \(byte 0x80 at offset 128\)"),
    "latin-1": (_good_text().replace('"car"', '"caf\u00e9"').encode("latin-1"), r"not UTF-8 text \(byte 0xe9"),
    "utf-16 with BOM": (_good_text().encode("utf-16"), r"not UTF-8 text \(UTF-16"),
    "array 100,000 deep": (b"[" * 100_000 + b"]" * 100_000, r"JSON nested too deep \(more than 32 levels, line 1\)"),
    "object 100,000 deep": (b'{"a":' * 100_000 + b"1" + b"}" * 100_000, "nested too deep"),
    "deep on line 40": (b"[\n" * 40 + b"]" * 40, r"nested too deep \(more than 32 levels, line 33\)"),
    "5001-digit integer": (_first_weight("1" + "0" * 5000).encode(), r"integer 100000000000\.\.\. \(5001 digits\) is out of float range"),
    "10**400 as an integer": (_first_weight(str(10**400)).encode(), r"\(401 digits\) is out of float range"),
    "10**310 as an integer": (_first_weight(str(10**310)).encode(), r"layer 0, row 0, column 0: weights must be within float range, not a 311-digit integer"),
    "1e400 literal": (_first_weight("1e400").encode(), r"number 1e400 is out of float range"),
    "NaN literal": (_first_weight("NaN").encode(), r"non-finite number NaN"),
    "-Infinity literal": (_first_weight("-Infinity").encode(), r"non-finite number -Infinity"),
    "weight as a string": (_first_weight('"1.5"').encode(), r"layer 0, row 0, column 0: weights must be numbers, not a string"),
    "weight as a boolean": (_first_weight("true").encode(), r"weights must be numbers, not a boolean \(true\)"),
    "bias as null": (_with(lambda d: d["biases"][1].__setitem__(1, None)).encode(), r"layer 1, bias 1: biases must be numbers, not null"),
    "bias as a boolean": (_with(lambda d: d["biases"][0].__setitem__(0, False)).encode(), r"biases must be numbers, not a boolean \(false\)"),
    "version true": (_with(lambda d: d.update(version=True)).encode(), r"'version' must be the integer 1, not a boolean \(true\)"),
    "version 1.0": (_with(lambda d: d.update(version=1.0)).encode(), r"'version' must be the integer 1, not the number 1.0"),
    "version as a string": (_with(lambda d: d.update(version="1")).encode(), r"'version' must be the integer 1, not a string"),
    "format as a list": (_with(lambda d: d.update(format=["robotom-controller"])).encode(), "not a robotom controller"),
    "layer size true": (_with(lambda d: d.update(layers=[2, True, 2])).encode(), "positive integers"),
    "layer size 10**200": (_with(lambda d: d.update(layers=[2, 10**200, 2])).encode(), r"positive integers \(at most 100000\)"),
    "ragged row": (_with(lambda d: d["weights"][0][3].extend([0.0] * 3)).encode(), "layer 0, row 3 has 5 numbers, expected 2"),
    "short row": (_with(lambda d: d["weights"][1][1].pop()).encode(), "layer 1, row 1 has 3 numbers, expected 4"),
    "row as a number": (_with(lambda d: d["weights"][0].__setitem__(2, 0.5)).encode(), r"layer 0, row 2: weights must be a list of 2 numbers, not the number 0.5"),
    "duplicate key": (_good_text().replace('"version": 1', '"version": 1, "version": 1').encode(), "duplicate key 'version'"),
    "other transfer": (_good_text().replace("2/pi*arctan", "tanh").encode(), "unsupported transfer function 'tanh'"),
    "a JSON list": (b"[1, 2, 3]", "expected a JSON object, not a list"),
    "empty": (b"", r"not valid JSON \(Expecting value, line 1\)"),
    "unterminated string": (b'{"format": "' + b'\\"' * 100_000, "not valid JSON"),
    # (made when the test runs: 20 MB)
    "10-million-number row": (
        lambda: _with(lambda d: d["weights"][0].__setitem__(1, [0] * 10_000_000)).encode(), r"too large for a controller file \(over 4 MiB\)"
    ),
    "oversized, blank": (lambda: b" " * (4 * 1024 * 1024 + 1), "too large for a controller file"),
}


@pytest.mark.parametrize("raw, message", BAD_FILES.values(), ids=BAD_FILES.keys())
def test_any_bytes_get_one_line_naming_the_file(tmp_path, raw, message):
    path = tmp_path / "actor.json"
    path.write_bytes(raw() if callable(raw) else raw)
    with pytest.raises(RobotomError, match=message) as info:
        Controller.load(path, make_world("car"))
    text = str(info.value)
    assert text.startswith(f"{path}: ") and "\n" not in text and len(text) < 300, text
    assert type(info.value) is RobotomError


def test_a_row_of_ten_million_numbers_is_reported_by_its_shape_quickly():
    row = [0.0] * 10_000_000
    ragged, wide = make().to_dict(), make().to_dict()
    ragged["weights"][0][1] = row
    wide["weights"][0] = [row] * 4
    t0 = time.perf_counter()
    with pytest.raises(RobotomError, match=r"^c.json: layer 0, row 1 has 10000000 numbers, expected 2$"):
        Controller.from_dict(ragged, "c.json")
    with pytest.raises(RobotomError, match=r"weights have shape \[4, 10000000\], expected \[4, 2\]"):
        Controller.from_dict(wide, "c.json")
    assert time.perf_counter() - t0 < 0.05  # lengths only: no number is looked at


def test_files_just_within_the_bounds_load(tmp_path):
    # A UTF-8 byte order mark, integers, and numbers at the edges of float range are fine.
    data = make().to_dict()
    data["weights"][0][0] = [1, -(10**308)]
    data["biases"][0][0] = 1.7e308
    data["biases"][1][0] = 5e-324
    path = tmp_path / "c.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(data).encode())
    c = Controller.load(path, make_world("car"))
    assert c.params[0] == 1.0 and c.params[1] == -1e308 and c.params[8] == 1.7e308
    # A file padded close to the size limit still loads.
    path.write_bytes(json.dumps(data).encode() + b" " * (4 * 1024 * 1024 - 2000))
    assert Controller.load(path).layers == (2, 4, 2)


def test_the_world_name_in_a_message_stays_one_short_line(tmp_path):
    data = make().to_dict()
    data["world"] = "line\n" * 10_000
    path = tmp_path / "c.json"
    path.write_text(json.dumps(data))
    with pytest.raises(RobotomError, match="made for world 'line") as info:
        Controller.load(path, make_world("car"))
    assert "\n" not in str(info.value) and len(str(info.value)) < 300


def test_mangled_files_give_a_controller_or_one_line(tmp_path):
    # A small seeded fuzz: bytes changed, inserted or cut anywhere in a good file.
    rng = np.random.default_rng(0)
    good = bytearray(json.dumps(make().to_dict()).encode())
    path = tmp_path / "c.json"
    alphabet = b'[]{}",:.-+eE0123456789 \\\nntrufalsNaIy\x00\xff\xc3'
    for _ in range(400):
        raw = bytearray(good)
        for _ in range(int(rng.integers(1, 4))):
            at = int(rng.integers(len(raw)))
            what = rng.integers(3)
            if what == 0:
                raw[at] = alphabet[rng.integers(len(alphabet))]
            elif what == 1:
                raw[at:at] = bytes(alphabet[i] for i in rng.integers(len(alphabet), size=int(rng.integers(1, 6))))
            else:
                del raw[at : at + int(rng.integers(1, 20))]
        path.write_bytes(bytes(raw))
        try:
            Controller.load(path, make_world("car"))
        except RobotomError as exc:
            assert str(exc).startswith(str(path)) and "\n" not in str(exc), str(exc)


def test_a_lagged_network_round_trips_and_runs_with_its_motor_state(tmp_path):
    from robotom.actors import observe_actor
    from robotom.rollout import rollout
    from robotom.worlds import Scene

    world = make_world("epuck")
    plain = make("epuck")
    lagged = Controller("epuck", plain.layers, np.concatenate([plain.params, [0.8, 0.5]]))
    assert lagged.lagged and not plain.lagged and "with motor lag" in lagged.name
    lagged.save(tmp_path / "l.json")
    data = json.loads((tmp_path / "l.json").read_text())
    assert data["motor_lag"] == [0.8, 0.5]
    back = Controller.load(tmp_path / "l.json", world)
    np.testing.assert_array_equal(back.params, lagged.params)
    # stepped one call at a time (World.observe, the path of engine worlds), from a fresh state
    # each trajectory, it is the kernel's lagged network
    scene = Scene.make([[30.0, 10.0], [-20.0, 25.0]])
    fast = rollout(world, lagged.params[None], lagged.layers, scene)[0]
    slow = world.observe(lagged, scene)
    np.testing.assert_allclose(slow, fast, atol=1e-9)
    assert np.abs(fast - rollout(world, plain.params[None], plain.layers, scene)[0]).max() > 1.0
    np.testing.assert_array_equal(observe_actor(world, lagged, scene), fast)
    for bad, msg in (([0.8], "list of two numbers"), ([0.8, 1.5], r"lie in \[0, 0.99\]"), ([0.8, "x"], "motor_lag 1")):
        data["motor_lag"] = bad
        (tmp_path / "b.json").write_text(json.dumps(data))
        with pytest.raises(RobotomError, match=msg):
            Controller.load(tmp_path / "b.json", world)


def test_a_delayed_network_round_trips_and_runs_with_its_past_readings(tmp_path):
    from robotom.actors import observe_actor
    from robotom.rollout import rollout
    from robotom.worlds import Scene

    world = make_world("car")
    plain = make("car")
    delayed = Controller("car", plain.layers, np.concatenate([plain.params, [2.5]]))
    assert delayed.delayed and not delayed.lagged and delayed.model == "delay" and plain.model == "network"
    assert "with sensor delay" in delayed.name
    delayed.save(tmp_path / "d.json")
    data = json.loads((tmp_path / "d.json").read_text())
    assert data["sensor_delay"] == 2.5 and "motor_lag" not in data
    back = Controller.load(tmp_path / "d.json", world)
    np.testing.assert_array_equal(back.params, delayed.params)
    # stepped one call at a time from a fresh state each trajectory, it is the kernel's delayed network
    scene = Scene.make([[30.0, 10.0], [-20.0, 25.0]])
    fast = rollout(world, delayed.params[None], delayed.layers, scene)[0]
    np.testing.assert_allclose(world.observe(delayed, scene), fast, atol=1e-9)
    assert np.abs(fast - rollout(world, plain.params[None], plain.layers, scene)[0]).max() > 1.0
    np.testing.assert_array_equal(observe_actor(world, delayed, scene), fast)
    for bad, msg in ((5.0, r"lie in \[0, 4\]"), (-0.5, r"lie in \[0, 4\]"), ("x", "sensor_delay must be numbers")):
        data["sensor_delay"] = bad
        (tmp_path / "b.json").write_text(json.dumps(data))
        with pytest.raises(RobotomError, match=msg):
            Controller.load(tmp_path / "b.json", world)
    # with motor lags as well: the lags, then the delay
    data["sensor_delay"], data["motor_lag"] = 1.5, [0.5, 0.7]
    (tmp_path / "b.json").write_text(json.dumps(data))
    both = Controller.load(tmp_path / "b.json", world)
    assert both.model == "lag+delay" and both.lagged and both.delayed and "motor lag and sensor delay" in both.name
    np.testing.assert_array_equal(both.params[-3:], [0.5, 0.7, 1.5])
    fast = rollout(world, both.params[None], both.layers, scene)[0]
    np.testing.assert_allclose(world.observe(both, scene), fast, atol=1e-9)


def test_an_architecture_that_clips_is_never_taken_for_the_papers_and_survives_pickling():
    import pickle

    from robotom.controller import Layers, clips, model_class

    plain, clipped = layer_sizes(2, (4,), 2), layer_sizes(2, (4,), 2, "clip")
    assert plain == (2, 4, 2) and hash(plain) == hash((2, 4, 2)) and not clips(plain)
    assert clipped != (2, 4, 2) and clipped != plain and clips(clipped) and list(clipped) == [2, 4, 2]
    assert len({plain, clipped}) == 2  # a cache keyed by the architecture keeps them apart
    assert pickle.loads(pickle.dumps(clipped)) == clipped  # Ray and the process executor pickle it
    assert clips(Layers(clipped)) and not clips(Layers(clipped, "arctan"))
    assert "clip" in repr(clipped) and repr(plain) == "(2, 4, 2)"
    with pytest.raises(AttributeError):
        clipped.output = "arctan"
    with pytest.raises(RobotomError, match="unknown output transfer 'tanh'"):
        Layers((2, 4, 2), "tanh")
    n = n_params(plain)
    assert [model_class(n + k, clipped) for k in (0, 2, 1, 3)] == ["clip", "clip+lag", "clip+delay", "clip+lag+delay"]
    # a clipped network's outputs are its output layer's sums clipped; the hidden layer is arctan
    params = np.random.default_rng(0).normal(0, 1.0, n)
    x = np.random.default_rng(1).uniform(-3, 3, (200, 2))
    w1, b1 = params[:8].reshape(4, 2), params[8:12]
    w2, b2 = params[12:20].reshape(2, 4), params[20:22]
    z = (2 / np.pi) * np.arctan(x @ w1.T + b1) @ w2.T + b2
    np.testing.assert_allclose(forward(params, clipped, x), np.clip(z, -1, 1), rtol=0, atol=1e-12)
    assert 0 < np.mean(np.abs(z) > 1) < 1
