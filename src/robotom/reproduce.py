"""Reproduce the paper: Table 3, its figures, and EEA against random placement.

For every world and run: actor learning, EEA observer learning,
exploitation (Section 3-4), and, against the same actor with the same
observer seed and held-out lights, the observer again with random light
placement (the passive baseline). Each run's seed is a child of one root
seed, ``SeedSequence(root, spawn_key=(world id, run))``, so a run's result
does not depend on the order, the number of workers or the executor.

Output under ``DIR``:

* ``runs/ENV/run_RR/``: one finished run folder in the format of
  :mod:`robotom.runfolder` (``report.json``, ``data.npz``, ``actor.json``,
  ``models/``); it appears complete or not at all, and a finished run is
  skipped when ``reproduce`` is pointed at the same ``DIR`` again;
* ``table3.md``, ``table3.csv``, ``table3.json``: Table 3, ours beside the
  paper's;
* ``active_vs_passive.json`` and ``.md``: held-out error against the number
  of trajectories, and how many trajectories each placement needs to reach
  the same error;
* ``figures/*.png``: the counterparts of Figures 7, 8, 9, 11, 12 and the
  EEA-versus-random curves (:mod:`robotom.figures`).

``DIR`` is a transaction (:mod:`robotom.outdir`): until everything is done
it keeps its previous complete result (or does not exist), and the work
goes on in ``.DIR.partial`` beside it: the finished runs, and the EEA
checkpoints of the runs under way (``checkpoints/ENV/run_RR/``, written
after every cycle), so that a killed ``reproduce`` resumes where it was.
At the end the complete result is swapped into ``DIR`` in one step. A
second ``reproduce`` on the same ``DIR`` is refused while one is running;
Ctrl-C and SIGTERM end the workers too.
"""

from __future__ import annotations

import json
import math
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import runfolder
from .config import configure, scale_config
from .errors import RobotomError
from .exploitation import STRATEGIES as STRATEGY_KEYS  # the exploitation strategies' keys
from .io import atomic_write_json, atomic_write_text, to_json
from .progress import Progress

#: Table 3 of the paper: mean exploitation error +- standard error, 5 runs.
PAPER_TABLE3: dict[str, dict[str, Any]] = {
    "car": {"label": "PhysX", "straight_line": [5.93, 0.54], "tom_single": [3.87, 0.69], "tom_ensemble": [1.10, 0.28]},
    "car-trap": {"label": "PhysX with Trap Sensors", "straight_line": [18.21, 2.60], "tom_single": [18.29, 2.72], "tom_ensemble": [11.97, 2.24]},
    "epuck": {"label": "EnKi", "straight_line": [10.75, 1.26], "tom_single": [0.89, 0.30], "tom_ensemble": [29.08, 5.75]},
}



@dataclass(frozen=True)
class Task:
    """One run of one world; everything a worker needs, picklable."""

    out: str
    env: str
    run: int
    root_seed: int
    scale: str
    strategy: str | None = None
    metric: str | None = None

    @property
    def run_dir(self) -> Path:
        return Path(self.out) / "runs" / self.env / f"run_{self.run:02d}"

    @property
    def checkpoint_dir(self) -> Path:
        """Where the run's EEA checkpoints live while it is going (removed when it is finished)."""
        return Path(self.out) / "checkpoints" / self.env / f"run_{self.run:02d}"

    def seed(self) -> np.random.SeedSequence:
        return np.random.SeedSequence(self.root_seed, spawn_key=(zlib.crc32(self.env.encode()), self.run))


def _config(task: Task):
    return configure(scale_config(task.scale, task.env), task.strategy, metric=task.metric)


def check_finished(task: Task, where: str | Path | None = None) -> None:
    """Refuse a finished run in ``DIR`` that another configuration or seed made.

    Resuming skips finished runs, so a run left by ``reproduce`` with
    another ``--scale``, ``--strategy``, ``--metric`` or ``--seed`` would be
    mixed into this table unnoticed.
    """
    report_path = task.run_dir / "report.json"
    if not report_path.exists():
        return
    try:
        report = json.loads(report_path.read_text())
    except (OSError, ValueError) as exc:
        raise RobotomError(f"{report_path} is unreadable ({exc}); delete it to redo that run") from None
    want = json.loads(to_json(_config(task).to_dict()))
    seed = {"entropy": task.root_seed, "spawn_key": list(task.seed().spawn_key)}
    if report.get("config") != want or report.get("seed") != seed:
        name = f"runs/{task.env}/{task.run_dir.name}"
        place = f"{where}/{name}" if where is not None else str(task.run_dir)
        raise RobotomError(
            f"{place} was made with another scale, strategy, metric or seed; "
            f"use another --out, or delete {where if where is not None else 'it'} to redo"
            + (f" (and {Path(task.out)})" if where is not None else "")
        )


def run_task(task: Task) -> dict[str, Any]:
    """Do one run (or load it, if finished); returns its report.

    The run folder appears complete or not at all: it is written into a
    staging folder beside it and renamed into place. While the run is
    going its EEA checkpoints (``eea.ckpt.npz``, ``random.ckpt.npz``) are
    under ``checkpoints/`` so that a killed run resumes from its last cycle.
    """
    import shutil
    import tempfile

    from . import pipeline
    from .worlds import make_world

    report_path = task.run_dir / "report.json"
    if report_path.exists():
        return json.loads(report_path.read_text())
    world = make_world(task.env)
    config = _config(task)
    task.checkpoint_dir.mkdir(parents=True, exist_ok=True)
    eea_ckpt, random_ckpt = task.checkpoint_dir / "eea.ckpt.npz", task.checkpoint_dir / "random.ckpt.npz"
    outcome = pipeline.run(world, task.seed(), config, checkpoint=eea_ckpt)
    passive_config = configure(config, exploration="random")
    passive = pipeline.observe(world, outcome.actor, task.seed(), passive_config, checkpoint=random_ckpt)
    report = dict(outcome.report)
    report["run"] = task.run
    report["random"] = {"history": passive.report["history"], "heldout": passive.report["heldout"]}
    data = runfolder.run_data_arrays(outcome.actor, outcome.eea, outcome.exploitation, passive.eea)
    parent = task.run_dir.parent
    parent.mkdir(parents=True, exist_ok=True)
    prefix = f".{task.run_dir.name}.staging-"
    for stale in parent.glob(prefix + "*"):  # left by a run killed while saving
        shutil.rmtree(stale, ignore_errors=True)
    staging = Path(tempfile.mkdtemp(dir=parent, prefix=prefix))
    try:
        os.chmod(staging, 0o755)
        runfolder.write_run(staging, report, outcome.eea.controllers(world.name), outcome.actor, data)
        if task.run_dir.exists():  # an unfinished folder (no report): a user's partial deletion
            shutil.rmtree(task.run_dir)
        os.rename(staging, task.run_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    shutil.rmtree(task.checkpoint_dir, ignore_errors=True)
    return json.loads(report_path.read_text())


# -- executors -------------------------------------------------------------
def _init_worker() -> None:
    """Set up a worker process: one Numba thread, and no life of its own.

    Ctrl-C reaches every process of the terminal's group: the workers
    ignore it and the main process ends them (no tracebacks from workers).
    On Linux a worker also dies with its parent, whatever killed the parent.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    import numba

    numba.set_num_threads(1)  # one process per core


def _die_with_parent() -> None:
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:  # the parent died before prctl took effect
            os._exit(1)
    except (OSError, AttributeError):  # not Linux: Ctrl-C and SIGTERM still end the workers
        pass


class _IgnoreInterrupts:
    """Ctrl-C ignored while worker processes start, so that they start ignoring it.

    Ignored signals stay ignored across ``exec``: a worker being spawned
    when Ctrl-C comes does not print a traceback of its own.
    """

    def __enter__(self) -> None:
        import signal
        import threading

        self.old = None
        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGINT, signal.SIG_IGN)

    def __exit__(self, *exc: Any) -> None:
        import signal

        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)


def _expected_cost(task: Task) -> float:
    """The run's work as its strategy estimates it (model-steps), to schedule the longest first."""
    from .controller import layer_sizes, n_params
    from .worlds import make_world

    obs = _config(task).observer
    world = make_world(task.env)
    n_w = n_params(layer_sizes(world.n_inputs, obs.hidden, world.n_outputs))
    return obs.search.cost(obs, world, n_w)


def execute_local(tasks: Sequence[Task], workers: int, progress: Progress | None) -> list[dict[str, Any]]:
    """Run tasks in a local process pool (in this process when ``workers`` is 1)."""
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    if progress is not None:
        progress("runs", 0, len(tasks))
    if workers <= 1:
        for i, t in enumerate(tasks):
            results[i] = run_task(t)
            if progress is not None:
                progress("runs", i + 1, len(tasks))
        return results  # type: ignore[return-value]
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    # The longest runs first, so that no worker is left alone with one at the end.
    order = sorted(range(len(tasks)), key=lambda i: -_expected_cost(tasks[i]))
    pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx, initializer=_init_worker)
    try:
        with _IgnoreInterrupts():
            futures = {pool.submit(run_task, tasks[i]): i for i in order}
        for done, fut in enumerate(cf.as_completed(futures), start=1):
            results[futures[fut]] = fut.result()
            if progress is not None:
                progress("runs", done, len(tasks))
    except BaseException:
        # Interrupted, terminated or failed: end every worker now, not after its run.
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.kill()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return results  # type: ignore[return-value]


def execute_ray(tasks: Sequence[Task], workers: int, address: str | None, progress: Progress | None) -> list[dict[str, Any]]:
    """Run tasks as Ray tasks, on a new local instance or the cluster at ``address``."""
    try:
        import ray
    except ImportError:
        raise RobotomError("--executor ray needs Ray: pip install 'robotom[ray]'") from None
    import signal
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    own_sigterm = signal.getsignal(signal.SIGTERM) if main_thread else None
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            import os

            os.environ.setdefault("RAY_AUTH_MODE", "disabled")  # no token written under the home folder
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                object_store_memory=200 * 1024 * 1024,  # not 30 % of memory
            )
        started = True
        if main_thread and own_sigterm is not None:
            signal.signal(signal.SIGTERM, own_sigterm)  # ray.init replaces it: SIGTERM stays a clean stop
    try:
        remote = ray.remote(num_cpus=1)(_ray_task)
        order = sorted(range(len(tasks)), key=lambda i: -_expected_cost(tasks[i]))
        refs = [None] * len(tasks)
        for i in order:
            refs[i] = remote.remote(tasks[i])
        index = {r: i for i, r in enumerate(refs)}
        results: list[dict[str, Any] | None] = [None] * len(tasks)
        pending = list(refs)
        if progress is not None:
            progress("runs", 0, len(tasks))
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                results[index[ready[0]]] = ray.get(ready[0])
                if progress is not None:
                    progress("runs", len(tasks) - len(pending), len(tasks))
        except BaseException:
            for ref in pending:  # on a cluster that outlives us: stop our tasks there too
                try:
                    ray.cancel(ref, force=True)
                except Exception:
                    pass
            raise
        return results  # type: ignore[return-value]
    finally:
        if started:
            ray.shutdown()


def _ray_task(task: Task) -> dict[str, Any]:
    _init_worker()
    return run_task(task)


# -- tables ----------------------------------------------------------------
def _mean_se(values: Sequence[float]) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else float("nan")
    return float(v.mean()), se


def table3(reports: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Mean and standard error over runs, beside the paper's cells and ratios."""
    out: dict[str, Any] = {}
    for env, runs in reports.items():
        row: dict[str, Any] = {}
        for k in STRATEGY_KEYS:
            per_run = [r["errors"][k]["mean"] for r in runs]
            m, se = _mean_se(per_run)
            row[k] = {"mean": m, "se": None if math.isnan(se) else se, "runs": per_run}
        sle = row["straight_line"]["mean"]
        row["ratio"] = {k: row[k]["mean"] / sle for k in ("tom_single", "tom_ensemble")}
        paper = PAPER_TABLE3.get(env)
        if paper is not None:
            row["paper"] = {k: {"mean": paper[k][0], "se": paper[k][1]} for k in STRATEGY_KEYS}
            row["paper"]["label"] = paper["label"]
            row["paper"]["ratio"] = {k: paper[k][0] / paper["straight_line"][0] for k in ("tom_single", "tom_ensemble")}
        out[env] = row
    return out


def _cell(c: dict[str, Any]) -> str:
    return f"{c['mean']:.2f} ± {c['se']:.2f}" if c.get("se") is not None else f"{c['mean']:.2f}"


def table3_markdown(t: dict[str, Any]) -> str:
    lines = [
        "| world (paper's) | runs | straight line | ToM single | ToM ensemble | single/SLE | ensemble/SLE | paper: straight line | paper: single | paper: ensemble | paper: single/SLE | paper: ensemble/SLE |",
        "|" + "---|" * 12,
    ]
    for env, row in t.items():
        p = row.get("paper")
        ours = " | ".join(_cell(row[k]) for k in STRATEGY_KEYS)
        ratios = f"{row['ratio']['tom_single']:.2f} | {row['ratio']['tom_ensemble']:.2f}"
        if p:
            theirs = " | ".join(_cell(p[k]) for k in STRATEGY_KEYS)
            pr = f"{p['ratio']['tom_single']:.3g} | {p['ratio']['tom_ensemble']:.2g}"
            label = f"{env} ({p['label']})"
        else:
            theirs, pr, label = "- | - | -", "- | -", env
        lines.append(f"| {label} | {len(row['straight_line']['runs'])} | {ours} | {ratios} | {theirs} | {pr} |")
    lines.append("")
    lines.append("Mean closest approach of the actor to the trap over 100 trap angles (cm), mean ± standard error over runs.")
    return "\n".join(lines)


def table3_csv(t: dict[str, Any]) -> str:
    rows = ["world,source,strategy,mean,se,ratio_to_straight_line,runs"]
    for env, row in t.items():
        for k in STRATEGY_KEYS:
            ratio = 1.0 if k == "straight_line" else row["ratio"][k]
            se = "" if row[k]["se"] is None else f"{row[k]['se']:.6g}"
            runs = ";".join(f"{v:.6g}" for v in row[k]["runs"])
            rows.append(f"{env},robotom,{k},{row[k]['mean']:.6g},{se},{ratio:.6g},{runs}")
            if "paper" in row:
                p = row["paper"]
                pr = 1.0 if k == "straight_line" else p["ratio"][k]
                rows.append(f"{env},paper,{k},{p[k]['mean']:.6g},{p[k]['se']:.6g},{pr:.6g},")
    return "\n".join(rows) + "\n"


def active_vs_passive(reports: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Held-out error of the best model against bank size, EEA vs random.

    ``target`` is the worse of the two final mean errors; ``needed`` is, for
    each placement, the smallest bank whose mean error reaches it.
    """
    out: dict[str, Any] = {}
    for env, runs in reports.items():
        curves = {}
        for name, get in (("eea", lambda r: r["history"]), ("random", lambda r: r["random"]["history"])):
            per_run = np.array([[h["heldout_best"] for h in get(r)] for r in runs])
            curves[name] = {
                "trajectories": [h["trajectories"] for h in get(runs[0])],
                "mean": per_run.mean(axis=0).tolist(),
                "min": per_run.min(axis=0).tolist(),
                "max": per_run.max(axis=0).tolist(),
            }
        target = max(curves["eea"]["mean"][-1], curves["random"]["mean"][-1])
        needed = {}
        for name, c in curves.items():
            hit = [n for n, m in zip(c["trajectories"], c["mean"]) if m <= target + 1e-12]
            needed[name] = hit[0] if hit else None
        out[env] = {"curves": curves, "target_cm": target, "needed": needed}
    return out


def active_vs_passive_markdown(a: dict[str, Any]) -> str:
    lines = ["| world | final held-out error, EEA (cm) | random (cm) | trajectories to reach the worse of the two: EEA | random |", "|---|---|---|---|---|"]
    for env, row in a.items():
        c = row["curves"]
        lines.append(
            f"| {env} | {c['eea']['mean'][-1]:.2f} | {c['random']['mean'][-1]:.2f} | {row['needed']['eea']} | {row['needed']['random']} |"
        )
    return "\n".join(lines)


# -- the command -----------------------------------------------------------
def _remove_empty(folder: Path) -> None:
    """Remove ``folder`` if it holds nothing but empty folders (every run finished)."""
    if not folder.is_dir():
        return
    for d, _, files in os.walk(folder):
        if files:
            return
    import shutil

    shutil.rmtree(folder, ignore_errors=True)


def reproduce(
    out: str | Path,
    envs: Sequence[str],
    runs: int = 5,
    scale: str = "quick",
    seed: int = 0,
    workers: int = 1,
    executor: str = "local",
    address: str | None = None,
    strategy: str | None = None,
    metric: str | None = None,
    progress: Progress | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Every run, then Table 3, the active-vs-passive table and the figures."""
    from .worlds import make_world

    for env in envs:
        make_world(env)  # unknown names fail before any work
    if runs < 1:
        raise RobotomError("--runs must be at least 1")
    from .outdir import Output

    if executor not in ("local", "ray"):
        raise RobotomError(f"unknown executor {executor!r} (known: local, ray)")
    with Output(out) as place:
        work = place.work_folder()  # finished runs and checkpoints: survives a kill, so a rerun resumes
        tasks = [Task(str(work), env, r, seed, scale, strategy, metric) for env in envs for r in range(runs)]
        _config(tasks[0])  # a bad strategy or metric fails before any work
        for t in tasks:  # and so does a DIR that holds another configuration's runs
            check_finished(t, place.path)
        if executor == "ray":
            results = execute_ray(tasks, workers, address, progress)
        else:
            results = execute_local(tasks, workers, progress)
        reports: dict[str, list[dict[str, Any]]] = {env: [] for env in envs}
        for t, r in zip(tasks, results):
            reports[t.env].append(r)
        t3 = table3(reports)
        atomic_write_json(work / "table3.json", t3)
        atomic_write_text(work / "table3.md", table3_markdown(t3) + "\n")
        atomic_write_text(work / "table3.csv", table3_csv(t3))
        avp = active_vs_passive(reports)
        atomic_write_json(work / "active_vs_passive.json", avp)
        atomic_write_text(work / "active_vs_passive.md", active_vs_passive_markdown(avp) + "\n")
        paths: list[str] = []
        if figures:
            from .figures import make_figures

            data = {env: [runfolder.load_run(t.run_dir) for t in tasks if t.env == env] for env in envs}
            made = make_figures(data, work / "figures")
            paths = [str(place.path / "figures" / p.name) for p in made]
        _remove_empty(work / "checkpoints")
        place.commit(work)
    return {"table3": t3, "active_vs_passive": avp, "figures": paths}
