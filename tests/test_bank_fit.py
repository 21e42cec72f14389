"""Search or information: how well the best model and the actor itself fit the bank the observer saw."""

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from robotom import pipeline
from robotom.actors import load_actor
from robotom.cli import main
from robotom.config import observing, scale_config
from robotom.controller import Controller
from robotom.study import SEARCH_GAP, search_bound, search_summary
from robotom.worlds import make_world


def _smoke(noise: float):
    world = make_world("car")
    actor = load_actor("helper_actors:seeker", world)
    config = scale_config("smoke", "car")
    if noise:
        config = observing(config, positions_only=True, position_noise=noise)
    return world, actor, config


def test_the_actor_itself_fits_the_track_at_the_trackers_noise():
    # Gaussian noise of 0.5 cm on x and y: the mean distance of the exact path from the
    # reported positions is sigma * sqrt(pi / 2), about 0.63 cm.
    world, actor, config = _smoke(0.5)
    out = pipeline.observe(world, actor, 3, config)
    fit = out.report["bank_fit"]
    assert fit["oracle"]["mean"] == pytest.approx(0.5 * np.sqrt(np.pi / 2), rel=0.12)
    assert len(fit["oracle"]["per_trajectory"]) == len(out.eea.scene)
    assert fit["search_gap"] == pytest.approx(fit["tom_single"]["mean"] / fit["oracle"]["mean"])
    # a smoke run's model is rough: it fits the track worse than the actor does
    assert fit["search_gap"] > 1.0


def test_on_exact_poses_the_actor_fits_exactly_and_the_gap_is_undefined():
    world, actor, config = _smoke(0.0)
    fit = pipeline.observe(world, actor, 0, config).report["bank_fit"]
    assert fit["oracle"]["mean"] == 0.0 and fit["search_gap"] is None
    assert fit["tom_single"]["mean"] > 0.0


def test_a_model_that_is_the_actor_has_no_search_gap():
    # The actor's own network as the observer's best model fits the bank exactly as the
    # actor does: the gap is 1 whatever the noise.
    world = make_world("car")
    config = observing(scale_config("smoke", "car"), positions_only=True, position_noise=0.5)
    gens = pipeline.generators(1)
    actor, _ = pipeline.actor_phase(world, config, gens["actor"])
    out = pipeline.observe(world, actor, 1, config)
    assert isinstance(actor, Controller)
    own = dataclasses.replace(out.eea, models=actor.params[None], fitness=np.zeros(1), members=np.array([0]),
                              layers=actor.layers)
    fit = pipeline.bank_fit(world, actor, own, config)
    assert fit["search_gap"] == pytest.approx(1.0, abs=1e-12)
    assert fit["tom_single"]["per_trajectory"] == pytest.approx(fit["oracle"]["per_trajectory"], abs=1e-12)
    # and a perturbed copy of it fits worse
    worse = dataclasses.replace(own, models=actor.params[None] * 1.3)
    assert pipeline.bank_fit(world, actor, worse, config)["search_gap"] > 1.0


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
    assert "Search or information" in md and "| oe-warm/position/eea | " in md.split("Search or information")[1]


def test_run_prints_the_bank_fit(tmp_path):
    r = CliRunner().invoke(main, ["run", "--env", "car", "--scale", "smoke", "--positions-only", "--position-noise", "0.5",
                                  "--out", str(tmp_path / "r")], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert "the actor itself" in r.stderr and "search gap" in r.stderr
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert set(report["bank_fit"]) >= {"tom_single", "tom_ensemble", "straight_line", "oracle", "search_gap"}


def test_bank_fit_counts_only_reported_frames_and_runs_an_actor_with_state():
    # A lagged hand-written actor (a fresh one per trajectory), seen every third step with
    # noise, and driven with actuator noise: the actor's own distance is still the tracker's
    # noise, over the reported frames only (the unreported ones are NaN in the track).
    from robotom.config import embodied

    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker_lag()", world)
    config = observing(scale_config("smoke", "car"), positions_only=True, position_noise=0.5, frame_interval=0.3)
    config = embodied(config, actuator_noise=0.0)
    out = pipeline.observe(world, actor, 2, config)
    fit = out.report["bank_fit"]
    assert np.isnan(out.eea.trajectories[:, 1:3, 0]).all() and not np.isnan(out.eea.trajectories[:, 3, 0]).any()
    assert fit["oracle"]["mean"] == pytest.approx(0.5 * np.sqrt(np.pi / 2), rel=0.25)
    assert np.isfinite(fit["search_gap"]) and fit["search_gap"] > 0
    # with actuator noise the actor observed wanders from the noiseless one the floor is measured with
    noisy = pipeline.observe(world, actor, 2, embodied(config, actuator_noise=0.3)).report["bank_fit"]
    assert noisy["oracle"]["mean"] > fit["oracle"]["mean"]
