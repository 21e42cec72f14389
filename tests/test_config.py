"""Configuration: validated when built, one way to apply presets and overrides, read back from reports."""

import json

import pytest

from robotom.actor_learning import ActorConfig
from robotom.config import SCALES, RunConfig, configure, from_dict, scale_config
from robotom.errors import RobotomError
from robotom.es import ESConfig
from robotom.exploitation import ExploitConfig
from robotom.io import to_json
from robotom.lm import LMConfig
from robotom.observer_config import ObserverConfig
from robotom.strategies import CMAConfig, get_strategy, strategy_names


def round_trip(config):
    return RunConfig.from_dict(json.loads(to_json(config.to_dict())))


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("env", ["car", "epuck"])
@pytest.mark.parametrize("strategy", strategy_names())
def test_every_configuration_reads_back_from_the_dict_it_writes(scale, env, strategy):
    config = configure(scale_config(scale, env), strategy, metric="blend", exploration="random")
    back = round_trip(config)
    assert back == config
    assert isinstance(back.observer.hidden, tuple) and isinstance(back.observer.lm.trial_factors, tuple)
    assert back.observer.ensemble_tolerance == config.observer.ensemble_tolerance  # None for "paper"


def test_a_reports_config_rebuilds_the_runs_configuration(tmp_path):
    from robotom.cli import main
    from click.testing import CliRunner

    out = tmp_path / "obs"
    r = CliRunner().invoke(main, ["observe", "--env", "epuck", "--actor", "helper_actors:wheels", "--scale", "smoke",
                                  "--strategy", "paper", "--out", str(out)])
    assert r.exit_code == 0, r.output
    report = json.loads((out / "report.json").read_text())
    rebuilt = RunConfig.from_dict(report["config"])
    assert rebuilt == configure(scale_config("smoke", "epuck"), "paper")


def test_configure_applies_the_preset_then_the_overrides():
    base = scale_config("quick", "car")
    paper = configure(base, "paper", generations=600)
    assert paper.observer.strategy == "paper" and paper.observer.es == ESConfig() and paper.observer.ensemble_tolerance is None
    assert paper.observer.generations == 600
    assert paper.actor == base.actor and paper.exploit == base.exploit
    # None means "not given": nothing changes.
    assert configure(base, None, metric=None, lm_iterations=None) == base
    # The preset of every strategy is what the strategy says it is.
    for name in strategy_names():
        obs = configure(base, name).observer
        assert {k: getattr(obs, k) for k in get_strategy(name).preset()} == get_strategy(name).preset()
    with pytest.raises(RobotomError, match="unknown observer setting"):
        configure(base, iterations=3)
    with pytest.raises(RobotomError, match="unknown strategy"):
        configure(base, "annealing")


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: ESConfig(population=0), "population"),
        (lambda: ESConfig(init_sigma=0.0), "init_sigma"),
        (lambda: LMConfig(trial_factors=()), "lm:"),
        (lambda: LMConfig(reject_factor=0.5), "reject"),
        (lambda: CMAConfig(popsize=1), "popsize"),
        (lambda: ActorConfig(attempts=0), "attempts"),
        (lambda: ExploitConfig(n_traps=0), "n_traps"),
        (lambda: RunConfig(n_heldout=0), "n_heldout"),
        (lambda: ObserverConfig(strategy="paper", es=ESConfig(), ensemble_tolerance=None, generations=5, trajectories=12),
         r"generations \(5\) must be at least the number of trajectories \(12\)"),
        (lambda: ObserverConfig(restart_ratio=0.5), "restart_ratio"),
        (lambda: ObserverConfig(ensemble_tolerance=0.5), "ensemble_tolerance"),
        (lambda: configure(scale_config("quick", "car"), "paper", n_models=21), "n_models"),
    ],
)
def test_bad_values_fail_when_the_configuration_is_built(make, message):
    with pytest.raises(RobotomError, match=message):
        make()


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d["observer"].update(generations="many"), r"config.observer.generations: expected an integer"),
        (lambda d: d["observer"].update(generations=True), r"config.observer.generations: expected an integer"),
        (lambda d: d["observer"]["lm"].update(fd_step="x"), r"config.observer.lm.fd_step: expected a number"),
        (lambda d: d["observer"].update(hidden=4), r"config.observer.hidden: expected a list"),
        (lambda d: d["observer"].update(speed=3), r"config.observer: unknown key\(s\) speed"),
        (lambda d: d.update(actor=[1]), r"config.actor: expected an object"),
        (lambda d: d["observer"].update(strategy="warp"), "unknown strategy 'warp'"),
        (lambda d: d["observer"].update(trajectories=0), "trajectories must be at least 1"),
    ],
)
def test_a_malformed_config_dict_gets_a_one_line_error_naming_the_key(mutate, message):
    d = json.loads(to_json(RunConfig().to_dict()))
    mutate(d)
    with pytest.raises(RobotomError, match=message):
        RunConfig.from_dict(d)


def test_missing_keys_take_their_defaults():
    assert from_dict(RunConfig, {"observer": {"trajectories": 4}}) == RunConfig(observer=ObserverConfig(trajectories=4))
