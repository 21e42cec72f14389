"""Controller files: round trip, and clear errors for bad files."""

import json
import math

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
        (lambda d: d["weights"][1][0].__setitem__(0, "a"), "must be numbers"),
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
