"""Choosing the model class from the data, ``--model auto`` (src/robotom/selection.py)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from robotom import pipeline, selection
from robotom.actors import load_actor
from robotom.cli import main
from robotom.config import RunConfig, configure, from_dict, scale_config
from robotom.controller import is_lagged
from robotom.errors import RobotomError
from robotom.observer_config import AUTO_CLASSES, ObserverConfig
from robotom.study import selection_summary, selection_table
from robotom.worlds import make_world


def _quick(env: str, **observer) -> RunConfig:
    return configure(scale_config("quick", env), **observer)


def test_auto_is_the_plain_networks_eea_then_every_class():
    cfg = _quick("car", model="auto").observer
    assert cfg.model == "network" and cfg.select_models == AUTO_CLASSES
    back = from_dict(RunConfig, json.loads(json.dumps(_quick("car", model="auto").to_dict())))
    assert back.observer.select_models == AUTO_CLASSES
    # naming a class afterwards is a plain run of that class
    assert configure(_quick("car", model="auto"), model="lag").observer.select_models == ()
    with pytest.raises(RobotomError, match="unknown model class 'lagg'"):
        ObserverConfig(select_models=("network", "lagg"))
    with pytest.raises(RobotomError, match="must include the EEA's"):
        ObserverConfig(model="network", select_models=("lag", "delay"))


def test_a_class_replaces_the_chosen_one_only_by_a_margin():
    assert selection.better(0.5, 1.0)
    assert not selection.better(0.97, 1.0)  # within 5 %: the simpler class stays
    assert not selection.better(0.0009, 0.001)  # 10 % closer, but by a micrometre
    assert selection.better(3.0, float("inf"))  # a class whose models blew up loses
    assert not selection.better(float("nan"), 1.0)


def test_a_lagged_actor_gets_the_lagged_network_and_is_predicted_better():
    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker_lag()", world)
    auto = pipeline.observe(world, actor, 0, _quick("car", model="auto"))
    plain = pipeline.observe(world, actor, 0, _quick("car"))
    chosen = auto.report["model_selection"]
    assert chosen["chosen"] == "lag"
    scores = chosen["bank_distance"]
    assert set(scores) == set(AUTO_CLASSES)
    assert scores["lag"] < 0.5 * scores["network"]
    # the chosen models are lagged networks, and they predict the held-out lights better
    assert auto.eea.models.shape[1] == plain.eea.models.shape[1] + 2
    assert auto.report["heldout"]["tom_single"]["mean"] < 0.5 * plain.report["heldout"]["tom_single"]["mean"]
    # the network's score is the plain run's own bank fit: the EEA is the same
    assert scores["network"] == pytest.approx(plain.report["bank_fit"]["tom_single"]["mean"], rel=1e-12)
    assert auto.report["history"] == plain.report["history"]


def test_a_memoryless_actor_keeps_the_network_and_nothing_of_the_run_changes():
    # A smooth memoryless network (weights N(0, 1)), which the plain network fits to micrometres,
    # so that no class can beat it by MARGIN_CM. (A learned car is chaotic: the free-running fit
    # of learned car seed 1 is 0.56 cm from the bank, and a lagged network, a superset, came 0.26
    # cm: which class wins there is the search's luck; the same code chose the network in the last
    # CI run and the lagged network on this session's machine.)
    from robotom.controller import Controller, layer_sizes, n_params

    world = make_world("car")
    layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
    actor = Controller("car", layers, np.random.default_rng(3).normal(0.0, 1.0, n_params(layers)))
    auto = pipeline.observe(world, actor, 1, _quick("car", model="auto"))
    plain = pipeline.observe(world, actor, 1, _quick("car"))
    assert auto.report["model_selection"]["chosen"] == "network"
    assert auto.report["model_selection"]["bank_distance"]["network"] < selection.MARGIN_CM
    assert np.array_equal(auto.eea.models, plain.eea.models)
    assert auto.report["heldout"] == plain.report["heldout"]
    assert "model_selection" not in plain.report


def test_the_choice_is_reproducible_and_drawn_apart_from_the_run():
    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker_lag()", world)
    cfg = dataclasses.replace(_quick("car", model="auto"), observer=dataclasses.replace(
        _quick("car", model="auto").observer, trajectories=4))
    a = pipeline.observe(world, actor, 3, cfg)
    b = pipeline.observe(world, actor, 3, cfg)
    assert a.report["model_selection"] == b.report["model_selection"]
    assert np.array_equal(a.eea.models, b.eea.models)


def test_the_command_line_says_which_class_it_chose(tmp_path):
    out = tmp_path / "auto"
    r = CliRunner().invoke(main, ["observe", "--env", "car", "--actor", "robotom.braitenberg:car_seeker_lag()",
                                  "--scale", "smoke", "--model", "auto", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "model class chosen from the bank:" in r.output
    report = json.loads((out / "report.json").read_text())
    assert report["model_selection"]["chosen"] in AUTO_CLASSES
    assert report["config"]["observer"]["select_models"] == list(AUTO_CLASSES)
    bad = CliRunner().invoke(main, ["observe", "--env", "car", "--actor", "robotom.braitenberg:car_seeker",
                                    "--scale", "smoke", "--model", "automatic", "--out", str(tmp_path / "bad")])
    assert bad.exit_code != 0 and "Traceback" not in bad.output
    assert "automatic" in bad.output and not (tmp_path / "bad").exists()


def test_fit_chooses_the_class_of_recorded_tracks(tmp_path):
    from robotom.placement import decode, random_placements
    from robotom.actors import observe_actor

    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker_lag()", world)
    rng = np.random.default_rng(2)
    scene = decode(world, random_placements(world, 6, rng))
    poses = observe_actor(world, actor, scene)
    rows = ["trajectory,t,x,y,light_x,light_y"]
    for k in range(len(scene)):
        for t in range(poses.shape[1]):
            rows.append(f"{k},{t * world.dt:.6f},{poses[k, t, 0]:.9f},{poses[k, t, 1]:.9f},"
                        f"{scene.lights[k, 0]:.9f},{scene.lights[k, 1]:.9f}")
    csv = tmp_path / "tracks.csv"
    csv.write_text("\n".join(rows) + "\n")
    out = tmp_path / "fitted"
    r = CliRunner().invoke(main, ["fit", "--env", "car", "--tracks", str(csv), "--model", "auto", "--iterations", "10", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "model class chosen: lag" in r.output
    report = json.loads((out / "report.json").read_text())
    assert report["model_selection"]["chosen"] == "lag"
    assert "motor_lag" in json.loads((out / "models" / "best.json").read_text())


def test_a_study_counts_the_classes_chosen():
    rows = [
        {"variant": "v", "model_chosen": "lag", "success": True},
        {"variant": "v", "model_chosen": "lag", "success": False},
        {"variant": "v", "model_chosen": "network", "success": True},
    ]
    s = selection_summary(rows)
    assert s == {"models_chosen": {"lag": 2, "network": 1}, "success_by_model": {"lag": 0.5, "network": 1.0}}
    assert selection_summary([{"variant": "v", "model_chosen": None, "success": True}]) == {}
    table = selection_table([{"variant": "v", **s}, {"variant": "w"}])
    assert "| v | lag 2 (50%), network 1 (100%) |" in table and "| w |" not in table
    assert selection_table([{"variant": "w"}]) == ""


def test_refits_are_more_searches_that_leave_the_classes_fits_alone():
    world = make_world("car")
    actor = load_actor("robotom.braitenberg:car_seeker_lag()", world)
    auto = pipeline.observe(world, actor, 0, _quick("car", model="auto"))
    more = pipeline.observe(world, actor, 0, _quick("car", model="auto", refits=2))
    record = more.report["model_selection"]
    # the refits search the class the bank chose, a lagged actor's lagged network, and the EEA's
    # class in turn (a second search of the plain network, which a first search that missed lost)
    assert auto.report["model_selection"]["chosen"] == "lag"
    assert record["candidates"] == ["network", "lag", "delay", "lag#2", "network#2"]
    # the classes' fits draw before the refits': the same scores with or without them
    for m in AUTO_CLASSES:
        assert record["bank_distance"][m] == auto.report["model_selection"]["bank_distance"][m]
    # the refits are fresh searches of that class, not copies of its first fit
    assert record["bank_distance"]["lag#2"] != record["bank_distance"]["lag"]
    assert record["bank_distance"]["network#2"] != record["bank_distance"]["network"]
    assert is_lagged(more.eea.models.shape[1], more.eea.layers)  # kept: a lagged network, not network#2
    # the one kept follows the bank at least as closely as auto's choice
    best = record["bank_distance"][record["chosen"]]
    assert best <= auto.report["model_selection"]["bank_distance"][auto.report["model_selection"]["chosen"]]


def test_refits_alone_refit_the_named_class(learned_actor):
    world = make_world("car")
    actor, _ = learned_actor("car", 1)
    out = pipeline.observe(world, actor, 1, _quick("car", refits=1))
    record = out.report["model_selection"]
    assert record["candidates"] == ["network", "network#2"]
    assert record["chosen"] in record["candidates"]
    with pytest.raises(RobotomError, match="refits must be at least 0"):
        ObserverConfig(refits=-1)


def _noisy_smoke(world, **observer) -> RunConfig:
    from robotom.config import observing, strategy_for

    config = observing(scale_config("smoke", world.name), position_noise=0.5, positions_only=True)
    return configure(config, strategy_for(None, config.observation, world), **observer)


def test_refit_until_stops_refitting_once_the_fit_is_near_the_trackers_noise_floor(learned_actor):
    """``--refit-until``: the refits done are those of ``--refits`` alone, in order, up to the first
    that leaves the kept fit within the ratio times the noise floor; a run already there does none."""
    from robotom.prediction import noise_floor

    world = make_world("car")
    actor, _ = learned_actor("car", 1)
    full = pipeline.observe(world, actor, 1, _noisy_smoke(world, refits=3)).report["model_selection"]
    scores, floor = full["bank_distance"], noise_floor(0.5)
    assert full["candidates"] == ["network", "network#2", "network#3", "network#4"] and "refits_done" not in full
    # the rule by hand: the kept fit after the EEA and after each refit
    kept = ["network"]
    for name in full["candidates"][1:]:
        kept.append(name if selection.better(scores[name], scores[kept[-1]]) else kept[-1])
    assert scores["network"] > 1.1 * floor  # the EEA's fit of this smoke run is not at the floor: refits are due
    # a ratio that the first refit to improve on the EEA's fit reaches (every refit, where none does)
    improved = [k for k in (1, 2, 3) if kept[k] != "network"]
    done = improved[0] if improved else 3
    ratio = (max(scores[kept[done]], floor) * (1 + 1e-9) if improved else scores["network"] * (1 - 1e-6)) / floor
    assert ratio >= 1 and done >= 1
    out = pipeline.observe(world, actor, 1, _noisy_smoke(world, refits=3, refit_until=ratio))
    record = out.report["model_selection"]
    assert record["refits_done"] == done and record["refits_asked"] == 3 and record["noise_floor_cm"] == pytest.approx(floor)
    assert record["candidates"] == full["candidates"][: 1 + done]
    assert record["chosen"] == kept[done]
    for name in record["candidates"]:  # each refit done is the same search as without the rule
        assert record["bank_distance"][name] == scores[name]
    # far above the floor is near enough: no refit at all, and the EEA's models are kept
    none = pipeline.observe(world, actor, 1, _noisy_smoke(world, refits=3, refit_until=1e6))
    assert none.report["model_selection"]["refits_done"] == 0 and none.report["model_selection"]["candidates"] == ["network"]
    plain = pipeline.observe(world, actor, 1, _noisy_smoke(world))
    assert np.array_equal(none.eea.models, plain.eea.models)
    # the report says how far the best model is from the floor, without the actor
    fit = none.report["bank_fit"]
    assert fit["noise_floor"] == pytest.approx(floor)
    assert fit["over_noise_floor"] == pytest.approx(fit["tom_single"]["mean"] / floor)


def test_redraw_particles_starts_each_refit_from_its_own_reconstruction(learned_actor, monkeypatch):
    """``--redraw-particles``: the i-th refit's warm fits start from the particles' draw i (the EEA's
    is draw 0, as is every refit's without it), so a refit is another search; the EEA is the same."""
    world = make_world("car")
    actor, _ = learned_actor("car", 1)
    draws = []
    real = selection.fit_class
    monkeypatch.setattr(selection, "fit_class", lambda w, cfg, *a, **k: draws.append(cfg.particle_draw) or real(w, cfg, *a, **k))
    same = pipeline.observe(world, actor, 1, _noisy_smoke(world, refits=2))
    assert draws == [0, 0]
    fresh = pipeline.observe(world, actor, 1, _noisy_smoke(world, refits=2, redraw_particles=True))
    assert draws[2:] == [1, 2]
    a, b = same.report["model_selection"], fresh.report["model_selection"]
    assert b["redraw_particles"] is True and "redraw_particles" not in a
    assert b["bank_distance"]["network"] == a["bank_distance"]["network"]  # the same EEA
    assert b["bank_distance"]["network#2"] != a["bank_distance"]["network#2"]  # another search
    assert fresh.report["config"]["observer"]["redraw_particles"] is True
    assert fresh.report["config"]["observer"]["particle_draw"] == 0  # the run's own (the EEA's) draw


def test_redraw_particles_needs_refits(tmp_path):
    with pytest.raises(RobotomError, match="needs refits"):
        ObserverConfig(redraw_particles=True)
    with pytest.raises(RobotomError, match="true or false"):
        ObserverConfig(refits=1, redraw_particles=1)
    r = CliRunner().invoke(main, ["run", "--env", "car", "--position-noise", "0.5", "--redraw-particles",
                                  "--scale", "smoke", "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "refits" in r.stderr and "Traceback" not in r.output
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_redraw_particles_is_refused_where_no_particles_are_drawn(tmp_path):
    """A redraw that would change nothing (a strategy without particles, a body without the car's
    kinematics, a tracker's noise not known) is a one-line error before any work, not a run whose
    report says the particles were drawn afresh."""
    world = make_world("car")
    exact = configure(scale_config("smoke", "car"), refits=1, redraw_particles=True)  # lm on exact poses
    with pytest.raises(RobotomError, match="nothing to redraw"):
        pipeline.run(world, 0, exact, progress=lambda *a: pytest.fail("work began"))
    noisy = _noisy_smoke(world, refits=1, redraw_particles=True)
    pipeline.refits_checked(pipeline.knowing_its_tracker(noisy), world)  # oe-pf with the run's own noise: fine
    with pytest.raises(RobotomError, match="tracker's noise"):
        pipeline.refits_checked(noisy, world)  # the noise not known (as robotom fit without --track-noise)
    tracks = tmp_path / "tracks.csv"
    tracks.write_text("trajectory,t,x,y,light_x,light_y\n" + "".join(f"0,{i / 10:g},{i},0,30,0\n" for i in range(6)))
    refit = ["--refits", "1", "--redraw-particles", "--scale", "smoke"]
    for args in (["observe", "--env", "car", "--actor", "robotom.braitenberg:car_seeker"],  # exact poses: lm
                 ["observe", "--env", "epuck", "--actor", "robotom.braitenberg:epuck_seeker", "--positions-only",
                  "--position-noise", "0.5"],  # oe-warm: no particles for the e-puck's body
                 ["run", "--env", "car", "--positions-only", "--position-noise", "0.5", "--strategy", "oe-warm"],
                 ["study", "--env", "car", "--seeds", "1", "--positions-only", "--position-noise", "0.5",
                  "--strategy", "oe-pf,lm"],  # one variant of two draws none
                 ["fit", "--env", "car", "--tracks", str(tracks)]):  # no --track-noise
        r = CliRunner().invoke(main, [*args, *refit, "--out", str(tmp_path / "out")])
        assert r.exit_code == 2 and "redraw" in r.stderr and "Traceback" not in r.output, (args, r.output)
        assert len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "out").exists()


def test_refit_until_needs_refits_and_a_known_noise(tmp_path):
    with pytest.raises(RobotomError, match="needs refits"):
        ObserverConfig(refit_until=1.5)
    with pytest.raises(RobotomError, match="at least 1"):
        ObserverConfig(refits=2, refit_until=0.9)
    with pytest.raises(RobotomError, match="at least 1"):
        ObserverConfig(refits=2, refit_until=float("nan"))
    with pytest.raises(RobotomError, match="at least 1"):
        ObserverConfig(refits=2, refit_until=True)
    # the library refuses before any work too, where the noise is not known (exact poses)
    world = make_world("car")
    config = configure(scale_config("smoke", "car"), refits=1, refit_until=1.5)
    with pytest.raises(RobotomError, match="does not know"):
        pipeline.run(world, 0, config, progress=lambda *a: pytest.fail("work began"))
    tracks = tmp_path / "tracks.csv"
    tracks.write_text("trajectory,t,x,y,light_x,light_y\n" + "".join(f"0,{i / 10:g},{i},0,30,0\n" for i in range(6)))
    for args in (["run", "--env", "car", "--refits", "2", "--refit-until", "1.5"],  # exact poses: no noise to compare with
                 ["run", "--env", "car", "--refit-until", "1.5", "--position-noise", "0.5"],
                 ["observe", "--env", "car", "--actor", "robotom.braitenberg:car_seeker", "--refits", "1", "--refit-until", "1.5"],
                 ["fit", "--env", "car", "--tracks", str(tracks), "--refits", "1", "--refit-until", "1.5"]):  # no --track-noise
        r = CliRunner().invoke(main, [*args, "--scale", "smoke", "--out", str(tmp_path / "out")])
        assert r.exit_code == 2 and "refit" in r.stderr and "Traceback" not in r.output
        assert len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "out").exists()


def test_auto_clip_fits_the_chosen_class_clipped_twin_and_keeps_it_for_a_vehicle_that_clips():
    cfg = _quick("epuck", model="auto+clip").observer
    assert cfg.model == "network" and cfg.select_models == AUTO_CLASSES and cfg.select_clipped
    assert not _quick("epuck", model="auto").observer.select_clipped
    assert not configure(_quick("epuck", model="auto+clip"), model="clip").observer.select_clipped
    assert [selection.clipped_twin(m) for m in ("network", "lag", "delay")] == ["clip", "clip+lag", "clip+delay"]
    with pytest.raises(RobotomError, match="clipped twin"):
        ObserverConfig(model="clip", select_clipped=True)
    # epuck_seeker clips its commands (min(1, ...)): the clipped twin follows the bank far more
    # closely than any arctan class, is kept, and predicts the held-out lights better
    world = make_world("epuck")
    actor = load_actor("robotom.braitenberg:epuck_seeker", world)
    small = dict(trajectories=6, lm_iterations=40)
    auto = pipeline.observe(world, actor, 0, configure(scale_config("quick", "epuck"), "lm", model="auto+clip", **small))
    plain = pipeline.observe(world, actor, 0, configure(scale_config("quick", "epuck"), "lm", **small))
    chosen = auto.report["model_selection"]
    assert chosen["candidates"][:3] == list(AUTO_CLASSES) and chosen["candidates"][-1].startswith("clip")
    assert chosen["chosen"] == chosen["candidates"][-1]
    scores = chosen["bank_distance"]
    assert scores[chosen["chosen"]] < 0.5 * min(scores[m] for m in AUTO_CLASSES)
    assert auto.eea.layers.output == "clip"
    assert auto.report["heldout"]["tom_single"]["mean"] < 0.5 * plain.report["heldout"]["tom_single"]["mean"]
    # refits after the twin search the class kept, the clipped one; the twin's fit is the same with them
    twin = chosen["candidates"][-1]
    more = pipeline.observe(world, actor, 0, configure(scale_config("quick", "epuck"), "lm", model="auto+clip", refits=1, **small))
    record = more.report["model_selection"]
    assert record["candidates"] == [*AUTO_CLASSES, twin, f"{twin}#2"]
    assert record["bank_distance"][twin] == scores[twin]
    assert record["bank_distance"][f"{twin}#2"] != scores[twin]  # another search of that class
    assert more.eea.layers.output == "clip"


def test_refit_names_take_the_classes_in_turn():
    """The refits' names: the chosen class alone where it is the EEA's; with the EEA's class in turn
    where another was chosen, each numbered after its class's fits before it."""
    assert selection.refit_names(["network"], 3) == ["network#2", "network#3", "network#4"]
    assert selection.refit_names(["lag", "network"], 3) == ["lag#2", "network#2", "lag#3"]
    assert selection.refit_names(["clip+delay", "network"], 1) == ["clip+delay#2"]
    assert selection.refit_names(["delay", "network"], 0) == []


def _fake_fits(monkeypatch, distances: dict[str, float]) -> list[str]:
    """``selection.fit_class`` and ``bank_distance`` stood in for: each fit is tagged with the class it
    was asked for and its turn, and follows the bank at the distance ``distances`` gives that tag
    (``"lag"``, ``"lag@2"`` for the second fit of lag, ...; the EEA's own result is ``"network"``).
    Returns the classes fitted, in order."""
    fitted: list[str] = []

    def fit(world, config, result, model, rng, progress):
        fitted.append(model)
        turn = fitted.count(model) + (model == config.model)
        tag = model if turn == 1 else f"{model}@{turn}"
        return dataclasses.replace(result, layers=(tag,), models=np.full((1, 1), len(fitted), dtype=float))

    monkeypatch.setattr(selection, "fit_class", fit)
    monkeypatch.setattr(selection, "bank_distance", lambda world, result: distances[result.layers[0]])
    return fitted


def _eea_result() -> "selection.EEAResult":
    return selection.EEAResult(models=np.zeros((1, 1)), fitness=np.zeros(1), members=np.array([0]), layers=("network",),
                               placements=np.zeros((0, 1)), scene=None, trajectories=np.zeros((0, 2, 3)), history=[],
                               trace=np.zeros(0), cycle_best=np.zeros((0, 1)))


def test_refits_fit_the_chosen_class_and_the_network_in_turn(monkeypatch):
    """Where the bank chose a class with memory, the refits fit it and the plain network in turn (a
    network refit that follows the bank more closely is kept); where it chose the network, every
    refit is of the network."""
    world = make_world("car")
    config = _quick("car", model="auto", refits=3).observer
    fitted = _fake_fits(monkeypatch, {"network": 3.0, "lag": 2.0, "delay": 2.5,
                                      "lag@2": 2.2, "network@2": 0.7, "lag@3": 1.9})
    out = selection.select_class(world, config, _eea_result(), np.random.default_rng(0))
    assert fitted == ["lag", "delay", "lag", "network", "lag"]
    assert out.selection["candidates"] == ["network", "lag", "delay", "lag#2", "network#2", "lag#3"]
    assert out.selection["chosen"] == "network#2" and out.layers == ("network@2",)
    assert out.selection["bank_distance"]["network#2"] == 0.7
    fitted = _fake_fits(monkeypatch, {"network": 1.0, "lag": 2.0, "delay": 2.5, "network@2": 1.1, "network@3": 0.9})
    out = selection.select_class(world, dataclasses.replace(config, refits=2), _eea_result(), np.random.default_rng(0))
    assert fitted == ["lag", "delay", "network", "network"]
    assert out.selection["candidates"] == ["network", "lag", "delay", "network#2", "network#3"]
