"""The run folder's on-disk format: versioned arrays, run folders, checkpoints."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from robotom import runfolder
from robotom.controller import Controller, n_params
from robotom.errors import RobotomError
from robotom.exploitation import STRATEGIES
from robotom.runfolder import (
    CHECKPOINT,
    FORMAT_VERSION,
    RUN_DATA,
    load_checkpoint,
    load_run,
    read_arrays,
    run_data_arrays,
    save_checkpoint,
    write_arrays,
    write_run,
)

LAYERS = (2, 4, 2)  # the car's default network


def one_line(exc_info, *fragments):
    msg = str(exc_info.value)
    assert "\n" not in msg, msg
    for f in fragments:
        assert str(f) in msg, (f, msg)
    return msg


def some_arrays():
    rng = np.random.default_rng(0)
    return {
        "matrix": rng.normal(size=(3, 4)),
        "ints": np.arange(5, dtype=np.int64),
        "scalar": np.asarray(7),
        "text": np.asarray("hello"),
        "empty": np.zeros(0),
    }


def assert_same_arrays(got, want):
    assert sorted(got) == sorted(want)
    for k, v in want.items():
        assert got[k].dtype == np.asarray(v).dtype, k
        np.testing.assert_array_equal(got[k], v)


# -- write_arrays / read_arrays -------------------------------------------------
def test_arrays_round_trip_with_version_and_kind(tmp_path):
    path = tmp_path / "sub" / "a.npz"
    arrays = some_arrays()
    write_arrays(path, arrays, RUN_DATA)
    assert_same_arrays(read_arrays(path, RUN_DATA), arrays)
    with np.load(path, allow_pickle=False) as z:  # what is on disk
        assert int(z["format_version"]) == FORMAT_VERSION
        assert str(z["kind"]) == RUN_DATA
    assert [p.name for p in path.parent.iterdir()] == ["a.npz"]  # no temporary file left


def test_files_without_a_format_version_read_as_version_1(tmp_path):
    path = tmp_path / "old.npz"
    arrays = some_arrays()
    np.savez(path, **arrays)  # as the previous release wrote data.npz and checkpoints
    assert_same_arrays(read_arrays(path, RUN_DATA), arrays)
    assert_same_arrays(read_arrays(path, CHECKPOINT), arrays)


def test_reserved_names_and_python_objects_are_refused(tmp_path):
    path = tmp_path / "a.npz"
    for bad in ({"kind": np.zeros(1)}, {"format_version": np.zeros(1)}, {"x": np.array([{}, 1], dtype=object)}):
        with pytest.raises(ValueError):
            write_arrays(path, bad, RUN_DATA)
    assert not path.exists()


def test_wrong_kind_is_a_one_line_error(tmp_path):
    path = tmp_path / "a.npz"
    write_arrays(path, some_arrays(), CHECKPOINT)
    with pytest.raises(RobotomError) as e:
        read_arrays(path, RUN_DATA)
    one_line(e, path, CHECKPOINT, RUN_DATA)


def test_a_newer_format_version_is_a_one_line_error(tmp_path):
    path = tmp_path / "a.npz"
    np.savez(path, x=np.zeros(2), format_version=np.asarray(FORMAT_VERSION + 1), kind=np.asarray(RUN_DATA))
    with pytest.raises(RobotomError) as e:
        read_arrays(path, RUN_DATA)
    one_line(e, path, "newer", FORMAT_VERSION + 1)


@pytest.mark.parametrize("version", ["one", 0, 1.5])
def test_a_malformed_format_version_is_refused(tmp_path, version):
    path = tmp_path / "a.npz"
    np.savez(path, x=np.zeros(2), format_version=np.asarray(version), kind=np.asarray(RUN_DATA))
    with pytest.raises(RobotomError) as e:
        read_arrays(path, RUN_DATA)
    one_line(e, path, "format_version")


def test_truncated_garbage_pickled_and_missing_files_are_one_line_errors(tmp_path):
    path = tmp_path / "a.npz"
    write_arrays(path, some_arrays(), RUN_DATA)
    data = path.read_bytes()
    for content in (data[: len(data) // 2], b"garbage", b""):
        path.write_bytes(content)
        with pytest.raises(RobotomError) as e:
            read_arrays(path, RUN_DATA)
        one_line(e, path, "not a readable")
    np.savez(path, x=np.array([{"a": 1}], dtype=object))  # needs pickle: never loaded
    with pytest.raises(RobotomError) as e:
        read_arrays(path, RUN_DATA)
    one_line(e, path, "not a readable")
    with pytest.raises(RobotomError) as e:
        read_arrays(tmp_path / "none.npz", RUN_DATA)
    one_line(e, tmp_path / "none.npz", "missing")


# -- run folders -------------------------------------------------------------------
def controller(seed, layers=LAYERS):
    return Controller("car", layers, np.random.default_rng(seed).normal(size=n_params(layers)))


def fake_run(n_traps=5, cycles=3):
    """Duck-typed actor, EEA result, exploitation result and passive result."""
    rng = np.random.default_rng(1)
    actor = controller(99)
    models = np.stack([controller(i).params for i in range(4)])
    eea = SimpleNamespace(
        ensemble=models[:2],
        layers=LAYERS,
        trace=rng.uniform(1, 5, size=12),
        cycle_best=models[:1].repeat(cycles, axis=0),
        scene=SimpleNamespace(lights=rng.normal(size=(cycles, 2)), traps=np.full((cycles, 2), 1e9)),
    )
    ex = SimpleNamespace(
        trap_angles=np.linspace(0, 2 * np.pi, n_traps, endpoint=False),
        light_angles={s: rng.uniform(0, 6, n_traps) for s in STRATEGIES},
        errors={s: rng.uniform(0, 9, n_traps) for s in STRATEGIES},
    )
    passive = SimpleNamespace(trace=rng.uniform(1, 5, size=12))
    history = [{"trajectories": c + 1, "iteration": 10 * (c + 1), "heldout_best": 3.0 / (c + 1)} for c in range(cycles)]
    report = {"env": "car", "errors": {s: {"mean": 1.0} for s in STRATEGIES}, "history": history,
              "random": {"history": history}}
    return actor, models, eea, ex, passive, report


def test_run_data_arrays_holds_what_the_figures_need():
    actor, _, eea, ex, passive, _ = fake_run()
    a = run_data_arrays(actor, eea, ex, passive)
    expected = set(runfolder.NPZ_ARRAYS) | {"bank_lights", "bank_traps", "actor_output", "model_output"}
    expected |= {f"exploit_{w}_{s}" for w in ("light_angles", "errors") for s in STRATEGIES}
    assert set(a) == expected
    np.testing.assert_array_equal(a["actor_params"], actor.params)
    np.testing.assert_array_equal(a["actor_layers"], LAYERS)
    np.testing.assert_array_equal(a["model_params"], eea.ensemble)
    np.testing.assert_array_equal(a["trace_random"], passive.trace)
    np.testing.assert_array_equal(a["bank_lights"], eea.scene.lights)
    for s in STRATEGIES:
        np.testing.assert_array_equal(a[f"exploit_errors_{s}"], ex.errors[s])
    assert run_data_arrays(actor, eea, ex)["trace_random"].shape == (0,)


def test_write_run_writes_every_file_and_load_run_reads_it(tmp_path):
    actor, models, eea, ex, passive, report = fake_run()
    ctrls = [Controller("car", LAYERS, m) for m in models]
    before = json.dumps(report)
    out = tmp_path / "run"
    write_run(out, report, ctrls, actor, run_data_arrays(actor, eea, ex, passive))
    assert json.dumps(report) == before  # the caller's report is not changed
    for i, m in enumerate(ctrls):
        np.testing.assert_array_equal(Controller.load(out / "models" / f"model_{i}.json").params, m.params)
    assert (out / "models" / "best.json").read_bytes() == (out / "models" / "model_0.json").read_bytes()
    np.testing.assert_array_equal(Controller.load(out / "actor.json").params, actor.params)
    saved = json.loads((out / "report.json").read_text())
    assert saved["format"] == FORMAT_VERSION
    assert {k: v for k, v in saved.items() if k != "format"} == report
    run = load_run(out)
    np.testing.assert_array_equal(run.model_params, eea.ensemble)
    np.testing.assert_array_equal(run.trace, eea.trace)
    np.testing.assert_array_equal(run.exploit_light_angles["tom_single"], ex.light_angles["tom_single"])
    assert run.cycle_trajectories() == [1, 2, 3]


def test_a_run_of_clipped_models_reads_back_clipped_and_an_older_file_as_arctan(tmp_path):
    """The output transfer is part of the models' architecture: a run folder of clipped models
    reads back as clipped (so its figures run the models as the observer fitted them), one
    written before the transfer was kept reads as the paper's arctan, and a bad value is a
    one-line error naming the file."""
    from robotom.controller import Layers, model_class, output_of

    actor, models, eea, ex, passive, report = fake_run()
    eea.layers = Layers(LAYERS, "clip")
    a = run_data_arrays(actor, eea, ex, passive)
    out = tmp_path / "run"
    write_run(out, report, [Controller("car", eea.layers, m) for m in models], actor, a)
    run = load_run(out)
    assert output_of(run.model_layers) == "clip" and output_of(run.actor_layers) == "arctan"
    assert model_class(run.model_params.shape[1], run.model_layers) == "clip"
    older = {k: v for k, v in a.items() if k not in ("actor_output", "model_output")}
    write_arrays(out / "data.npz", older, RUN_DATA)
    assert output_of(load_run(out).model_layers) == "arctan"
    write_arrays(out / "data.npz", {**a, "model_output": np.asarray("tanh")}, RUN_DATA)
    with pytest.raises(RobotomError) as e:
        load_run(out)
    one_line(e, "data.npz", "model_output", "arctan, clip")


def test_report_json_is_written_last(tmp_path, monkeypatch):
    actor, models, eea, ex, passive, report = fake_run()
    out = tmp_path / "run"
    seen = []
    real = runfolder.atomic_write_json

    def spy(path, obj):
        seen.append(sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()))
        real(path, obj)

    monkeypatch.setattr(runfolder, "atomic_write_json", spy)
    write_run(out, report, [Controller("car", LAYERS, models[0])], actor, run_data_arrays(actor, eea, ex, passive))
    assert seen == [["actor.json", "data.npz", "models/best.json", "models/model_0.json"]]


def test_a_failure_while_writing_data_leaves_no_report(tmp_path):
    actor, models, eea, ex, passive, report = fake_run()
    out = tmp_path / "run"
    good = run_data_arrays(actor, eea, ex, passive)
    write_run(out, report, [actor], actor, good)
    assert (out / "report.json").is_file()
    bad = {**good, "trace": np.array([object()], dtype=object)}
    with pytest.raises(ValueError):
        write_run(out, report, [actor], actor, bad)  # over a finished run: it is no longer one
    assert not (out / "report.json").exists()
    with pytest.raises(ValueError):
        write_run(tmp_path / "fresh", report, [actor], actor, bad)
    assert not (tmp_path / "fresh" / "report.json").exists()


def test_a_report_of_a_newer_format_is_refused(tmp_path):
    actor, models, eea, ex, passive, report = fake_run()
    out = tmp_path / "run"
    write_run(out, report, [actor], actor, run_data_arrays(actor, eea, ex, passive))
    (out / "report.json").write_text(json.dumps({**report, "format": FORMAT_VERSION + 1}))
    with pytest.raises(RobotomError) as e:
        load_run(out)
    one_line(e, out / "report.json", "newer")


def test_a_data_npz_of_another_kind_is_refused_by_load_run(tmp_path):
    actor, models, eea, ex, passive, report = fake_run()
    out = tmp_path / "run"
    data = run_data_arrays(actor, eea, ex, passive)
    write_run(out, report, [actor], actor, data)
    write_arrays(out / "data.npz", data, CHECKPOINT)
    with pytest.raises(RobotomError) as e:
        load_run(out)
    one_line(e, out / "data.npz", CHECKPOINT)


# -- checkpoints -----------------------------------------------------------------
def test_checkpoint_round_trip_and_none_when_absent(tmp_path):
    path = tmp_path / "eea.ckpt.npz"
    assert load_checkpoint(path) is None
    arrays = some_arrays()
    meta = {"history": [{"trajectories": 1, "generation": 5}], "rng": {"state": {"key": [1, 2]}}, "name": "x"}
    save_checkpoint(path, arrays, meta)
    got = load_checkpoint(path)
    assert got is not None
    got_arrays, got_meta = got
    assert_same_arrays(got_arrays, arrays)
    assert got_meta == meta
    with pytest.raises(ValueError):
        save_checkpoint(path, {"meta": np.zeros(1)}, {})


def test_a_checkpoint_of_the_previous_release_loads(tmp_path):
    path = tmp_path / "eea.ckpt.npz"
    np.savez(path, u=np.ones(3), meta=np.asarray(json.dumps({"fingerprint": "f"})))
    arrays, meta = load_checkpoint(path)
    np.testing.assert_array_equal(arrays["u"], np.ones(3))
    assert meta == {"fingerprint": "f"}


def test_malformed_checkpoints_are_one_line_errors(tmp_path):
    path = tmp_path / "eea.ckpt.npz"
    cases = {
        "garbage": lambda: path.write_bytes(b"garbage"),
        "other kind": lambda: write_arrays(path, {"meta": np.asarray("{}")}, RUN_DATA),
        "no meta": lambda: write_arrays(path, {"u": np.ones(2)}, CHECKPOINT),
        "meta not json": lambda: write_arrays(path, {"meta": np.asarray("{oops")}, CHECKPOINT),
        "meta not an object": lambda: write_arrays(path, {"meta": np.asarray("[1]")}, CHECKPOINT),
        "newer": lambda: np.savez(path, meta=np.asarray("{}"), format_version=np.asarray(FORMAT_VERSION + 1),
                                  kind=np.asarray(CHECKPOINT)),
    }
    for what, make in cases.items():
        make()
        with pytest.raises(RobotomError) as e:
            load_checkpoint(path)
        msg = one_line(e, f"checkpoint {path} is unreadable (", "); delete it to start afresh")
        assert msg.endswith("delete it to start afresh"), (what, msg)
