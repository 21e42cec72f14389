"""The measurement scripts in tools/ that the README quotes: they run, and refuse bad arguments clearly."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_heading_flips_counts_the_steps_heading_the_wrong_way():
    hf = _load("heading_flips")
    truth = np.zeros((1, 5, 3))
    poses = truth.copy()
    poses[0, 2:4, 2] = np.pi  # two of the four steps after the start reversed
    poses[0, 4, 2] = 1.0  # off, but by less than pi/2
    assert hf.flip_share(poses, truth) == 0.5
    assert hf.seed_list("0-2,7") == [0, 1, 2, 7]


def test_heading_flips_prints_its_table_and_the_same_numbers_twice(capsys):
    hf = _load("heading_flips")
    assert hf.main(["--env", "car-trap", "--seeds", "0", "--scale", "smoke"]) == 0
    first = capsys.readouterr().out
    assert "| seed | smoothed track (oe-eiv) | particles (oe-pf) |" in first and "| median |" in first
    assert hf.main(["--env", "car-trap", "--seeds", "0", "--scale", "smoke"]) == 0
    assert capsys.readouterr().out == first


@pytest.mark.parametrize("args, message", [(["--seeds", "x"], "--seeds"), (["--noise", "0"], "--noise")])
def test_heading_flips_refuses_bad_arguments_in_one_line(capsys, args, message):
    hf = _load("heading_flips")
    assert hf.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1
