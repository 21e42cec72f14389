"""Figures: small but real runs, written in the run-folder format, drawn as PNGs."""

import json
import shutil

import numba
import numpy as np
import pytest

from pngcheck import check_png

from robotom import placement, runfolder
from robotom.actors import observe_actor
from robotom.eea import HeldoutHook, Observer
from robotom.observer_config import ObserverConfig
from robotom.errors import RobotomError
from robotom.exploitation import STRATEGIES, ExploitConfig, exploit
from robotom.figures import FIGURE_FILES, RunData, load_run, make_figures
from robotom.figures.common import DPI, PANEL
from robotom.worlds import make_world

#: whole reproductions and real runs: left out by `pytest -m "not slow"`
pytestmark = pytest.mark.slow

WORLDS = ("car", "epuck")
SEEDS = (0, 1)


def write_run(run_dir, env, seed, learned_actor):
    """One run: actor, EEA and random observers, exploitation; saved by the run folder's writer."""
    world = make_world(env)
    ctrl, _ = learned_actor(env, seed)
    rng = np.random.default_rng(100 + seed)
    held_scene = placement.decode(world, placement.random_placements(world, 5, rng))
    held_actual = observe_actor(world, ctrl, held_scene)
    observe = lambda s: observe_actor(world, ctrl, s)
    config = ObserverConfig(generations=40, trajectories=3)
    res = Observer(world, config).run(observe, rng, [HeldoutHook(held_scene, held_actual)])
    rnd = Observer(world, ObserverConfig(generations=40, trajectories=3, exploration="random")).run(
        observe, rng, [HeldoutHook(held_scene, held_actual)]
    )
    ex = exploit(world, observe, res.ensemble, res.layers, ExploitConfig(n_traps=12, n_candidates=24))
    arrays = runfolder.run_data_arrays(ctrl, res, ex, rnd)
    report = {
        "env": env,
        "world": world.describe(),
        "errors": ex.summary(),
        "history": res.history,
        "random": {"history": rnd.history},
    }
    runfolder.write_run(run_dir, report, res.controllers(env), ctrl, arrays)
    return arrays


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """These batches are tiny: on a busy machine, Numba's thread pool only costs time."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


@pytest.fixture(scope="module")
def saved(tmp_path_factory, one_thread, learned_actor):
    root = tmp_path_factory.mktemp("runs")
    arrays, runs = {}, {}
    for env in WORLDS:
        for seed in SEEDS:
            d = root / f"{env}-{seed}"
            arrays[d] = write_run(d, env, seed, learned_actor)
            runs.setdefault(env, []).append(load_run(d))
    return root, arrays, runs


def test_load_run_round_trips_the_arrays(saved):
    _, arrays, _ = saved
    for run_dir, a in arrays.items():
        run = load_run(run_dir)
        assert isinstance(run, RunData)
        assert run.env == run_dir.name.split("-")[0]
        assert run.path == run_dir
        np.testing.assert_array_equal(run.actor_params, a["actor_params"])
        assert run.actor_layers == tuple(a["actor_layers"])
        assert run.model_layers == tuple(a["model_layers"])
        np.testing.assert_array_equal(run.model_params, a["model_params"])
        np.testing.assert_array_equal(run.best_model, a["model_params"][0])
        np.testing.assert_array_equal(run.trace, a["trace"])
        np.testing.assert_array_equal(run.trace_random, a["trace_random"])
        np.testing.assert_array_equal(run.cycle_best, a["cycle_best"])
        np.testing.assert_array_equal(run.exploit_trap_angles, a["exploit_trap_angles"])
        for s in STRATEGIES:
            np.testing.assert_array_equal(run.exploit_light_angles[s], a[f"exploit_light_angles_{s}"])
            np.testing.assert_array_equal(run.exploit_errors[s], a[f"exploit_errors_{s}"])
        assert [h["trajectories"] for h in run.history] == [1, 2, 3]
        assert run.cycle_trajectories() == [1, 2, 3]
        assert all("heldout_best" in h for h in run.random_history)


def figure_sizes(n_worlds, n_cycle_columns):
    """Each figure's size in inches, as laid out for ``n_worlds`` worlds (0.6 in for the title)."""
    return {
        "fig7_actor_trajectories.png": (n_worlds * (PANEL + 0.4), PANEL + 0.4 + 0.6),
        "fig8_observer_progress.png": (PANEL * 1.6, PANEL + 0.6),
        "fig9_eea_progress.png": (n_cycle_columns * PANEL, n_worlds * PANEL + 0.6),
        "fig11_exploitation.png": (4 * PANEL, n_worlds * PANEL + 0.6),
        "fig12_network_comparison.png": (2 * (PANEL + 0.8), PANEL + 0.4 + 0.6),
        "fig_eea_vs_random.png": (n_worlds * (PANEL + 0.4), PANEL + 0.6),
    }


def check_pngs(paths, out_dir, n_worlds):
    assert [p.name for p in paths] == list(FIGURE_FILES)
    sizes = figure_sizes(n_worlds, n_cycle_columns=3)  # 3 cycles: all three shown in Figure 9
    for p in paths:
        assert p.parent == out_dir
        w, h = sizes[p.name]
        check_png(p, size_px=(w * DPI, h * DPI))


def test_make_figures_writes_all_six_pngs(saved, tmp_path):
    _, _, runs = saved
    out = tmp_path / "figs" / "nested"
    paths = make_figures(runs, out)
    check_pngs(paths, out, n_worlds=len(WORLDS))


def test_a_subset_of_worlds_works(saved, tmp_path):
    _, _, runs = saved
    # One world, one run: no car for Figure 12, no band for the means.
    paths = make_figures({"epuck": runs["epuck"][:1]}, tmp_path)
    check_pngs(paths, tmp_path, n_worlds=1)


def test_no_runs_is_a_clear_error(tmp_path):
    with pytest.raises(RobotomError, match="no runs"):
        make_figures({"car": []}, tmp_path)


def test_runs_of_the_wrong_world_are_refused(saved, tmp_path):
    _, _, runs = saved
    with pytest.raises(RobotomError, match="epuck"):
        make_figures({"car": runs["epuck"]}, tmp_path)


@pytest.fixture
def copy_of_run(saved, tmp_path):
    root, _, _ = saved
    d = tmp_path / "run"
    shutil.copytree(root / "car-0", d)
    return d


def one_line(exc_info):
    msg = str(exc_info.value)
    assert "\n" not in msg
    return msg


def test_missing_data_npz_names_the_file(copy_of_run):
    (copy_of_run / "data.npz").unlink()
    with pytest.raises(RobotomError) as e:
        load_run(copy_of_run)
    assert "data.npz" in one_line(e) and str(copy_of_run) in str(e.value)


def test_missing_or_malformed_report_names_the_file(copy_of_run):
    report = copy_of_run / "report.json"
    report.write_text("{not json")
    with pytest.raises(RobotomError, match="report.json.*not valid JSON") as e:
        load_run(copy_of_run)
    one_line(e)
    report.write_text(json.dumps({"env": "car", "errors": {}, "history": [], "random": {}}))
    with pytest.raises(RobotomError, match="random.history"):
        load_run(copy_of_run)
    report.unlink()
    with pytest.raises(RobotomError, match="report.json.*missing"):
        load_run(copy_of_run)


def test_malformed_data_npz_names_the_file_and_the_array(copy_of_run):
    npz = copy_of_run / "data.npz"
    arrays = runfolder.read_arrays(npz, runfolder.RUN_DATA)
    runfolder.write_arrays(npz, {k: v for k, v in arrays.items() if k != "trace"}, runfolder.RUN_DATA)
    with pytest.raises(RobotomError, match="data.npz.*trace") as e:
        load_run(copy_of_run)
    one_line(e)
    runfolder.write_arrays(npz, {**arrays, "model_params": arrays["model_params"][:, :-1]}, runfolder.RUN_DATA)
    with pytest.raises(RobotomError, match="model_params"):
        load_run(copy_of_run)
    npz.write_bytes(b"not a zip file")
    with pytest.raises(RobotomError, match="data.npz.*not a readable") as e:
        load_run(copy_of_run)
    one_line(e)


def test_a_run_folder_of_the_previous_release_still_loads(copy_of_run, saved):
    """data.npz without format_version, report.json without format: read as version 1."""
    root, all_arrays, _ = saved
    arrays = all_arrays[root / "car-0"]
    np.savez(copy_of_run / "data.npz", **arrays)
    report = json.loads((copy_of_run / "report.json").read_text())
    del report["format"]
    (copy_of_run / "report.json").write_text(json.dumps(report))
    run = load_run(copy_of_run)
    np.testing.assert_array_equal(run.model_params, arrays["model_params"])
