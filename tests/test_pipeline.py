"""The pipeline is its public phases chained; one seed gives one result."""

import json

import numpy as np
import pytest

from robotom import pipeline, runfolder
from robotom.config import scale_config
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
