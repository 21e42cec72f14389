"""Output folders are transactions: the old complete result or the new complete one, never a mix."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from robotom.cli import main
from robotom.errors import RobotomError
from robotom import __version__
from robotom.outdir import Output


def snapshot(folder):
    """Every file under ``folder`` (relative path -> bytes)."""
    folder = Path(folder)
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_committed_result_replaces_the_old_one_whole(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("old")
    with Output(out) as o:
        s = o.stage()
        (s / "new.txt").write_text("new")
        assert snapshot(out) == {"report.json": b"old"}  # nothing is in place before the commit
        o.commit(s)
    assert snapshot(out) == {"new.txt": b"new", ".robotom-result": b'{"result": "run", "version": "%s"}\n' % __version__.encode()}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging, no lock file left


def test_a_failure_before_the_commit_leaves_the_old_result_and_no_staging(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("{}")
    with pytest.raises(RobotomError, match="No space left on device.*left as it was"):
        with Output(out) as o:
            s = o.stage()
            (s / "actor.json").write_text("half")
            raise OSError(28, "No space left on device")
    assert snapshot(out) == {"report.json": b"{}"}
    assert [p.name for p in tmp_path.iterdir() if "staging" in p.name] == []


def test_a_folder_of_other_files_is_refused_not_emptied(tmp_path, monkeypatch):
    docs = tmp_path / "documents"
    docs.mkdir()
    (docs / "thesis.tex").write_text("precious")
    with pytest.raises(RobotomError, match="not a robotom result"):
        with Output(docs):
            pass
    r = CliRunner().invoke(main, ["run", "--env", "car", "--scale", "smoke", "--out", str(docs)])
    assert r.exit_code == 2 and "not a robotom result" in r.stderr
    assert snapshot(docs) == {"thesis.tex": b"precious"}
    monkeypatch.chdir(docs)
    for here in (".", str(tmp_path)):
        with pytest.raises(RobotomError, match="current folder"):
            with Output(here):
                pass
    # An empty folder, or one holding an earlier result, is fine.
    (tmp_path / "empty").mkdir()
    with Output(tmp_path / "empty"):
        pass


@pytest.mark.parametrize(
    "files, kind, fragment",
    [
        ({"report.json": "{}", "thesis.tex": "x"}, "run", "robotom did not write there (thesis.tex)"),
        ({"report.json": "{}", "notes.txt": "x"}, "run", "(notes.txt)"),
        ({"table3.json": "{}", "runs/car/run_00/report.json": "{}"}, "run", "holds a reproduce result, not a run one"),
        ({"report.json": "{}"}, "study", "holds a run result, not a study one"),
        ({".robotom-result": '{"result": "study"}', "study.json": "{}"}, "reproduce", "holds a study result"),
    ],
)
def test_a_result_of_another_kind_or_with_other_files_is_refused(tmp_path, files, kind, fragment):
    out = tmp_path / "out"
    for name, text in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    before = snapshot(out)
    with pytest.raises(RobotomError, match=re.escape(fragment)):
        with Output(out, kind):
            pass
    assert snapshot(out) == before


def test_a_refused_or_failed_command_leaves_nothing_behind(tmp_path):
    deep = tmp_path / "new" / "a" / "b" / "c"
    r = CliRunner().invoke(main, ["observe", "--env", "car", "--actor", "helper_actors:raises", "--scale", "smoke",
                                  "--out", str(deep)])
    assert r.exit_code == 2
    assert list(tmp_path.iterdir()) == []  # not the folders above it, not a lock file
    bad = tmp_path / "odd\nname"
    bad.write_text("a file")
    r = CliRunner().invoke(main, ["run", "--env", "car", "--scale", "smoke", "--out", str(bad / "sub")])
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1 and "odd\\nname" in r.stderr


def test_a_link_to_a_folder_writes_the_folder(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with Output(tmp_path / "link") as o:
        s = o.stage()
        (s / "report.json").write_text("{}")
        o.commit(s)
    assert (tmp_path / "link").is_symlink() and (tmp_path / "real" / "report.json").is_file()


def test_a_second_writer_is_refused(tmp_path):
    with Output(tmp_path / "out"):
        with pytest.raises(RobotomError, match="being written by another robotom process"):
            with Output(tmp_path / "out"):
                pass
    with Output(tmp_path / "out"):  # released: free again
        pass


def test_a_swap_killed_half_way_is_repaired(tmp_path):
    # Killed between "old aside" and "new in place" (systems without an atomic exchange).
    (tmp_path / ".out.robotom-old").mkdir()
    (tmp_path / ".out.robotom-old" / "report.json").write_text("old")
    (tmp_path / ".out.robotom-staging-abc").mkdir()  # a staging folder a killed process left
    (tmp_path / ".out.old").mkdir()  # a user's folder that only looks like robotom's
    with Output(tmp_path / "out"):
        pass
    assert snapshot(tmp_path / "out") == {"report.json": b"old"}
    assert not (tmp_path / ".out.robotom-staging-abc").exists() and not (tmp_path / ".out.robotom-old").exists()
    assert (tmp_path / ".out.old").is_dir()


def test_a_temporary_file_left_by_a_killed_reproduce_is_not_part_of_the_result(tmp_path):
    # A kill between an atomic write's temporary file and its rename leaves the
    # temporary in reproduce's work folder, which survives kills; the next run
    # must not carry it into the result.
    from robotom.io import atomic_write_text

    out = tmp_path / "out"
    with Output(out, "reproduce") as place:
        work = place.work_folder()
        atomic_write_text(work / "figures" / "fig.png", "done")
        stray = work / "figures" / ".fig11_exploitation.png.2xkuj5t4.tmp"
        stray.write_bytes(b"")
        keep = work / "figures" / "notes.tmp"  # not an atomic write's temporary: kept
        keep.write_text("x")
    with Output(out, "reproduce") as place:
        work = place.work_folder()
        assert not stray.exists() and keep.exists() and (work / "figures" / "fig.png").read_text() == "done"
        place.commit(work)
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["fig.png", "notes.tmp"]


def test_glob_characters_in_the_name_touch_no_other_folder(tmp_path):
    (tmp_path / ".victim.robotom-staging-abc").mkdir()  # another command's staging folder
    with Output(tmp_path / "*"):
        pass
    assert (tmp_path / ".victim.robotom-staging-abc").is_dir()


@pytest.mark.parametrize(
    "out, fragment",
    [
        ("", "--out is empty"),
        ("/dev/null", "exists and is not a folder"),
        ("/proc/robotom-out", "cannot write in /proc"),
        ("{file}/sub", "is not a folder"),
        ("{file}", "exists and is not a folder"),
    ],
)
def test_a_bad_output_place_is_refused_before_any_work(tmp_path, out, fragment):
    f = tmp_path / "a-file"
    f.write_text("x")
    out = out.format(file=f)
    for args in (
        ["run", "--env", "car", "--scale", "smoke"],
        ["observe", "--env", "car", "--actor", "helper_actors:seeker", "--scale", "smoke"],
        ["study", "--env", "car", "--seeds", "1", "--scale", "smoke"],
        ["reproduce", "--envs", "car", "--runs", "1", "--scale", "smoke"],
    ):
        t0 = time.monotonic()
        r = CliRunner().invoke(main, [*args, "--out", out])
        assert r.exit_code == 2, (args, r.output)
        assert fragment in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert time.monotonic() - t0 < 2.0  # before any work
    assert f.read_text() == "x"


def test_a_write_that_fails_part_way_keeps_the_previous_result(tmp_path, monkeypatch):
    out = tmp_path / "out"
    args = ["observe", "--env", "car", "--actor", "helper_actors:seeker", "--scale", "smoke", "--out", str(out)]
    assert CliRunner().invoke(main, args).exit_code == 0
    before = snapshot(out)
    from robotom import controller

    calls = []

    def full_disk(self, path):
        calls.append(path)
        if len(calls) > 2:  # a few models written, then the disk is full
            raise OSError(28, "No space left on device", str(path))
        return real_save(self, path)

    real_save = controller.Controller.save
    monkeypatch.setattr(controller.Controller, "save", full_disk)
    r = CliRunner().invoke(main, [*args[:-2], "--seed", "5", "--out", str(out)])
    assert r.exit_code == 2 and "No space left on device" in r.stderr and "Traceback" not in r.stderr
    assert snapshot(out) == before


def _cli(*args):
    return [sys.executable, "-m", "robotom", *map(str, args)]


@pytest.mark.slow
@pytest.mark.parametrize("command", ["run", "observe", "reproduce"])
def test_killed_at_random_moments_out_is_untouched_or_complete(tmp_path, command):
    import shutil

    base = {
        "run": ["run", "--env", "car", "--scale", "smoke"],
        "observe": ["observe", "--env", "car", "--actor", "helper_actors:seeker", "--scale", "smoke"],
        "reproduce": ["reproduce", "--envs", "car", "--scale", "smoke", "--workers", "1", "--seed", "2"],
    }[command]
    # The old result, and the new one the killed commands are making.
    old_args, new_args = (["--runs", "1"], ["--runs", "2"]) if command == "reproduce" else (["--seed", "1"], ["--seed", "2"])
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parent) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    subprocess.run(_cli(*base, *old_args, "--out", out), check=True, capture_output=True, env=env)
    old = snapshot(out)
    shutil.copytree(out, tmp_path / "old")
    t0 = time.monotonic()
    subprocess.run(_cli(*base, *new_args, "--out", tmp_path / "whole"), check=True, capture_output=True, env=env)
    whole = time.monotonic() - t0
    new = snapshot(tmp_path / "whole")
    rng = np.random.default_rng(0)
    for delay in rng.uniform(0.0, 1.2 * whole, 6):
        proc = subprocess.Popen(_cli(*base, *new_args, "--out", out), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env, start_new_session=True)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGKILL)  # the command and any worker it started
        proc.wait()
        now = snapshot(out)
        if now == old:
            continue  # untouched
        assert now == new, f"killed after {delay:.2f} s: neither the old nor the new complete result"
        shutil.rmtree(out)  # complete: put the old result back for the next try
        shutil.copytree(tmp_path / "old", out)
    # Finally one that is not killed: it resumes what the killed ones did and ends with the uninterrupted result.
    subprocess.run(_cli(*base, *new_args, "--out", out), check=True, capture_output=True, env=env)
    assert snapshot(out) == new
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out.")] == []


def test_two_writers_on_one_out_the_second_is_refused(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parent) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    first = subprocess.Popen(_cli("observe", "--env", "car", "--actor", "helper_actors:seeker", "--scale", "quick",
                                  "--out", out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    try:
        import fcntl

        lock = tmp_path / ".out.robotom-lock"
        deadline = time.monotonic() + 60
        held = False
        while time.monotonic() < deadline and not held and first.poll() is None:
            if lock.exists():
                with open(lock) as f:
                    try:
                        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                        fcntl.flock(f, fcntl.LOCK_UN)
                    except OSError:
                        held = True
            time.sleep(0.02)
        assert held, "the first writer never took the lock"
        second = subprocess.run(_cli("observe", "--env", "car", "--actor", "helper_actors:seeker", "--scale", "smoke",
                                     "--out", out), capture_output=True, text=True, env=env)
        assert second.returncode == 2
        assert "being written by another robotom process" in second.stderr and "Traceback" not in second.stderr
    finally:
        first.kill()
        first.wait()


def test_a_work_folder_a_failed_command_made_and_left_empty_is_removed(tmp_path):
    with pytest.raises(RuntimeError):
        with Output(tmp_path / "out", "reproduce") as place:
            (place.work_folder() / "runs").mkdir()  # folders only: nothing finished
            raise RuntimeError("no cluster")
    assert os.listdir(tmp_path) == []


def test_a_work_folder_with_finished_work_survives_a_failed_command(tmp_path):
    with pytest.raises(RuntimeError):
        with Output(tmp_path / "out", "reproduce") as place:
            done = place.work_folder() / "runs" / "car" / "run_00"
            done.mkdir(parents=True)
            (done / "report.json").write_text("{}")
            raise RuntimeError("stopped")
    assert (tmp_path / ".out.robotom-partial" / "runs" / "car" / "run_00" / "report.json").exists()
