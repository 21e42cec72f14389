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


@pytest.mark.parametrize("tool, args, message", [
    ("heading_flips", ["--seeds", "x"], "--seeds"), ("heading_flips", ["--noise", "0"], "--noise"),
    ("exact_warm", ["--seeds", "x"], "--seeds"), ("exact_warm", ["--noise", "-1"], "--noise"),
    ("joint_optimum", ["--seeds", "1-"], "--seeds"), ("joint_optimum", ["--seeds", "5-2"], "--seeds"), ("joint_optimum", ["--noise", "nan"], "--noise"),
])
def test_the_tools_refuse_bad_arguments_in_one_line(capsys, tool, args, message):
    assert _load(tool).main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1


@pytest.fixture
def own_registry(monkeypatch):
    """The strategies the diagnostic registers are gone after the test (the registry as it was)."""
    from robotom import strategies

    monkeypatch.setattr(strategies, "STRATEGIES", dict(strategies.STRATEGIES))


def test_exact_warm_fits_its_twins_to_the_actors_exact_poses(own_registry):
    """The diagnostic's twins differ from the default only in their warm track: the actor's own
    poses under the bank's lights, whatever the track shows."""
    from robotom.actors import load_actor, observe_actor
    from robotom.placement import decode, random_placements
    from robotom.strategies import Bank, get_strategy
    from robotom.worlds import make_world

    ew = _load("exact_warm")
    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker", world)
    scene = decode(world, random_placements(world, 3, np.random.default_rng(0)))
    noisy = observe_actor(world, actor, scene) + 5.0  # a track far off: the twin does not look at it
    for base, name in (("oe-pf", "exact-joint"), ("oe-warm", "exact-onestep")):
        twin = get_strategy(ew.exact_twin(base, name, world, actor))
        assert isinstance(twin, type(get_strategy(base)))  # the base's fit, started elsewhere
        np.testing.assert_array_equal(twin.warm_track(Bank(scene, noisy), None), observe_actor(world, actor, scene))
    ew.exact_twin("oe-pf", "exact-joint", world, actor)  # registered again for the next seed's actor: no error


def test_exact_warm_prints_its_table_and_the_same_numbers_twice(capsys, own_registry):
    ew = _load("exact_warm")
    assert ew.main(["--env", "car", "--seeds", "0", "--scale", "smoke"]) == 0
    first = capsys.readouterr().out
    assert first.startswith("| seed | default: % of extent (gap) | joint fit, exact poses") and "\n| 0 | " in first
    assert ew.main(["--env", "car", "--seeds", "0", "--scale", "smoke"]) == 0
    assert capsys.readouterr().out == first


def test_joint_optimum_scores_every_fit_and_the_output_error_keeps_the_actor(capsys):
    """One row per seed, a cell per fit; the output error started at the actor stays at it (its
    search gap on the bank, the free run's distance over the actor's own, about 1), so a fit that
    leaves the actor has its optimum elsewhere."""
    jo = _load("joint_optimum")
    assert jo.main(["--env", "car", "--seeds", "0", "--scale", "smoke"]) == 0
    out = capsys.readouterr().out
    assert "| seed | " + " | ".join(jo.ROWS) + " |" in out
    row = next(line for line in out.splitlines() if line.startswith("| 0 | "))
    cells = dict(zip(jo.ROWS, [c.strip() for c in row.strip("|").split("|")[1:]]))
    assert len(cells) == len(jo.ROWS)
    gap = float(cells["output error from the actor"].split("(")[1].rstrip(")"))
    assert 0.5 < gap < 1.2  # at most a little nearer the noisy track than the actor, and no farther
