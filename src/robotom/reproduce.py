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
goes on in ``.DIR.robotom-partial`` beside it: the finished runs, and the EEA
checkpoints of the runs under way (``checkpoints/ENV/run_RR/``, written
after every cycle), so that a killed ``reproduce`` resumes where it was.
At the end the complete result is swapped into ``DIR`` in one step. A
second ``reproduce`` on the same ``DIR`` is refused while one is running;
Ctrl-C and SIGTERM end the workers too.
"""

from __future__ import annotations

import dataclasses
import json
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import runfolder
from .config import RunConfig, configure, scale_config, strategy_for
from .errors import RobotomError
from .executors import execute_local, execute_ray
from .io import atomic_write_json, atomic_write_text, to_json
from .embodiment import EmbodimentConfig
from .observation import ObservationConfig
from .progress import Progress
from .provenance import code_digest
from .worlds import make_world
from .tables import (  # noqa: F401  (re-exported: the tables are part of what reproduce makes)
    PAPER_TABLE3,
    active_vs_passive,
    active_vs_passive_markdown,
    table3,
    table3_csv,
    table3_markdown,
)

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
    observation: ObservationConfig = ObservationConfig()
    embodiment: EmbodimentConfig = EmbodimentConfig()

    @property
    def run_dir(self) -> Path:
        return Path(self.out) / "runs" / self.env / f"run_{self.run:02d}"

    @property
    def checkpoint_dir(self) -> Path:
        """Where the run's EEA checkpoints live while it is going (removed when it is finished)."""
        return Path(self.out) / "checkpoints" / self.env / f"run_{self.run:02d}"

    def seed(self) -> np.random.SeedSequence:
        return np.random.SeedSequence(self.root_seed, spawn_key=(zlib.crc32(self.env.encode()), self.run))


def _config(task: Task, world: Any = None):
    """The run's configuration; ``world`` is ``task.env``'s world where the caller has built it."""
    world = make_world(task.env) if world is None else world
    config = configure(scale_config(task.scale, task.env), strategy_for(task.strategy, task.observation, world),
                       metric=task.metric)
    from .pipeline import knowing_its_tracker

    # the tracking noise the observer assumes is part of what made the run (and of its report)
    return knowing_its_tracker(dataclasses.replace(config, observation=task.observation, embodiment=task.embodiment))


def check_finished(task: Task, where: str | Path | None = None) -> None:
    """Refuse a finished run in ``DIR`` that another configuration or seed, or other code, made.

    Resuming skips finished runs, so a run left by ``reproduce`` with
    another ``--scale``, ``--strategy``, ``--metric`` or ``--seed``, or by
    another version of robotom (its ``report.json``'s ``code``,
    :func:`robotom.provenance.code_digest`), would be mixed into this table
    unnoticed.
    """
    report_path = task.run_dir / "report.json"
    if not report_path.exists():
        return
    try:
        report = json.loads(report_path.read_text())
    except (OSError, ValueError) as exc:
        raise RobotomError(f"{report_path} is unreadable ({exc}); delete it to redo that run") from None
    want = json.loads(to_json(_config(task).to_dict()))
    try:  # a setting added since that run was made reads back as its default
        have = json.loads(to_json(RunConfig.from_dict(report.get("config")).to_dict()))
    except RobotomError:
        have = None
    seed = {"entropy": task.root_seed, "spawn_key": list(task.seed().spawn_key)}
    place = str(task.run_dir)  # in DIR, or in the work beside it
    also = f" and {Path(task.out)}" if where is not None and Path(task.out) != Path(where) else ""
    redo = f"use another --out, or delete {where if where is not None else 'it'}{also} to redo"
    if have == want and report.get("seed") == seed and report.get("code") != code_digest():
        # the same configuration and seed, other code: not the same result (a report made before
        # reports carried the digest has none, and was made by other code too)
        raise RobotomError(f"{place} was made by other robotom code (an upgrade or an edit since); {redo}")
    if have != want or report.get("seed") != seed:
        raise RobotomError(f"{place} was made with another scale, strategy, metric, observation, actor or seed; {redo}")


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

    report_path = task.run_dir / "report.json"
    if report_path.exists():
        return json.loads(report_path.read_text())
    world = make_world(task.env)
    config = _config(task, world)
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


def _expected_cost(task: Task) -> float:
    """The run's work as its strategy estimates it (model-steps), to schedule the longest first."""
    from .controller import layer_sizes, n_params
    from .worlds import make_world

    world = make_world(task.env)
    obs = _config(task, world).observer
    n_w = n_params(layer_sizes(world.n_inputs, obs.hidden, world.n_outputs))
    return obs.search.cost(obs, world, n_w)


# -- the command -----------------------------------------------------------
def _prune(work: Path, tasks: Sequence[Task]) -> None:
    """Remove from the work folder the runs an earlier, larger ``reproduce`` left that these tasks
    do not make, so that the result's runs are exactly its table's (``DIR`` keeps them until
    the commit: they are links)."""
    import shutil

    keep = {t.run_dir for t in tasks} | {t.checkpoint_dir for t in tasks}
    for top in ("runs", "checkpoints"):
        for env_dir in (work / top).glob("*") if (work / top).is_dir() else []:
            for run_dir in env_dir.glob("run_*"):
                if run_dir not in keep:
                    shutil.rmtree(run_dir, ignore_errors=True)
            if env_dir.is_dir() and not any(env_dir.iterdir()):
                env_dir.rmdir()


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
    observation: ObservationConfig | None = None,
    embodiment: EmbodimentConfig | None = None,
) -> dict[str, Any]:
    """Every run, then Table 3, the active-vs-passive table and the figures.

    ``observation`` is what the observer sees of the actor in every run
    (:mod:`robotom.observation`; default: every pose exactly, as the paper);
    ``embodiment`` how the actor differs from what the observer assumes
    (:mod:`robotom.embodiment`; default: not at all).
    """
    observation = observation if observation is not None else ObservationConfig()
    embodiment = embodiment if embodiment is not None else EmbodimentConfig()
    from .embodiment import actor_world
    from .worlds import make_world

    for env in envs:
        actor_world(make_world(env), embodiment)  # unknown names and bodies fail before any work
    if runs < 1:
        raise RobotomError("--runs must be at least 1")
    from .outdir import Output

    if executor not in ("local", "ray"):
        raise RobotomError(f"unknown executor {executor!r} (known: local, ray)")
    if len(set(envs)) != len(envs):
        raise RobotomError(f"--envs names a world twice ({', '.join(envs)}): each world's runs are counted once")
    with Output(out, "reproduce") as place:
        def tasks_in(folder: Path) -> list[Task]:
            return [Task(str(folder), env, r, seed, scale, strategy, metric, observation, embodiment)
                    for env in envs for r in range(runs)]

        _config(tasks_in(place.path)[0])  # a bad strategy or metric fails before any work
        for folder in (place.path, place.partial_path):  # and so do runs of another configuration
            for t in tasks_in(folder):
                check_finished(t, place.path)
        work = place.work_folder()  # finished runs and checkpoints: survives a kill, so a rerun resumes
        tasks = tasks_in(work)
        _prune(work, tasks)
        if executor == "ray":
            results = execute_ray(run_task, tasks, workers, address, progress, _expected_cost)
        else:
            from . import precompile
            from .strategies import get_strategy

            # on a fresh machine: the kernels compiled once, on two cores, before the workers load them
            precompile.ensure(get_strategy(_config(tasks[0]).observer.strategy).kernels)
            results = execute_local(run_task, tasks, workers, progress, _expected_cost)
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
