"""The measurement scripts in tools/ that the README quotes: they run, and refuse bad arguments clearly."""

import importlib.util
import json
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


def test_actor_weights_fisher_test_gives_the_textbook_values():
    aw = _load("actor_weights")
    assert aw.fisher_two_sided(3, 1, 1, 3) == pytest.approx(0.4857, abs=1e-4)  # Fisher's tea tasting
    assert aw.fisher_two_sided(13, 3, 4, 20) == pytest.approx(7.375e-5, rel=1e-3)  # scipy.stats.fisher_exact's
    assert aw.fisher_two_sided(1, 0, 0, 1) == pytest.approx(1.0) and aw.fisher_two_sided(2, 2, 2, 2) == pytest.approx(1.0)


def _study_file(path, rows, actor=None):
    import json

    from robotom.config import scale_config

    path.write_text(json.dumps({"env": "car", "actor": actor, "config": scale_config("smoke", "car").to_dict(),
                                "rows": rows}))
    return str(path)


def test_actor_weights_splits_a_studys_runs_by_their_actors_largest_weight(tmp_path, capsys):
    """Each run's actor is learned again from the study's own configuration, so its largest weight
    is that of the actor the run observed; the summary counts each side's missed searches and
    failed runs."""
    from robotom.config import scale_config
    from robotom.pipeline import actor_phase, generators
    from robotom.worlds import make_world

    aw = _load("actor_weights")
    rows = [{"seed": 0, "search_gap": 3.0, "success": False, "variant": "v"},
            {"seed": 1, "search_gap": 1.0, "success": True, "variant": "v"}]
    study = _study_file(tmp_path / "study.json", rows)
    weights = [float(np.abs(actor_phase(make_world("car"), scale_config("smoke", "car"), generators(s)["actor"])[0].params).max())
               for s in (0, 1)]
    assert weights[0] != weights[1]
    threshold = sum(weights) / 2  # one actor on each side
    assert aw.main([study, "--threshold", str(threshold)]) == 0
    out = capsys.readouterr().out
    assert f"| car | v | 0 | {weights[0]:.1f} | 3.00 | no |" in out
    assert f"| car | v | 1 | {weights[1]:.1f} | 1.00 | yes |" in out
    above, at_most = (1, 1, 1), (1, 0, 0)  # runs, missed, failed
    if weights[0] < weights[1]:
        above, at_most = at_most, above
    assert f"| largest weight above {threshold:g} | {above[0]} | {above[1]} | {above[2]} |" in out
    assert f"| largest weight at most {threshold:g} | {at_most[0]} | {at_most[1]} | {at_most[2]} |" in out
    assert "| Fisher's exact test, two-sided | | p = 1 | p = 1 |" in out  # one run a side tells nothing


@pytest.mark.parametrize("content, message", [
    ("not json", "not a study.json"),
    ('{"env": "car", "rows": []}', "not a study.json"),
])
def test_actor_weights_refuses_a_file_that_is_not_a_study_in_one_line(tmp_path, capsys, content, message):
    bad = tmp_path / "study.json"
    bad.write_text(content)
    assert _load("actor_weights").main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("rows, message", [
    ('[{"seed": 0, "search_gap": null, "success": true}]', "no finite search gap"),  # a study on exact poses
    ('[{"seed": "x", "search_gap": 1.0, "success": true}]', "seed is not"),
    ('[{"seed": 0, "search_gap": 1.0, "success": "false"}]', "success is not"),
    ('[{"seed": 0, "search_gap": 1.0, "success": true}, {"seed": 0, "search_gap": 2.0, "success": true}]', "give each actor once"),
    ('7', "rows are not a list"),
])
def test_actor_weights_refuses_malformed_or_doubled_runs_in_one_line(tmp_path, capsys, rows, message):
    import json

    bad = _study_file(tmp_path / "study.json", json.loads(rows))
    assert _load("actor_weights").main([bad]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1


def test_actor_weights_refuses_a_hand_written_actors_study_and_a_bad_threshold(tmp_path, capsys):
    aw = _load("actor_weights")
    study = _study_file(tmp_path / "study.json", [{"seed": 0, "search_gap": 1.0, "success": True}],
                        actor="robotom.braitenberg:car_seeker")
    assert aw.main([study]) == 2
    assert "not the learned actors" in capsys.readouterr().err
    assert aw.main([study, "--threshold", "0"]) == 2
    assert "--threshold" in capsys.readouterr().err


def _study(path, rows, variant="oe-pf/position/eea"):
    keys = ("best_ratio", "approach_best", "heldout_best", "search_gap")
    path.write_text(json.dumps({"rows": [dict(variant=variant, seed=s, success=ok, **dict(zip(keys, v)))
                                         for s, ok, v in rows]}))
    return str(path)


def test_paired_studies_pairs_runs_by_seed_and_tests_them(tmp_path, capsys):
    """Two observers' studies, each in blocks: paired over the seeds both have, the discordant
    successes sign-tested and the errors signed-rank-tested (what the README quotes)."""
    ps = _load("paired_studies")
    a = [(s, s != 4, (0.01 * s, 0.1 * s, 0.2 * s, 1.0 + (s == 4))) for s in range(6)]
    b = [(s, s not in (1, 2), (0.01 * s + 0.005, 0.1 * s + 0.05, 0.2 * s + 0.1, 1.0 + (s == 2))) for s in range(1, 7)]
    side_a = _study(tmp_path / "a0.json", a[:3]) + "," + _study(tmp_path / "a1.json", a[3:])
    side_b = _study(tmp_path / "b.json", b)
    c = ps.compare(ps.read_side(side_a), ps.read_side(side_b))
    assert c["runs"] == 5  # seeds 1-5: seed 0 is A's alone, 6 B's alone
    assert (c["success_a"], c["success_b"]) == (4, 3) and c["only_a"] == [1, 2] and c["only_b"] == [4]
    assert c["sign_p"] == pytest.approx(1.0) and ps.binomial_two_sided(0, 6) == pytest.approx(2 / 64)
    for e in c["errors"]:  # A lower on every seed: the exact test's smallest p for five pairs, 2/32
        assert (e["a_lower"], e["a_higher"]) == (5, 0) and e["p_value"] == pytest.approx(2 / 32)
    assert (c["gap_a"], c["gap_b"]) == (1, 1)
    assert ps.main(["--a", side_a, "--b", side_b]) == 0
    out = capsys.readouterr().out
    assert out.startswith("5 runs paired by seed: A succeeds in 4 (Wilson's 95 % interval 38-96 %), B in 3 (23-88 %); "
                          "only A passes 1, 2, only B 4")
    assert [round(100 * x) for x in ps.wilson(57, 60)] == [86, 98] and ps.wilson(0, 5)[0] == 0.0
    assert "| approach cm | 0.300 | 0.350 | 5 | 0 | 0.0625 |" in out


def test_paired_studies_compares_other_actors_success_rates_unpaired(tmp_path, capsys):
    """``--unpaired``: each side's success rate over all its runs (no seed need be shared), by
    Fisher's exact test: the README's 19 of 20 against 35 of 40."""
    ps = _load("paired_studies")
    a = _study(tmp_path / "a.json", [(40 + s, s != 17, (0.0, 0.0, 0.0, 1.0)) for s in range(20)])
    b = _study(tmp_path / "b.json", [(s, s not in (7, 13, 31, 35, 36), (0.0, 0.0, 0.0, 1.0)) for s in range(40)])
    assert ps.main(["--unpaired", "--a", a, "--b", b]) == 0
    assert capsys.readouterr().out.strip() == ("A succeeds in 19 of 20 (Wilson's 95 % interval 76-99 %), B in 35 of 40 "
                                               "(74-95 %); Fisher's exact test, two-sided: p = 0.653")


def test_paired_studies_refuses_what_it_cannot_pair_in_one_line(tmp_path, capsys):
    ps = _load("paired_studies")
    one = _study(tmp_path / "one.json", [(0, True, (0.0, 0.0, 0.0, 1.0))])
    two = _study(tmp_path / "two.json", [(5, True, (0.0, 0.0, 0.0, 1.0))])
    mixed = tmp_path / "mixed.json"
    mixed.write_text(json.dumps({"rows": [{"variant": "a", "seed": 0}, {"variant": "b", "seed": 0}]}))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    for a, b, message in ((one, two, "share no seed"), (one, str(tmp_path / "none.json"), "no such file"),
                          (str(mixed), one, "2 variants"), (str(bad), one, "not a robotom study.json"),
                          (one + "," + one, two, "in two of this side's files")):
        assert ps.main(["--a", a, "--b", b]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1
