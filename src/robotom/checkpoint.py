"""EEA checkpoints: the whole loop state after every cycle, and resuming from it.

:class:`Checkpoint` is a :class:`robotom.eea.Hook`: after every cycle it
saves the bank, every island (through its strategy's ``to_arrays``), the
history and the generator, atomically, in the run folder's checkpoint
format (:func:`robotom.runfolder.save_checkpoint`); given a checkpoint at
start, the loop continues from it. A killed run, resumed, ends with the
same result as an uninterrupted one. The generator comes back as a new
object (the caller's is never overwritten), with its seed sequence's spawn
counter, so strategies that spawn child generators (``cmaes``) resume
exactly too. A checkpoint made with another world, actor or configuration is
refused with a one-line error.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from . import runfolder
from .eea import EEAState, Hook, Observer
from .errors import RobotomError
from .worlds.base import Scene

#: bit generators a checkpoint can restore
BIT_GENERATORS = ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937")


def generator_to_dict(rng: np.random.Generator) -> dict[str, Any]:
    """The generator's full state, its seed sequence included (JSON-serialisable)."""
    bg = rng.bit_generator
    ss = bg.seed_seq
    seq = None
    if isinstance(ss, np.random.SeedSequence):
        seq = {
            "entropy": ss.entropy,
            "spawn_key": [int(k) for k in ss.spawn_key],
            "pool_size": int(ss.pool_size),
            "n_children_spawned": int(ss.n_children_spawned),
        }
    return {"bit_generator": type(bg).__name__, "state": bg.state, "seed_seq": seq}


def generator_from_dict(d: dict[str, Any]) -> np.random.Generator:
    """A new generator in the state :func:`generator_to_dict` recorded."""
    name = d["bit_generator"]
    if name not in BIT_GENERATORS:
        raise ValueError(f"unknown bit generator {name!r}")
    seq = d.get("seed_seq")
    ss = None
    if seq is not None:
        ss = np.random.SeedSequence(
            seq["entropy"], spawn_key=tuple(seq["spawn_key"]), pool_size=seq["pool_size"],
            n_children_spawned=seq["n_children_spawned"],
        )
    bg = getattr(np.random, name)(ss)
    bg.state = d["state"]
    return np.random.Generator(bg)


def fingerprint(observer: Observer, context: dict[str, Any] | None = None) -> str:
    """What a checkpoint must have been made with: the world, the observer's configuration and
    ``context``, whatever else decides the trajectories (a run's whole configuration: what the
    observer sees, how and where the actor lives)."""
    return json.dumps(
        {"world": observer.world.describe(), "config": dataclasses.asdict(observer.config), "run": context},
        sort_keys=True, default=str,
    )


def save(path: str | Path, st: EEAState, observer: Observer, context: dict[str, Any] | None = None) -> None:
    """Write the EEA state atomically (``.npz``, no pickle)."""
    arrays: dict[str, np.ndarray] = {
        "cycle": np.asarray(st.cycle),
        "u": st.u,
        "lights": st.scene.lights,
        "traps": st.scene.traps,
        "starts": st.scene.starts,
        "traj": st.traj,
        "trace": np.asarray(st.trace, dtype=np.float64),
        "cycle_best": np.asarray(st.cycle_best, dtype=np.float64),
        "n_islands": np.asarray(len(st.islands)),
    }
    for i, s in enumerate(st.islands):
        arrays.update({f"island{i}_{k}": v for k, v in observer.strategy.to_arrays(s).items()})
    meta = {
        "history": st.history,
        "generator": generator_to_dict(st.rng),
        "strategy": observer.strategy.name,
        "fingerprint": fingerprint(observer, context),
    }
    runfolder.save_checkpoint(path, arrays, meta)


def load(path: str | Path, observer: Observer, context: dict[str, Any] | None = None) -> EEAState | None:
    """The state saved at ``path``, or None if there is none."""
    loaded = runfolder.load_checkpoint(path)
    if loaded is None:
        return None
    a, meta = loaded
    if meta.get("fingerprint") != fingerprint(observer, context):
        raise RobotomError(f"checkpoint {path} was made with another world, actor or configuration, or by other robotom code; delete it to start afresh")
    try:
        n = int(a["n_islands"])
        islands = []
        for i in range(n):
            prefix = f"island{i}_"
            islands.append(observer.strategy.from_arrays({k[len(prefix):]: v for k, v in a.items() if k.startswith(prefix)}))
        return EEAState(
            cycle=int(a["cycle"]),
            u=a["u"],
            scene=Scene(a["lights"], a["traps"], a["starts"]),
            traj=a["traj"],
            islands=islands,
            history=meta["history"],
            trace=[float(x) for x in a["trace"]],
            cycle_best=list(a["cycle_best"]),
            rng=generator_from_dict(meta["generator"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise RobotomError(f"checkpoint {path} is unreadable ({type(exc).__name__}: {exc}); delete it to start afresh") from None


class Checkpoint(Hook):
    """Save the EEA state at ``path`` after every cycle; resume from it when it is there.

    ``context``: what else the checkpoint must have been made with (the run's configuration,
    :func:`robotom.pipeline.observer_phase`); one made otherwise is refused, not mixed in.
    """

    def __init__(self, path: str | Path, context: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.context = context

    def resume(self, observer: Observer) -> EEAState | None:
        return load(self.path, observer, self.context)

    def after_cycle(self, observer: Observer, state: EEAState) -> None:
        save(self.path, state, observer, self.context)
