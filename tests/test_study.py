"""The observer models actors that are not networks; the study command reports it."""

import json

import pytest
from click.testing import CliRunner

from robotom import pipeline
from robotom.actors import load_actor
from robotom.braitenberg import ACTORS
from robotom.cli import main
from robotom.config import scale_config
from robotom.pipeline import NEAR_EPS
from robotom.study import SEARCH_GAP, predictability_summary, predictability_table, search_bound, search_summary
from robotom.worlds import make_world


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ACTORS))
def test_observer_models_hand_written_actors(name):
    env = ACTORS[name]
    world = make_world(env)
    actor = load_actor(f"robotom.braitenberg:{name}", world)
    report = pipeline.observe(world, actor, 0, scale_config("quick", env)).report
    held = report["heldout"]
    # Held-out error of the best model at most 15 % of the actor's path extent,
    # and better than the straight-line predictor; for the car's curving
    # vehicle, whose paths a straight line cannot guess, far better.
    assert held["tom_single"]["mean"] <= 0.15 * held["path_extent"], held["tom_single"]["mean"]
    assert held["tom_single"]["mean"] < held["straight_line"]["mean"]
    if name == "car_curving":
        assert held["tom_single"]["mean"] < 0.5 * held["straight_line"]["mean"]


@pytest.mark.slow
def test_study_command_reports_success_rates(tmp_path):
    r = CliRunner().invoke(
        main,
        ["study", "--env", "epuck", "--seeds", "2", "--strategy", "paper,islands", "--actor", "robotom.braitenberg:epuck_seeker",
         "--trajectories", "3", "--generations", "150", "--out", str(tmp_path)],
        catch_exceptions=False,
    )
    assert r.exit_code == 0, r.output
    assert "| epuck (robotom.braitenberg:epuck_seeker) | paper/position/eea | 2 |" in r.stdout
    data = json.loads((tmp_path / "study.json").read_text())
    assert [s["variant"] for s in data["summary"]] == ["paper/position/eea", "islands/position/eea"]
    assert len(data["rows"]) == 4
    for row in data["rows"]:
        assert row["success"] == (row["best_ratio"] <= 0.1)
        assert row["best_ratio"] == pytest.approx(row["heldout_best"] / row["path_extent"])
        assert len(row["heldout_by_trajectories"]) == 3
        assert row["approach_best"] >= 0 and row["exploit_oracle"] <= row["exploit_straight_line"] + 1e-9
    # One population of the paper vs five islands: the ensemble of islands has several members.
    members = {r["variant"]: r["ensemble_members"] for r in data["rows"]}
    assert members["paper/position/eea"] == 5
    assert (tmp_path / "study.md").read_text().startswith("| world |")
    assert "approach: best cm" in r.stdout and "ensemble/oracle" in r.stdout
    # Held-out error against the bank's size, per variant (EEA vs random and the like).
    curves = {c["variant"]: c for c in data["by_trajectories"]}
    assert curves["paper/position/eea"]["trajectories"] == [1, 2, 3]
    assert "| islands/position/eea | " in r.stdout and "3 traj." in r.stdout


def test_study_writes_the_same_bytes_for_the_same_arguments(tmp_path):
    args = ["study", "--env", "car", "--seeds", "2", "--scale", "smoke", "--actor", "helper_actors:seeker"]
    first = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "a")])
    second = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "b")])
    assert first.exit_code == 0 and second.exit_code == 0, first.output
    for name in ("study.json", "study.md"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert first.stdout == second.stdout  # the table; the timings go to standard error
    assert "s of observer per run" in first.stderr and "seconds" not in (tmp_path / "a" / "study.json").read_text()
    timings = json.loads((tmp_path / "a" / "timings.json").read_text())
    assert list(timings) == ["lm/position/eea"] and timings["lm/position/eea"] > 0
    # each kept run too: the same bytes, its time beside it in timings/
    rows = sorted(p.name for p in (tmp_path / "a" / "rows").iterdir())
    assert len(rows) == 2 and rows == sorted(p.name for p in (tmp_path / "a" / "timings").iterdir())
    for name in rows:
        assert (tmp_path / "a" / "rows" / name).read_bytes() == (tmp_path / "b" / "rows" / name).read_bytes(), name
        assert "seconds" not in (tmp_path / "a" / "rows" / name).read_text()
    kept = [json.loads((tmp_path / "a" / "timings" / n).read_text()) for n in rows]
    assert timings["lm/position/eea"] == pytest.approx(sum(kept) / 2)
    again = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "a")])  # every row kept: the times kept too
    assert again.exit_code == 0, again.output
    assert json.loads((tmp_path / "a" / "timings.json").read_text()) == timings


def test_study_rejects_unknown_strategy():
    r = CliRunner().invoke(main, ["study", "--env", "car", "--strategy", "paper,magic"])
    assert r.exit_code == 2 and "choose from" in r.stderr and "Traceback" not in r.stderr


def test_summary_counts_the_ensemble_no_worse_within_a_millimetre():
    from robotom.study import ENSEMBLE_RESOLUTION, summarise

    base = {"variant": "lm/position/eea", "success": True, "heldout_best": 1.0, "heldout_ensemble": 1.0,
            "heldout_straight_line": 5.0, "path_extent": 40.0, "exploit_straight_line": 10.0,
            "confidence_spearman": 0.5, "seconds": 1.0, "exploit_single": 2.0}
    rows = [dict(base, exploit_ensemble=e) for e in (1.5, 2.0, 2.0 + ENSEMBLE_RESOLUTION / 2, 2.5)]
    s = summarise(rows)[0]
    assert s["ensemble_not_worse"] == pytest.approx(0.75)
    assert s["ensemble_not_worse_strict"] == pytest.approx(0.5)
    assert s["success_rate"] == 1.0 and s["runs"] == 4


def test_the_wilcoxon_signed_rank_test_is_exact():
    from robotom.study import wilcoxon_signed_rank

    assert wilcoxon_signed_rank([1, 2, 3, 4, 5]) == pytest.approx(2 / 32)  # all positive: 1 pattern in 32, twice
    # W- = 1 + 3 = 4 of n = 6: 7 of 64 sign patterns give a sum of at most 4
    assert wilcoxon_signed_rank([-1, 2, -3, 4, 5, 6]) == pytest.approx(2 * 7 / 64)
    assert wilcoxon_signed_rank([0, 0]) is None
    assert wilcoxon_signed_rank([1, -1, 2, -2]) == pytest.approx(1.0)
    # ties share their mean rank; a symmetric sample is not significant, a one-sided one is
    assert wilcoxon_signed_rank([2, 2, -2, 1]) > 0.5
    assert wilcoxon_signed_rank(list(range(1, 13))) < 0.001


def test_eea_and_random_are_paired_by_seed():
    from robotom.study import paired_exploration, paired_table

    rows = []
    for seed in range(6):
        for exploration, scale in (("eea", 1.0), ("random", 2.0)):
            rows.append({"variant": f"oe/position/{exploration}", "strategy": "oe", "metric": "position",
                         "exploration": exploration, "model": "network", "seed": seed,
                         "heldout_by_trajectories": [scale * (seed + 1), scale * (seed + 1) / 2]})
    paired = paired_exploration(rows)
    assert len(paired) == 1 and paired[0]["random"] == "oe/position/random"
    last = paired[0]["per_size"][-1]
    assert last["eea_better"] == 6 and last["pairs"] == 6 and last["p_value"] == pytest.approx(2 / 64)
    assert last["eea_median"] == pytest.approx(1.75) and last["random_median"] == pytest.approx(3.5)
    assert "| 2 | 1.75 | 3.50 | 6 of 6 | 0.0312 |" in paired_table(paired)
    assert paired_exploration([r for r in rows if r["exploration"] == "eea"]) == []


def test_a_study_compares_model_classes_side_by_side(tmp_path):
    r = CliRunner().invoke(
        main,
        ["study", "--env", "car", "--seeds", "1", "--scale", "smoke", "--model", "network,lag",
         "--actor", "robotom.braitenberg:car_seeker_lag()", "--positions-only", "--out", str(tmp_path)],
        catch_exceptions=False,
    )
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "study.json").read_text())
    assert [s["variant"] for s in data["summary"]] == ["oe-pf/position/eea", "oe-warm+lag/position/eea"]  # each class its own default
    assert [row["model"] for row in data["rows"]] == ["network", "lag"]


def test_failed_runs_are_split_into_search_and_data_bound():
    def row(success, gap):
        return {"success": success, "bank_fit_best": 0.63 * (gap or 1), "bank_fit_oracle": 0.63, "search_gap": gap}

    rows = [row(True, 1.1), row(False, 5.0), row(False, SEARCH_GAP * 0.9), row(False, SEARCH_GAP * 1.01)]
    s = search_summary(rows)
    assert (s["failed"], s["failed_search_bound"], s["failed_data_bound"]) == (3, 2, 1)
    assert s["bank_fit_oracle_median"] == pytest.approx(0.63)
    assert search_bound(row(False, 2.0)) is True and search_bound(row(False, 1.2)) is False
    # exact poses: the actor fits with 0 and nothing can be said
    exact = [dict(row(False, None), bank_fit_oracle=0.0)]
    assert search_bound(exact[0]) is None
    assert search_summary(exact)["failed_search_bound"] is None and search_summary(exact)["failed"] == 1
    # rows of an older study have no bank fit at all
    assert search_summary([{"success": False}])["failed"] is None


def test_failed_runs_are_told_from_actors_too_sensitive_to_predict():
    def row(success, held, near_coarse, extent=40.0):
        near = [{"eps": e, "heldout": near_coarse * e / NEAR_EPS[-1], "approach": 0.0} for e in NEAR_EPS]
        return {"success": success, "heldout_best": held, "path_extent": extent, "success_ratio": 0.1,
                "predictability": {"near": near}}

    rows = [row(True, 0.3, 1.0), row(False, 9.0, 1.0), row(False, 5.0, 6.0), row(False, 4.5, 3.0)]
    s = predictability_summary(rows)
    # the actor 1e-2 off errs 6 cm on a 40 cm path in one run: over the 10 % criterion
    assert s["near_fails"] == 1 and s["near_runs"] == 4
    # of the three failed runs, two best models err more than the actor 1e-2 off; one does not
    assert (s["failed_runs_near"], s["failed_worse_than_near"]) == (3, 2)
    assert s["near_heldout_median"][f"{NEAR_EPS[-1]:g}"] == pytest.approx(2.0)
    table = predictability_table([{"variant": "v", **s}])
    assert "| v |" in table and "1 of 4" in table and "the actor 1e-2 off" in table
    # actors that are not networks (no weights to change), and rows of an older study: nothing to say
    assert predictability_summary([{"success": True, "predictability": None}]) == {}
    assert predictability_summary([{"success": True}]) == {} and predictability_table([{"variant": "v"}]) == ""


def test_study_reports_search_or_information(tmp_path):
    r = CliRunner().invoke(
        main,
        ["study", "--env", "car", "--seeds", "2", "--scale", "smoke", "--actor", "helper_actors:seeker",
         "--positions-only", "--position-noise", "0.5", "--out", str(tmp_path)],
        catch_exceptions=False,
    )
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "study.json").read_text())
    for got in data["rows"]:
        assert got["search_gap"] == pytest.approx(got["bank_fit_best"] / got["bank_fit_oracle"])
    s = data["summary"][0]
    assert s["failed"] == sum(not got["success"] for got in data["rows"])
    assert s["failed_search_bound"] + s["failed_data_bound"] == s["failed"]
    md = (tmp_path / "study.md").read_text()
    assert "Search or information" in md and "| oe-pf/position/eea | " in md.split("Search or information")[1]


from robotom.study import run_one as _RUN_ONE  # noqa: E402  (the unwrapped one, whatever a test patched in)


def _study(out, *extra):
    return CliRunner().invoke(main, ["study", "--env", "car", "--scale", "smoke", "--positions-only", "--position-noise", "0.5",
                                     "--out", str(out), *extra])


def _counting(monkeypatch, stop_after=None):
    """robotom.study.run_one, counting its calls (and raising Ctrl-C's KeyboardInterrupt after ``stop_after``)."""
    import robotom.study as st

    calls, real = [], _RUN_ONE

    def counted(world, actor, seed, config, threshold):
        if stop_after is not None and len(calls) == stop_after:
            raise KeyboardInterrupt
        calls.append(seed)
        return real(world, actor, seed, config, threshold)

    monkeypatch.setattr(st, "run_one", counted)
    return calls


def test_a_killed_study_resumes_without_running_its_finished_seeds_again(tmp_path, monkeypatch):
    fresh = tmp_path / "fresh"
    assert _study(fresh, "--seeds", "3").exit_code == 0
    out = tmp_path / "out"
    calls = _counting(monkeypatch, stop_after=2)
    r = _study(out, "--seeds", "3")
    assert r.exit_code == 130 and calls == [0, 1] and not out.exists()  # stopped during seed 2: no result
    assert len(list((tmp_path / ".out.robotom-partial" / "rows").glob("*.json"))) == 2  # seeds 0 and 1 kept
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "3").exit_code == 0
    assert calls == [2]  # only the seed that was not finished
    for f in ("study.json", "study.md"):
        assert (out / f).read_bytes() == (fresh / f).read_bytes(), f
    assert not (tmp_path / ".out.robotom-partial").exists()


def test_more_seeds_reuse_the_seeds_done_and_another_configuration_reuses_none(tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert _study(out, "--seeds", "2").exit_code == 0
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "3").exit_code == 0 and calls == [2]
    assert len(json.loads((out / "study.json").read_text())["rows"]) == 3
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "2").exit_code == 0 and calls == []  # fewer seeds: the result holds only those
    assert len(json.loads((out / "study.json").read_text())["rows"]) == 2 and len(list((out / "rows").glob("*.json"))) == 2
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "2", "--threshold", "0.2").exit_code == 0 and calls == [0, 1]  # nothing mixed
    assert json.loads((out / "study.json").read_text())["threshold"] == 0.2


def test_another_block_of_seeds_runs_those_seeds_and_reuses_the_ones_done(tmp_path, monkeypatch):
    """``--first-seed F --seeds N``: seeds F..F+N-1 (actors a choice was not made on), each seed
    the run it is in any block, so a block that overlaps a study done reuses its rows."""
    out = tmp_path / "out"
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "2").exit_code == 0 and calls == [0, 1]
    first = {r["seed"]: r for r in json.loads((out / "study.json").read_text())["rows"]}
    calls = _counting(monkeypatch)
    r = _study(out, "--seeds", "2", "--first-seed", "1")
    assert r.exit_code == 0 and calls == [2]  # seed 1 kept, seed 0 not part of this block
    data = json.loads((out / "study.json").read_text())
    assert [row["seed"] for row in data["rows"]] == [1, 2] and data["seeds"] == [1, 2]
    assert data["rows"][0] == first[1]
    assert "| car, seeds 1-2 |" in r.stdout and len(list((out / "rows").glob("*.json"))) == 2
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "2", "--first-seed", "-1").exit_code == 2 and calls == []  # a clear usage error


def test_rows_kept_by_other_code_run_again(tmp_path, monkeypatch):
    """A kept row belongs to the code that made it: after robotom's source changes (an upgrade, an
    edit) the same command runs every seed again instead of mixing old rows into a new table."""
    import robotom.provenance as prov

    out = tmp_path / "out"
    assert _study(out, "--seeds", "2", "--threshold", "0.3").exit_code == 0
    made = json.loads((out / "study.json").read_text())["code"]
    assert made == prov.code_digest() and len(made) == 32
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "2", "--threshold", "0.3").exit_code == 0 and calls == []  # the same code: reused
    monkeypatch.setattr(prov, "code_digest", lambda: "0" * 32)
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "2", "--threshold", "0.3").exit_code == 0 and calls == [0, 1]


def test_the_code_digest_follows_the_source(tmp_path, monkeypatch):
    import robotom.provenance as prov

    (tmp_path / "a.py").write_text("x = 1\n")
    monkeypatch.setattr(prov, "PACKAGE", tmp_path)
    prov.code_digest.cache_clear()
    try:
        first = prov.code_digest()
        prov.code_digest.cache_clear()
        assert prov.code_digest() == first  # the same source, the same digest
        (tmp_path / "a.py").write_text("x = 2\n")
        prov.code_digest.cache_clear()
        assert prov.code_digest() != first
    finally:
        prov.code_digest.cache_clear()


def test_a_study_of_an_actor_changed_in_place_runs_again_instead_of_mixing(tmp_path, monkeypatch):
    """A kept run belongs to the actor that made it, not to the actor's name: an actor file
    rewritten with other weights, or the module of a MODULE:NAME actor edited, makes every seed
    run again; the same actor, unchanged, reuses them."""
    import sys

    import numpy as np

    from robotom.controller import Controller, layer_sizes, n_params

    layers = layer_sizes(2, (4,), 2)
    path = tmp_path / "actor.json"
    Controller("car", layers, np.random.default_rng(0).normal(0, 1, n_params(layers))).save(path)
    out = tmp_path / "out"
    assert _study(out, "--seeds", "2", "--actor", str(path)).exit_code == 0
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "2", "--actor", str(path)).exit_code == 0 and calls == []
    Controller("car", layers, np.random.default_rng(1).normal(0, 1, n_params(layers))).save(path)
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "2", "--actor", str(path)).exit_code == 0 and calls == [0, 1]

    module = tmp_path / "my_vehicle.py"
    # no bytecode cache: it checks a source's mtime (to the second) and size, and the edit below
    # keeps the size within the same second, so a cached module could be the old one
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    module.write_text("def drive(s):\n    return [0.5, s[0] - s[1]]\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out2"
    assert _study(out, "--seeds", "1", "--actor", "my_vehicle:drive").exit_code == 0
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "1", "--actor", "my_vehicle:drive").exit_code == 0 and calls == []
    module.write_text("def drive(s):\n    return [0.6, s[0] - s[1]]\n")
    sys.modules.pop("my_vehicle", None)
    calls = _counting(monkeypatch)
    assert _study(out, "--seeds", "1", "--actor", "my_vehicle:drive").exit_code == 0 and calls == [0]
    sys.modules.pop("my_vehicle", None)
