"""The pipeline is its public phases chained; one seed gives one result."""

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from robotom import pipeline, runfolder
from robotom.actors import load_actor
from robotom.cli import main
from robotom.config import observing, scale_config
from robotom.controller import Controller
from robotom.worlds import make_world


def test_generators_are_children_of_the_seed():
    a, b = pipeline.generators(7), pipeline.generators(7)
    assert list(a) == list(pipeline.GENERATORS)
    for k in a:
        assert a[k].random() == b[k].random()
    c = pipeline.generators(8)
    assert a["observer"].random() != c["observer"].random()
    d = pipeline.generators(7)
    assert d["actor"].random() != d["observer"].random()

def test_run_is_its_phases_chained(tmp_path):
    world = make_world("car")
    config = scale_config("smoke", "car")
    whole = pipeline.run(world, 3, config)
    gens = pipeline.generators(3)
    actor, record = pipeline.actor_phase(world, config, gens["actor"])
    held = pipeline.heldout_phase(world, actor, config, gens["heldout"])
    result, held_errors = pipeline.observer_phase(world, actor, config, gens["observer"], held)
    ex = pipeline.exploit_phase(world, actor, result, config)
    np.testing.assert_array_equal(whole.actor.params, actor.params)
    np.testing.assert_array_equal(whole.eea.models, result.models)
    assert whole.report["heldout"] == held_errors
    assert whole.report["errors"] == ex.summary()
    assert {k: v for k, v in whole.report["actor"].items() if k != "predictability"} == record
    # observe() against the same actor with the same seed is the same observer.
    obs = pipeline.observe(world, actor, 3, config)
    np.testing.assert_array_equal(obs.eea.models, result.models)
    assert obs.report["history"] == whole.report["history"]

def test_write_outcome_writes_a_run_folder(tmp_path):
    world = make_world("epuck")
    outcome = pipeline.run(world, 0, scale_config("smoke", "epuck"))
    pipeline.write_outcome(tmp_path / "out", outcome, world)
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["format"] == runfolder.FORMAT_VERSION
    assert report["errors"] == json.loads(json.dumps(outcome.report["errors"]))
    best = json.loads((tmp_path / "out" / "models" / "best.json").read_text())
    assert best["weights"] == json.loads((tmp_path / "out" / "models" / "model_0.json").read_text())["weights"]
    assert (tmp_path / "out" / "actor.json").is_file()
    n = len(outcome.eea.models)
    assert sorted(p.name for p in (tmp_path / "out" / "models").iterdir()) == sorted(
        ["best.json"] + [f"model_{i}.json" for i in range(n)]
    )


def test_predictability_tells_how_long_a_network_actor_can_be_predicted_at_all(learned_actor):
    from robotom.actors import load_actor
    from robotom.placement import decode, random_placements
    from robotom.worlds import make_world

    world = make_world("epuck")
    actor, _ = learned_actor("epuck", 0)
    scene = decode(world, random_placements(world, 5, np.random.default_rng(0)))
    exact = pipeline.predictability(world, actor, scene, eps=0.0)
    assert exact["share_parting"] == 0 and exact["median_seconds"] is None  # the same weights: never apart
    far = pipeline.predictability(world, actor, scene, eps=0.5)  # weights changed by half: apart at once
    assert far["share_parting"] == 1 and 0 < far["median_seconds"] < world.steps * world.dt
    assert len(far["seconds_per_light"]) == 5
    assert pipeline.predictability(world, load_actor("robotom.braitenberg:epuck_seeker", world), scene) is None
    # the actor with its weights changed a little: the held-out error such a model would have,
    # growing with the change, and the path's error never below the approach's floor of 0
    near = exact["near"]
    assert [n["eps"] for n in near] == list(pipeline.NEAR_EPS)
    held = [n["heldout"] for n in near]
    assert held == sorted(held) and held[0] < 0.01 < held[-1]
    assert all(n["approach"] >= 0 for n in near)
    moved = actor.params * (1.0 + pipeline.NEAR_EPS[-1] * np.random.default_rng(20240521).choice([-1.0, 1.0], size=(4, actor.params.size)))
    from robotom.prediction import prediction_error
    from robotom.rollout import rollout

    errors = prediction_error(rollout(world, moved, actor.layers, scene), rollout(world, actor.params[None], actor.layers, scene)[0]).mean(axis=-1)
    assert held[-1] == pytest.approx(float(np.median(errors)))


def test_a_report_gives_the_approach_error_and_exploitation_against_the_oracle():
    world = make_world("car")
    outcome = pipeline.run(world, 1, scale_config("smoke", "car"))
    held = outcome.report["heldout"]
    near = held["approach"]
    assert near["radius_cm"] == 5.0
    for k in ("straight_line", "tom_single", "tom_ensemble"):
        assert len(near[k]["per_light"]) == len(held[k]["per_light"])
        assert near[k]["mean"] == pytest.approx(np.mean(near[k]["per_light"]))
    e = outcome.report["errors"]
    assert set(e) == {"straight_line", "tom_single", "tom_ensemble", "oracle", "model_free"}
    ex = outcome.report["exploitation"]
    assert ex["light_candidates"] == scale_config("smoke", "car").exploit.n_candidates
    assert ex["oracle_gap"]["tom_single"] == pytest.approx(e["tom_single"]["mean"] / e["oracle"]["mean"])


# -- the bank fit: how well the best model and the actor itself fit what the observer saw --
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
    assert out.report["config"]["observer"]["track_noise"] == 0.5  # what the observer assumed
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


def test_run_prints_the_bank_fit(tmp_path):
    r = CliRunner().invoke(main, ["run", "--env", "car", "--scale", "smoke", "--positions-only", "--position-noise", "0.5",
                                  "--out", str(tmp_path / "r")], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert "the actor itself" in r.stderr and "search gap" in r.stderr
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert set(report["bank_fit"]) >= {"tom_single", "tom_ensemble", "straight_line", "oracle", "search_gap"}
    # what the observer assumed of its tracker (the noise the run simulates: oe-pf's particles use it)
    assert report["config"]["observer"]["track_noise"] == 0.5
