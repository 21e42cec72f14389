"""The run folder: the one owner of everything a run writes to disk.

Format version :data:`FORMAT_VERSION` (1). A run folder holds:

* ``report.json``, written **last** (so a folder with a report is a finished
  run): ``format`` (this format's version), ``command``, ``env`` (the
  world's name), ``seed``, ``version`` (robotom's), ``world`` (its
  parameters), ``config``, ``errors`` (per exploitation strategy ``mean``
  and ``per_trap``, cm), ``heldout`` (per strategy ``mean`` and
  ``per_light``, cm, ``path_extent``, ``confidence``), ``actor``,
  ``history`` (one entry per EEA cycle: ``trajectories`` in the bank,
  ``generation`` or, for LM, ``iteration`` done so far, ``best_distance``,
  ``heldout_best`` cm, ...) and, from ``reproduce``, ``run`` and ``random``
  (``history`` and ``heldout`` of the random-placement observer);
* ``models/model_{i}.json``: every model the observer kept, best first, as
  controller files (:mod:`robotom.controller`); ``models/best.json`` is
  ``model_0.json`` again;
* ``actor.json``: the actor's controller file (when it is a network);
* ``data.npz`` (kind ``"run-data"``), the arrays the figures need
  (:func:`run_data_arrays`); ``N_a``/``N_w``: parameters of the actor's /
  the models' network, ``G``: estimation rounds (ES generations or LM
  iterations), ``C``: EEA cycles, ``K``: trajectories in the bank:

  - ``actor_params`` ``(N_a,)`` and ``actor_layers`` ``(L,)`` int: the actor;
  - ``model_params`` ``(M, N_w)``: the ensemble's members, best first, and
    ``model_layers``;
  - ``actor_output``, ``model_output`` (0-d strings, optional: ``"arctan"``
    where absent): the output neurons' transfer, ``"arctan"`` or ``"clip"``
    (:data:`robotom.controller.OUTPUTS`);
  - ``trace`` ``(G,)``: the best model's distance on the bank divided by the
    bank's size after every round (the observer's metric, cm);
    ``trace_random``: the same for random light placement (may be empty);
  - ``cycle_best`` ``(C, N_w)``: the best model after each cycle;
  - ``bank_lights``, ``bank_traps`` ``(K, 2)`` cm: the bank's scenes (a trap
    at 1e9 cm means none);
  - ``exploit_trap_angles`` ``(n_traps,)`` rad, and for each strategy ``s``
    of :data:`robotom.exploitation.STRATEGIES`
    ``exploit_light_angles_{s}`` ``(n_traps,)`` rad and
    ``exploit_errors_{s}`` ``(n_traps,)`` cm (closest approach to the trap),
    and the same for the baselines ``oracle`` and ``model_free`` where they ran;

* ``eea.ckpt.npz``, ``random.ckpt.npz`` (kind ``"checkpoint"``), only while a
  run is going: the observers' states (:func:`save_checkpoint`).

Every ``.npz`` written here (:func:`write_arrays`) is written atomically,
without pickle, and also holds ``format_version`` (an integer) and ``kind``
(a string). Files from before versioning (no ``format_version``) read as
version 1. Any missing or malformed file is a
:class:`~robotom.errors.RobotomError` with one line naming it.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from .controller import OUTPUTS, Layers, n_params, output_of
from .errors import RobotomError
from .exploitation import STRATEGIES
from .io import atomic_write_bytes, atomic_write_json
from .worlds import World, make_world

if TYPE_CHECKING:
    from .controller import Controller

FORMAT_VERSION = 1
RUN_DATA = "run-data"
CHECKPOINT = "checkpoint"
_RESERVED = ("format_version", "kind")

NPZ_ARRAYS = (
    "actor_params", "actor_layers", "model_params", "model_layers", "trace",
    "trace_random", "cycle_best", "exploit_trap_angles",
)


# -- versioned .npz files -----------------------------------------------------
class _Unreadable(Exception):
    """Why a file cannot be read (without the file's name)."""


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def write_arrays(path: str | Path, arrays: Mapping[str, np.ndarray], kind: str) -> None:
    """Write ``arrays`` to ``path`` (``.npz``, atomically, no pickle) as a file of ``kind``."""
    out: dict[str, np.ndarray] = {}
    for k, v in arrays.items():
        if k in _RESERVED:
            raise ValueError(f"array name {k!r} is reserved")
        a = np.asarray(v)
        if a.dtype.hasobject:
            raise ValueError(f"array {k!r} holds Python objects (would need pickle)")
        out[k] = a
    out["format_version"] = np.asarray(FORMAT_VERSION, dtype=np.int64)
    out["kind"] = np.asarray(kind)
    buf = io.BytesIO()
    np.savez(buf, **out)
    atomic_write_bytes(path, buf.getvalue())


def _read(path: Path, kind: str) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile, pickle or format errors of any kind
        raise _Unreadable(f"not a readable .npz file ({type(exc).__name__}: {_one_line(exc)})") from None
    if "format_version" not in arrays:  # the previous release: version 1, kind unrecorded
        if "kind" in arrays:
            raise _Unreadable("has a 'kind' but no 'format_version'")
        return arrays
    v, k = arrays.pop("format_version"), arrays.pop("kind", None)
    if v.shape != () or not np.issubdtype(v.dtype, np.integer) or int(v) < 1:
        raise _Unreadable("'format_version' must be a positive integer")
    if int(v) > FORMAT_VERSION:
        raise _Unreadable(
            f"format version {int(v)} is newer than this robotom reads ({FORMAT_VERSION}); upgrade robotom"
        )
    if k is None or k.shape != () or k.dtype.kind != "U":
        raise _Unreadable("'kind' missing or not a string")
    if str(k) != kind:
        raise _Unreadable(f"is a {str(k)!r} file, not {kind!r}")
    return arrays


def read_arrays(path: str | Path, kind: str) -> dict[str, np.ndarray]:
    """The arrays :func:`write_arrays` wrote to ``path`` (without ``format_version``, ``kind``)."""
    path = Path(path)
    if not path.is_file():
        raise RobotomError(f"{path}: missing")
    try:
        return _read(path, kind)
    except _Unreadable as exc:
        raise RobotomError(f"{path}: {exc}") from None


# -- checkpoints ----------------------------------------------------------------
def save_checkpoint(path: str | Path, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
    """Write ``arrays`` and the JSON-able ``meta`` to ``path`` (kind ``"checkpoint"``)."""
    if "meta" in arrays:
        raise ValueError("array name 'meta' is reserved")
    write_arrays(path, {**arrays, "meta": np.asarray(json.dumps(dict(meta), allow_nan=False))}, CHECKPOINT)


def load_checkpoint(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]] | None:
    """``(arrays, meta)`` as saved by :func:`save_checkpoint`, or None when there is no file."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        arrays = _read(path, CHECKPOINT)
        raw = arrays.pop("meta", None)
        if raw is None or raw.shape != () or raw.dtype.kind != "U":
            raise _Unreadable("no 'meta' entry")
        try:
            meta = json.loads(str(raw))
        except ValueError as exc:
            raise _Unreadable(f"'meta' is not JSON: {_one_line(exc)}") from None
        if not isinstance(meta, dict):
            raise _Unreadable("'meta' is not a JSON object")
    except _Unreadable as exc:
        raise RobotomError(f"checkpoint {path} is unreadable ({exc}); delete it to start afresh") from None
    return arrays, meta


# -- writing a run --------------------------------------------------------------
def run_data_arrays(actor: Any, eea: Any, exploitation: Any, passive: Any = None) -> dict[str, np.ndarray]:
    """The arrays of ``data.npz`` (see the module docstring).

    ``actor``: a controller (``params``, ``layers``); ``eea``: the EEA result
    (``ensemble``, ``layers``, ``trace``, ``cycle_best``, ``scene``);
    ``exploitation``: its exploitation result; ``passive``: the
    random-placement observer's result (its ``trace``), or None.
    """
    ex = exploitation
    arrays = {
        "actor_params": np.asarray(actor.params),
        "actor_layers": np.asarray(actor.layers),
        "model_params": np.asarray(eea.ensemble),
        "model_layers": np.asarray(eea.layers),
        "actor_output": np.asarray(output_of(actor.layers)),
        "model_output": np.asarray(output_of(eea.layers)),
        "trace": np.asarray(eea.trace),
        "trace_random": np.asarray(passive.trace) if passive is not None else np.zeros(0),
        "cycle_best": np.asarray(eea.cycle_best),
        "bank_lights": np.asarray(eea.scene.lights),
        "bank_traps": np.asarray(eea.scene.traps),
        "exploit_trap_angles": np.asarray(ex.trap_angles),
    }
    for s in ex.errors:  # the strategies, then the baselines where they ran
        arrays[f"exploit_light_angles_{s}"] = np.asarray(ex.light_angles[s])
        arrays[f"exploit_errors_{s}"] = np.asarray(ex.errors[s])
    return arrays


def write_run(
    out: str | Path,
    report: Mapping[str, Any],
    models: Sequence[Controller],
    actor: Controller | None = None,
    data: Mapping[str, np.ndarray] | None = None,
) -> None:
    """Write a run folder: models, actor, ``data.npz``, then ``report.json`` (each atomically).

    A report already there is removed first, so a write that fails part way
    never leaves a folder that looks finished.
    """
    out = Path(out)
    if not models:
        raise ValueError("a run has at least one model")
    (out / "report.json").unlink(missing_ok=True)
    for i, m in enumerate(models):
        m.save(out / "models" / f"model_{i}.json")
    models[0].save(out / "models" / "best.json")
    if actor is not None:
        actor.save(out / "actor.json")
    if data is not None:
        write_arrays(out / "data.npz", data, RUN_DATA)
    atomic_write_json(out / "report.json", {**report, "format": FORMAT_VERSION})


# -- reading a run ----------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RunData:
    """One finished run, as read from its folder by :func:`load_run`."""

    env: str  #: world name ("car", "car-trap", "epuck", ...)
    actor_params: np.ndarray  #: (N_w,) the actor's network
    actor_layers: tuple[int, ...]
    model_params: np.ndarray  #: (M, N_w) the observer's models, best first
    model_layers: tuple[int, ...]
    trace: np.ndarray  #: (G,) EEA best bank distance per trajectory, per generation
    trace_random: np.ndarray  #: (G,) the same for random light placement
    cycle_best: np.ndarray  #: (C, N_w) best model after each EEA cycle
    exploit_trap_angles: np.ndarray  #: (n_traps,) rad
    exploit_light_angles: dict[str, np.ndarray]  #: strategy -> (n_traps,) rad
    exploit_errors: dict[str, np.ndarray]  #: strategy -> (n_traps,) cm
    history: tuple[dict[str, Any], ...]  #: EEA per-cycle entries of report.json
    random_history: tuple[dict[str, Any], ...]  #: the random observer's entries
    report: dict[str, Any] = field(repr=False)  #: the whole report.json
    path: Path | None = None  #: the run folder, for messages

    @property
    def best_model(self) -> np.ndarray:
        return self.model_params[0]

    def cycle_trajectories(self) -> list[int]:
        """Bank size of each row of ``cycle_best`` (from the history when it fits)."""
        c = self.cycle_best.shape[0]
        if len(self.history) == c:
            return [int(h["trajectories"]) for h in self.history]
        return list(range(1, c + 1))

    def world(self) -> World:
        return make_world(self.env)


def _bad(path: Path, msg: str) -> RobotomError:
    return RobotomError(f"{path}: {msg}")


def _layers(arrays: Mapping[str, np.ndarray], key: str, path: Path) -> tuple[int, ...]:
    a = arrays[key]
    if a.ndim != 1 or a.size < 2 or not np.issubdtype(a.dtype, np.integer) or np.any(a < 1):
        raise _bad(path, f"'{key}' must be a list of at least two positive integers")
    return tuple(int(n) for n in a)


def _output(arrays: Mapping[str, np.ndarray], key: str, path: Path) -> str:
    """The output transfer kept under ``key`` (``"arctan"`` in a file written before it was kept)."""
    if key not in arrays:
        return "arctan"
    a = arrays[key]
    if a.ndim != 0 or a.dtype.kind != "U" or str(a) not in OUTPUTS:
        raise _bad(path, f"'{key}' must be one of {', '.join(OUTPUTS)}")
    return str(a)


def _float_array(arrays: Mapping[str, np.ndarray], key: str, ndim: int, path: Path) -> np.ndarray:
    a = arrays[key]
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)) or a.ndim != ndim:
        raise _bad(path, f"'{key}' must be a {ndim}-d array of numbers, got shape {list(a.shape)} ({a.dtype})")
    return np.asarray(a, dtype=np.float64)


def _history(value: Any, where: str, path: Path) -> tuple[dict[str, Any], ...]:
    if not isinstance(value, list) or not all(isinstance(h, dict) for h in value):
        raise _bad(path, f"'{where}' must be a list of objects")
    for i, h in enumerate(value):
        t = h.get("trajectories")
        if not isinstance(t, int) or isinstance(t, bool):
            raise _bad(path, f"'{where}'[{i}] has no integer 'trajectories'")
        hb = h.get("heldout_best")
        if hb is not None and (isinstance(hb, bool) or not isinstance(hb, (int, float))):
            raise _bad(path, f"'{where}'[{i}]: 'heldout_best' must be a number")
    return tuple(value)


def _read_report(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "report.json"
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise RobotomError(f"{path}: missing (not a finished run folder?)") from None
    except OSError as exc:
        raise RobotomError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        report = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _bad(path, f"not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(report, dict):
        raise _bad(path, "expected a JSON object")
    fmt = report.get("format", 1)  # reports before versioning have none
    if isinstance(fmt, bool) or not isinstance(fmt, int) or fmt < 1:
        raise _bad(path, "'format' must be a positive integer")
    if fmt > FORMAT_VERSION:
        raise _bad(path, f"format {fmt} is newer than this robotom reads ({FORMAT_VERSION}); upgrade robotom")
    if not isinstance(report.get("env"), str):
        raise _bad(path, "missing 'env' (the world's name)")
    if not isinstance(report.get("errors"), dict):
        raise _bad(path, "missing 'errors'")
    random = report.get("random")
    if not isinstance(random, dict):
        raise _bad(path, "missing 'random' (the random-placement observer)")
    report["history"] = list(_history(report.get("history"), "history", path))
    random["history"] = list(_history(random.get("history"), "random.history", path))
    return report


def _read_npz(run_dir: Path) -> dict[str, np.ndarray]:
    path = run_dir / "data.npz"
    if not path.is_file():
        raise RobotomError(f"{path}: missing (not a finished run folder?)")
    arrays = read_arrays(path, RUN_DATA)
    needed = list(NPZ_ARRAYS)
    for s in STRATEGIES:
        needed += [f"exploit_light_angles_{s}", f"exploit_errors_{s}"]
    missing = [k for k in needed if k not in arrays]
    if missing:
        raise _bad(path, f"missing array(s) {', '.join(missing)}")
    return arrays


def load_run(run_dir: str | Path) -> RunData:
    """Read one run folder (``report.json`` and ``data.npz``), checked.

    Raises :class:`RobotomError` with a one-line message naming the file for
    a missing or malformed file.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RobotomError(f"{run_dir}: not a run folder (no such directory)")
    report = _read_report(run_dir)
    arrays = _read_npz(run_dir)
    npz = run_dir / "data.npz"

    actor_layers = Layers(_layers(arrays, "actor_layers", npz), _output(arrays, "actor_output", npz))
    model_layers = Layers(_layers(arrays, "model_layers", npz), _output(arrays, "model_output", npz))
    actor = _float_array(arrays, "actor_params", 1, npz)
    if actor.size != n_params(actor_layers):
        raise _bad(npz, f"'actor_params' has {actor.size} numbers, layers {list(actor_layers)} need {n_params(actor_layers)}")
    n_w = n_params(model_layers)
    models = _float_array(arrays, "model_params", 2, npz)
    cycle_best = _float_array(arrays, "cycle_best", 2, npz)
    for key, a in (("model_params", models), ("cycle_best", cycle_best)):
        if a.shape[0] < 1 or a.shape[1] != n_w:
            raise _bad(npz, f"'{key}' has shape {list(a.shape)}, layers {list(model_layers)} need (n, {n_w})")
    trace = _float_array(arrays, "trace", 1, npz)
    trace_random = _float_array(arrays, "trace_random", 1, npz)
    traps = _float_array(arrays, "exploit_trap_angles", 1, npz)
    lights, errors = {}, {}
    for s in STRATEGIES:
        for store, key in ((lights, f"exploit_light_angles_{s}"), (errors, f"exploit_errors_{s}")):
            a = _float_array(arrays, key, 1, npz)
            if a.shape != traps.shape:
                raise _bad(npz, f"'{key}' has {a.size} entries, 'exploit_trap_angles' {traps.size}")
            store[s] = a
    return RunData(
        env=report["env"],
        actor_params=actor,
        actor_layers=actor_layers,
        model_params=models,
        model_layers=model_layers,
        trace=trace,
        trace_random=trace_random,
        cycle_best=cycle_best,
        exploit_trap_angles=traps,
        exploit_light_angles=lights,
        exploit_errors=errors,
        history=tuple(report["history"]),
        random_history=tuple(report["random"]["history"]),
        report=report,
        path=run_dir,
    )


def load_runs(root: str | Path) -> dict[str, list[RunData]]:
    """Every run folder directly under ``root`` (those with a ``report.json``), by world.

    Runs are in folder-name order within a world.
    """
    root = Path(root)
    if not root.is_dir():
        raise RobotomError(f"{root}: no such directory")
    runs: dict[str, list[RunData]] = {}
    for d in sorted(p for p in root.iterdir() if (p / "report.json").is_file()):
        run = load_run(d)
        runs.setdefault(run.env, []).append(run)
    if not runs:
        raise RobotomError(f"{root}: no run folders (folders with a report.json) found")
    return runs


__all__ = [
    "CHECKPOINT", "FORMAT_VERSION", "NPZ_ARRAYS", "RUN_DATA", "RunData", "load_checkpoint", "load_run",
    "load_runs", "read_arrays", "run_data_arrays", "save_checkpoint", "write_arrays", "write_run",
]
