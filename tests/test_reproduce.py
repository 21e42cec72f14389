"""`robotom reproduce`: tables, resume, executors."""

import json

import numpy as np
import os
import signal
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from killing import kill_when
from pngcheck import check_png
from robotom import reproduce as rp
from robotom.errors import RobotomError
from robotom.cli import main

#: whole reproductions and real runs: left out by `pytest -m "not slow"`
pytestmark = pytest.mark.slow

FILES = ["runs/car/run_01/report.json", "runs/epuck/run_00/data.npz", "table3.json", "table3.csv", "active_vs_passive.json"]


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "one_worker"
    result = rp.reproduce(out, ["car", "epuck"], runs=2, scale="smoke", workers=1)
    return out, result


def test_table3_has_ours_beside_the_papers(smoke):
    out, result = smoke
    t3 = json.loads((out / "table3.json").read_text())
    assert set(t3) == {"car", "epuck"}
    for env, row in t3.items():
        for k in ("straight_line", "tom_single", "tom_ensemble"):
            assert len(row[k]["runs"]) == 2
            assert row[k]["mean"] == pytest.approx(sum(row[k]["runs"]) / 2)
            assert row[k]["se"] == pytest.approx(abs(row[k]["runs"][0] - row[k]["runs"][1]) / 2)
        assert row["ratio"]["tom_single"] == pytest.approx(row["tom_single"]["mean"] / row["straight_line"]["mean"])
    assert t3["car"]["paper"]["straight_line"] == {"mean": 5.93, "se": 0.54}
    assert t3["epuck"]["paper"]["ratio"]["tom_single"] == pytest.approx(0.083, abs=0.001)
    md = (out / "table3.md").read_text()
    assert "car (PhysX)" in md and "epuck (EnKi)" in md and "5.93 ± 0.54" in md
    # both ratios: of the means (the paper's), and the median of the runs' own ratios
    per_run = [a / b for a, b in zip(t3["car"]["tom_single"]["runs"], t3["car"]["straight_line"]["runs"])]
    assert t3["car"]["ratio_median"]["tom_single"] == pytest.approx(float(np.median(per_run)))
    assert "median of runs" in md
    # the oracle and the model-free baseline beside them, and the gap to the oracle
    for env, row in t3.items():
        assert len(row["oracle"]["runs"]) == 2 and len(row["model_free"]["runs"]) == 2
        assert row["oracle_gap"]["tom_ensemble"] == pytest.approx(row["tom_ensemble"]["mean"] / row["oracle"]["mean"])
    assert "| oracle | model-free |" in md
    csv = (out / "table3.csv").read_text().splitlines()
    assert csv[0] == "world,source,strategy,mean,se,ratio_to_straight_line,median_ratio_to_straight_line,runs,actor_world"
    assert all(line.endswith(",fast") for line in csv[1:] if ",robotom," in line)
    assert len(csv) == 1 + 2 * (3 * 2 + 2)
    avp = json.loads((out / "active_vs_passive.json").read_text())
    assert avp["car"]["curves"]["eea"]["trajectories"] == [1, 2, 3]
    assert set(avp["car"]["needed"]) == {"eea", "random"}


def test_figures_are_written(smoke):
    out, result = smoke
    names = sorted(os.path.basename(p) for p in result["figures"])
    for fig in ("fig7", "fig8", "fig9", "fig11", "fig12", "fig_eea_vs_random"):
        assert any(n.startswith(fig) for n in names), names
    assert len(names) == 6
    for p in result["figures"]:
        check_png(p)


def test_results_do_not_depend_on_the_number_of_workers(smoke, tmp_path):
    out, _ = smoke
    rp.reproduce(tmp_path, ["car", "epuck"], runs=2, scale="smoke", workers=2, figures=False)
    for f in FILES:
        assert (tmp_path / f).read_bytes() == (out / f).read_bytes(), f


def test_finished_runs_are_skipped_and_missing_ones_redone(smoke, tmp_path):
    out, _ = smoke
    rp.reproduce(tmp_path, ["car"], runs=2, scale="smoke", figures=False)
    done = tmp_path / "runs/car/run_00/report.json"
    stamp = done.stat().st_mtime_ns
    (tmp_path / "runs/car/run_01/report.json").unlink()
    rp.reproduce(tmp_path, ["car"], runs=2, scale="smoke", figures=False)
    assert done.stat().st_mtime_ns == stamp
    assert (tmp_path / "runs/car/run_01/report.json").read_bytes() == (out / "runs/car/run_01/report.json").read_bytes()


def test_a_smaller_reproduce_keeps_exactly_its_runs_and_a_world_named_twice_is_refused(smoke, tmp_path):
    out, _ = smoke
    import shutil

    shutil.copytree(out, tmp_path / "d")
    rp.reproduce(tmp_path / "d", ["car"], runs=1, scale="smoke", figures=False)
    assert sorted(p.name for p in (tmp_path / "d" / "runs").iterdir()) == ["car"]
    assert sorted(p.name for p in (tmp_path / "d" / "runs" / "car").iterdir()) == ["run_00"]
    assert json.loads((tmp_path / "d" / "table3.json").read_text())["car"]["straight_line"]["runs"] == [
        json.loads((out / "table3.json").read_text())["car"]["straight_line"]["runs"][0]]
    with pytest.raises(RobotomError, match="names a world twice"):
        rp.reproduce(tmp_path / "e", ["car", "car"], runs=1, scale="smoke", figures=False)
    assert not (tmp_path / "e").exists()


def test_finished_runs_of_another_configuration_are_refused_not_mixed_in(smoke):
    out, _ = smoke
    before = (out / "table3.json").read_bytes()
    from robotom.embodiment import EmbodimentConfig
    from robotom.observation import ObservationConfig

    for kw in ({"strategy": "paper"}, {"metric": "delta"}, {"seed": 1},
               {"observation": ObservationConfig(position_noise=0.5)},
               {"embodiment": EmbodimentConfig(actuator_noise=0.05)}):
        with pytest.raises(RobotomError, match="another scale, strategy, metric, observation, actor or seed"):
            rp.reproduce(out, ["car"], runs=1, scale="smoke", figures=False, **kw)
    assert (out / "table3.json").read_bytes() == before  # nothing rewritten
    assert not any(p.name.endswith("robotom-partial") for p in out.parent.iterdir())  # no work begun
    with pytest.raises(RobotomError, match="car has no body parameter 'axle'"):  # a body the world lacks: before any work
        rp.reproduce(out, ["car"], runs=1, scale="smoke", figures=False, embodiment=EmbodimentConfig(body=(("axle", 4.0),)))


def test_finished_runs_made_by_other_code_are_refused_not_mixed_in(smoke, tmp_path):
    """The same command after an upgrade or an edit of robotom: its finished runs are not this
    code's results (each report.json records the code's digest), so they are not mixed into the
    new table; a report from before reports carried a digest is refused too."""
    import shutil

    from robotom.provenance import code_digest

    out, _ = smoke
    report = out / "runs/car/run_01/report.json"
    assert json.loads(report.read_text())["code"] == code_digest()
    for code in ("0" * 32, None):
        d = tmp_path / f"d{code is None}"
        shutil.copytree(out, d)
        mine = d / "runs/car/run_01/report.json"
        data = json.loads(mine.read_text())
        if code is None:
            del data["code"]
        else:
            data["code"] = code
        mine.write_text(json.dumps(data))
        before = (d / "table3.json").read_bytes()
        with pytest.raises(RobotomError, match=r"runs/car/run_01 was made by other robotom code \(an upgrade or an edit") as exc:
            rp.reproduce(d, ["car", "epuck"], runs=2, scale="smoke", figures=False)
        assert str(exc.value).endswith(f"use another --out, or delete {d} to redo")  # DIR named once
        assert (d / "table3.json").read_bytes() == before
        assert not any(p.name.endswith("robotom-partial") for p in tmp_path.iterdir())  # no work begun
    rp.reproduce(out, ["car", "epuck"], runs=2, scale="smoke", figures=False)  # the same code: resumed as it was


def test_a_run_killed_part_way_resumes_to_the_same_result(tmp_path):
    cmd = [sys.executable, "-m", "robotom.cli", "reproduce", "--scale", "quick", "--strategy", "paper", "--runs", "1",
           "--envs", "car", "--workers", "1"]
    # The work goes on beside DIR; DIR appears only when complete.
    ckpt = tmp_path / ".killed.robotom-partial/checkpoints/car/run_00/eea.ckpt.npz"
    kill_when(cmd + ["--out", str(tmp_path / "killed")], ckpt)
    assert not (tmp_path / "killed").exists()
    assert not (tmp_path / ".killed.robotom-partial/runs/car/run_00/report.json").exists()
    subprocess.run(cmd + ["--out", str(tmp_path / "killed")], check=True, capture_output=True)
    assert not ckpt.exists() and not (tmp_path / ".killed.robotom-partial").exists()  # cleaned up once finished
    assert not (tmp_path / "killed" / "checkpoints").exists()
    subprocess.run(cmd + ["--out", str(tmp_path / "whole")], check=True, capture_output=True)
    for f in ("runs/car/run_00/report.json", "runs/car/run_00/data.npz", "table3.json"):
        assert (tmp_path / "killed" / f).read_bytes() == (tmp_path / "whole" / f).read_bytes(), f


@pytest.fixture(scope="module")
def ray_instance():
    os.environ.setdefault("RAY_AUTH_MODE", "disabled")  # before Ray is imported (see tests/conftest.py)
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=100 * 1024 * 1024)
    yield ray
    ray.shutdown()


def test_ray_executor_matches_the_local_one(smoke, tmp_path, ray_instance):
    out, _ = smoke
    rp.reproduce(tmp_path, ["car", "epuck"], runs=2, scale="smoke", workers=2, executor="ray", figures=False)
    for f in FILES:
        assert (tmp_path / f).read_bytes() == (out / f).read_bytes(), f


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--envs", "car,venus"], "unknown world 'venus'"),
        (["--runs", "0"], "--runs"),
        (["--address", "1.2.3.4:6379"], "--address needs --executor ray"),
        (["--executor", "dask"], "--executor"),
        (["--envs", "car,epuck", "--actor-body", "axle=4"], "car has no body parameter 'axle'"),
        (["--actuator-noise", "nan"], "--actuator-noise"),
    ],
)
def test_reproduce_bad_options(args, fragment, tmp_path):
    r = CliRunner().invoke(main, ["reproduce", "--out", str(tmp_path / "o"), "--scale", "smoke", *args])
    assert r.exit_code == 2 and fragment in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def _session_processes(sid):
    """Pids of live processes in session ``sid`` (Linux /proc)."""
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[3]) == sid:  # state, ppid, pgrp, session
            pids.append(int(d))
    return pids


def _wait_for_handlers(pid, timeout=20.0):
    """Until process ``pid`` catches SIGTERM: robotom's entry point has started (Python itself is up).

    A signal that comes before that finds Python, not robotom (the README
    says so); from then on every moment must end cleanly.
    """
    bit = 1 << (signal.SIGTERM - 1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/status") as f:
                caught = next(int(line.split()[1], 16) for line in f if line.startswith("SigCgt:"))
        except (OSError, StopIteration):
            return
        if caught & bit:
            return
        time.sleep(0.002)


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc to find orphans")
@pytest.mark.parametrize("how, status, word", [("ctrl-c", 130, "interrupted"), ("sigterm", 143, "terminated")])
# From robotom's start: 0-0.3 s importing and parsing, about 0.3-1 s workers
# starting (imports, Numba compiling), then runs under way. Each of these
# moments once went wrong (a lost Ctrl-C, a traceback, death by SIGINT,
# SIGSEGV at exit).
@pytest.mark.parametrize("delay", [0.0, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.3, 2.5])
def test_interrupting_reproduce_ends_every_worker_cleanly_and_a_rerun_resumes(tmp_path, how, status, word, delay):
    cmd = [sys.executable, "-m", "robotom", "reproduce", "--scale", "smoke", "--runs", "2", "--envs", "car,epuck",
           "--workers", "2", "--out", str(tmp_path / "out")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for_handlers(proc.pid)
    time.sleep(delay)
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the whole process group
    else:
        proc.send_signal(signal.SIGTERM)  # as a job scheduler does: the main process only
    out, err = proc.communicate(timeout=60)
    deadline = time.monotonic() + 10
    while _session_processes(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _session_processes(proc.pid) == [], "workers left running"
    assert proc.returncode == status, err  # a smoke reproduction takes far longer: the stop was not lost
    assert "Traceback" not in err and err.strip().splitlines()[-1] == f"robotom: {word}", err
    assert not (tmp_path / "out").exists()  # the old (no) result stays
    if delay < 2.5:
        return
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / "table3.json").is_file()


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc to find orphans")
@pytest.mark.parametrize("how, status, word", [("ctrl-c", 130, "interrupted"), ("sigterm", 143, "terminated")])
def test_interrupting_reproduce_on_ray_ends_it_cleanly(tmp_path, how, status, word):
    pytest.importorskip("ray")
    cmd = [sys.executable, "-m", "robotom", "reproduce", "--scale", "smoke", "--runs", "12", "--envs", "car,epuck",
           "--workers", "2", "--executor", "ray", "--out", str(tmp_path / "out")]
    env = dict(os.environ, RAY_AUTH_MODE="disabled")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, env=env)
    first = tmp_path / ".out.robotom-partial" / "runs"
    deadline = time.monotonic() + 120
    while not any(first.glob("*/run_*/report.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)  # until Ray is up and runs are finishing
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    deadline = time.monotonic() + 20
    while _session_processes(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _session_processes(proc.pid) == [], "Ray processes left running"
    assert proc.returncode == status, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == f"robotom: {word}", err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc to find orphans")
def test_ctrl_c_at_any_moment_of_starting_ends_cleanly(tmp_path):
    # The start (imports, option parsing, workers spawning and compiling) is
    # where a Ctrl-C can land inside an import, inside exec() or while the
    # workers start; 48 moments across it, each must end with the one line,
    # status 130 and no process left.
    cmd = [sys.executable, "-m", "robotom", "reproduce", "--scale", "smoke", "--runs", "2", "--envs", "car,epuck",
           "--workers", "2", "--out", str(tmp_path / "out")]
    bad = []
    for i in range(48):
        delay = 1.2 * i / 47
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        _wait_for_handlers(proc.pid)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        deadline = time.monotonic() + 10
        while _session_processes(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        lines = err.strip().splitlines()
        if (proc.returncode != 130 or "Traceback" in err or not lines or lines[-1] != "robotom: interrupted"
                or _session_processes(proc.pid)):
            bad.append(f"{delay:.3f} s: status {proc.returncode}, {err[-300:]!r}")
    assert not (tmp_path / "out").exists()
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("address", ["garbage", "ray://localhost:1"])
def test_a_ray_address_ray_cannot_use_is_one_line_and_leaves_nothing(tmp_path, address):
    pytest.importorskip("ray")
    r = subprocess.run([sys.executable, "-m", "robotom", "reproduce", "--out", str(tmp_path / "o"), "--scale", "smoke",
                        "--runs", "1", "--envs", "car", "--executor", "ray", "--address", address],
                       capture_output=True, text=True, env=dict(os.environ, RAY_AUTH_MODE="disabled"), timeout=300)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and f"--address {address}: Ray cannot connect there" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert os.listdir(tmp_path) == []  # neither the result nor an empty work folder beside it


def test_a_noisy_reproduction_records_the_noise_its_observer_assumed_and_resumes(tmp_path):
    # The observer assumes the tracking noise the runs simulate (oe-pf's particles use it): the
    # reports say so, and the same command finds its finished runs its own, not another's.
    from robotom.observation import ObservationConfig

    seen = ObservationConfig(position_noise=0.5, positions_only=True)
    out = tmp_path / "noisy"
    rp.reproduce(out, ["car"], runs=1, scale="smoke", figures=False, observation=seen)
    report = json.loads((out / "runs/car/run_00/report.json").read_text())
    assert report["config"]["observer"]["track_noise"] == 0.5
    assert report["config"]["observer"]["strategy"] == "oe-pf"
    before = (out / "table3.json").read_bytes()
    rp.reproduce(out, ["car"], runs=1, scale="smoke", figures=False, observation=seen)
    assert (out / "table3.json").read_bytes() == before
