"""Trajectories recorded elsewhere: reading and writing track files (``robotom fit``).

A track file is a CSV with a header row and one row per reported frame:

* ``trajectory``: a label; a trajectory's rows are consecutive;
* ``t``: seconds since the trajectory's start, increasing; the first row
  of each trajectory is at ``t = 0``, its start pose, which the observer
  takes as known (it put the actor there). The observer models the actor at
  the world's step (``dt``, 0.1 s): a frame at a multiple of it is used as
  it is; between two frames less than a step apart (a camera at 25 or 30
  frames a second) the position at each step in between is interpolated
  linearly, and so is the step nearest a frame off the grid, between the
  frames around it where they are at most two steps apart (a camera at 7
  or 8 frames a second, or at 10 with a jittering clock); a step with
  neither is not reported (a tracker reporting a few times a second), and
  the observer compares only the frames it has. A frame whose nearest step
  is left unreported is not used (``Tracks.unused``, which ``robotom fit``
  reports);
* ``x``, ``y``: position (cm);
* ``light_x``, ``light_y``: the light (cm), the same on every row of a
  trajectory;
* optional ``heading`` (rad; an empty cell: not reported). Without it, or
  with an empty cell on the first row, a trajectory starts facing +x
  (heading 0, robotom's convention): rotate recorded coordinates so that
  each start faces +x, or give the start's heading;
* optional ``trap_x``, ``trap_y`` (cm), needed by worlds with trap sensors.

:func:`read_tracks` checks all of it and refuses a file with a one-line
:class:`~robotom.errors.RobotomError` that names the row; it returns the
scenes and the tracks as :mod:`robotom.observation` makes them (NaN where
nothing was reported). :func:`write_tracks` writes the same format, for
instance from a simulated actor seen through an observation model.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import RobotomError
from .io import atomic_write_text
from .worlds.base import Scene, World

REQUIRED = ("trajectory", "t", "x", "y", "light_x", "light_y")
OPTIONAL = ("heading", "trap_x", "trap_y")
#: the longest trajectory a file may hold, in steps of the world
MAX_STEPS = 100_000
#: the most poses (trajectories times the longest one's steps) a track file may hold: the fit
#: keeps a Jacobian per pose for each of its starts, kilobytes a pose
MAX_POSES = 1_000_000


@dataclass(frozen=True)
class Tracks:
    """What a track file holds: ``scene`` (lights, traps, starts), ``tracks`` ``(K, T + 1, 3)``
    with NaN where nothing was reported, the trajectories' ``labels`` and ``steps`` (T)."""

    scene: Scene
    tracks: np.ndarray
    labels: tuple[str, ...]
    steps: int
    headings: bool  #: whether any heading after a start was reported
    traps: bool = False  #: whether the file gave traps (trap_x, trap_y)
    given: int = 0  #: the file's frames (rows), starts included
    unused: int = 0  #: the file's frames whose nearest step of the world is not reported (:func:`on_grid`)

    @property
    def frames(self) -> int:
        """Reported frames in all, starts included."""
        return int((~np.isnan(self.tracks[..., 0])).sum())

    @property
    def median_gap(self) -> float:
        """Steps of the world between consecutive reported frames, the median over every
        trajectory's (1 where every step is reported; 0 where no trajectory has two frames)."""
        gaps = [np.diff(np.flatnonzero(~np.isnan(tr[:, 0]))) for tr in self.tracks]
        gaps = [g for g in gaps if g.size]
        return float(np.median(np.concatenate(gaps))) if gaps else 0.0


#: a number as a CSV file writes one: ASCII digits, an optional point and exponent (Python's
#: ``float`` also reads ``1_000`` and digits of other scripts, which no recorder writes)
_DECIMAL = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_NONFINITE = re.compile(r"[+-]?(?:inf|infinity|nan)", re.ASCII | re.IGNORECASE)


def _number(text: str, name: str, where: str) -> float:
    s = text.strip()
    if _NONFINITE.fullmatch(s):
        raise RobotomError(f"{where}: {name} must be finite (got {s!r})")
    if not _DECIMAL.fullmatch(s):
        raise RobotomError(f"{where}: {name} {s!r} is not a number")
    v = float(s)
    if not math.isfinite(v):
        raise RobotomError(f"{where}: {name} must be finite (got {s!r})")
    return v


#: the longest gap between two frames (in steps of the world) across which the position at the
#: step nearest one of them is interpolated (:func:`on_grid`)
MAX_GAP_STEPS = 2.0
#: a file whose frames are more steps apart than this in the median gets a note (``robotom fit``):
#: a tracker at a fraction of a frame a second, or times in milliseconds read as seconds
SPARSE_GAP_STEPS = 20


def nearest_steps(t: np.ndarray, dt: float, n: int) -> np.ndarray:
    """The step ``0 .. n`` nearest each frame time ``t`` (a frame past the grid's last step: that step)."""
    return np.clip(np.rint(np.asarray(t) / dt).astype(np.int64), 0, n)


def on_grid(frames: np.ndarray, dt: float) -> np.ndarray:
    """Frames ``(n, 4)`` of (t, x, y, heading), t increasing from 0, as poses ``(T + 1, 3)`` at
    the steps ``k dt``: a frame at a step as it is; a step between two frames at most a step
    apart (a camera faster than the world's step), and the step nearest a frame between two
    frames at most :data:`MAX_GAP_STEPS` steps apart (a camera at 7 or 8 frames a second, or at
    the world's rate with a jittering clock), interpolated linearly between the two frames
    around it (the heading by the shorter way round, NaN unless both have one); any other step
    NaN (not reported: a tracker a few times a second, off the world's grid, between frames
    too far apart to interpolate)."""
    t = frames[:, 0]
    tol = 1e-6 * max(1.0, float(t[-1]))
    n = int(math.floor(t[-1] / dt + 1e-6))
    out = np.full((n + 1, 3), np.nan)
    nearest = np.zeros(n + 1, dtype=bool)  # the steps nearest some frame
    nearest[nearest_steps(t, dt, n)] = True
    for k in range(n + 1):
        tk = k * dt
        i = int(np.searchsorted(t, tk - tol))  # the first frame at or after the step
        if i < t.size and abs(t[i] - tk) <= tol:
            out[k] = frames[i, 1:]
        elif 0 < i < t.size and t[i] - t[i - 1] <= (MAX_GAP_STEPS if nearest[k] else 1.0) * dt + tol:
            f = (tk - t[i - 1]) / (t[i] - t[i - 1])
            a, b = frames[i - 1, 1:], frames[i, 1:]
            out[k, :2] = a[:2] + f * (b[:2] - a[:2])
            if np.isfinite(a[2]) and np.isfinite(b[2]):
                out[k, 2] = a[2] + f * math.remainder(b[2] - a[2], 2 * math.pi)
    return out


def read_tracks(path: str | Path, world: World) -> Tracks:
    """The trajectories of track file ``path`` for ``world``, checked (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise RobotomError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise RobotomError(f"{path}: not a text file (CSV expected)") from None
    except OSError as exc:
        raise RobotomError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as exc:
        raise RobotomError(f"{path}: not a CSV file ({exc})") from None
    rows = [(i + 1, r) for i, r in enumerate(rows) if any(c.strip() for c in r)]
    if not rows:
        raise RobotomError(f"{path}: empty; expected a header {','.join(REQUIRED)}")
    line, header = rows[0]
    names = [h.strip() for h in header]
    twice = sorted({h for h in names if names.count(h) > 1})
    if twice:
        raise RobotomError(f"{path}: row {line}: column {twice[0]!r} appears twice")
    unknown = [h for h in names if h not in REQUIRED + OPTIONAL]
    if unknown:
        raise RobotomError(f"{path}: row {line}: unknown column {unknown[0]!r} (known: {', '.join(REQUIRED + OPTIONAL)})")
    missing = [h for h in REQUIRED if h not in names]
    if missing:
        raise RobotomError(f"{path}: row {line}: missing column(s) {', '.join(missing)}")
    has_trap = "trap_x" in names or "trap_y" in names
    if has_trap and not ("trap_x" in names and "trap_y" in names):
        raise RobotomError(f"{path}: row {line}: give both trap_x and trap_y, or neither")
    if world.trap_sensors and not has_trap:
        raise RobotomError(f"{path}: world {world.name} senses traps: the file needs trap_x and trap_y columns")
    col = {h: i for i, h in enumerate(names)}
    if len(rows) == 1:
        raise RobotomError(f"{path}: no frames after the header")

    labels: list[str] = []
    frames: list[list[tuple[float, float, float, float]]] = []  # per trajectory: (t, x, y, heading)
    fixed: list[tuple[float, ...]] = []  # per trajectory: light (and trap)
    first_row: list[int] = []
    done: set[str] = set()
    for line, r in rows[1:]:
        where = f"{path}: row {line}"
        if len(r) != len(names):
            raise RobotomError(f"{where}: {len(r)} cells, the header has {len(names)}")
        label = r[col["trajectory"]].strip()
        if not label:
            raise RobotomError(f"{where}: empty trajectory label")
        t = _number(r[col["t"]], "t", where)
        x = _number(r[col["x"]], "x", where)
        y = _number(r[col["y"]], "y", where)
        scene_values = [_number(r[col[k]], k, where) for k in ("light_x", "light_y")]
        if has_trap:
            scene_values += [_number(r[col[k]], k, where) for k in ("trap_x", "trap_y")]
        heading = math.nan
        if "heading" in col and r[col["heading"]].strip():
            heading = _number(r[col["heading"]], "heading", where)
            if abs(heading) > 1e6:  # an unwrapped heading of a thousand turns is a few thousand radians
                raise RobotomError(f"{where}: heading {heading:g} is over 1e6 rad (give it in radians)")
        if t < 0:
            raise RobotomError(f"{where}: t {t:g} is negative")
        if t / world.dt > MAX_STEPS:
            raise RobotomError(f"{where}: t {t:g} is past {MAX_STEPS} steps of the world")
        for v, name in ((x, "x"), (y, "y"), *zip(scene_values, ("light_x", "light_y", "trap_x", "trap_y"))):
            if abs(v) > 1e6:
                raise RobotomError(f"{where}: {name} {v:g} is over 1e6 cm from the origin")
        if not labels or label != labels[-1]:
            if label in done:
                raise RobotomError(f"{where}: trajectory {label!r} continues after other rows (keep its rows together)")
            if labels:
                done.add(labels[-1])
            if t != 0:
                raise RobotomError(f"{where}: trajectory {label!r} starts at t {t:g}; its first row is its start, at t 0")
            labels.append(label)
            frames.append([])
            fixed.append(tuple(scene_values))
            first_row.append(line)
        else:
            if t <= frames[-1][-1][0]:
                raise RobotomError(f"{where}: t {t:g} of trajectory {label!r} does not come after the row before")
            if tuple(scene_values) != fixed[-1]:
                what = "light" if tuple(scene_values[:2]) != fixed[-1][:2] else "trap"
                raise RobotomError(f"{where}: the {what} of trajectory {label!r} moved (it is fixed within a trajectory)")
        frames[-1].append((t, x, y, heading))
    longest = max(math.floor(fr[-1][0] / world.dt + 1e-6) for fr in frames)  # steps, as on_grid counts them
    if len(frames) * (longest + 1) > MAX_POSES:  # checked before the grid is built: it is that large
        raise RobotomError(f"{path}: {len(frames)} trajectories of up to {longest} steps are {len(frames) * (longest + 1)} "
                           f"poses on the world's grid ({world.dt:g} s), more than the {MAX_POSES} robotom fits at once: "
                           "fit fewer or shorter trajectories")
    gridded, unused = [], 0
    for label, fr, line in zip(labels, frames, first_row):
        if len(fr) < 2:
            raise RobotomError(f"{path}: row {line}: trajectory {label!r} has only its start; it needs two frames at least")
        arr = np.array(fr)
        g = on_grid(arr, world.dt)
        unused += int(np.isnan(g[nearest_steps(arr[:, 0], world.dt, g.shape[0] - 1), 0]).sum())
        if g.shape[0] < 2 or np.isnan(g[1:, 0]).all():
            raise RobotomError(f"{path}: row {line}: trajectory {label!r} has no frame at a step of the world "
                               f"({world.dt:g} s) after its start, nor two frames less than a step apart")
        gridded.append(g)

    steps = max(g.shape[0] for g in gridded) - 1
    tracks = np.full((len(labels), steps + 1, 3), np.nan)
    for k, g in enumerate(gridded):
        tracks[k, : g.shape[0]] = g
        if np.isnan(tracks[k, 0, 2]):
            tracks[k, 0, 2] = 0.0  # robotom's convention: a start faces +x
    lights = np.array([f[:2] for f in fixed])
    traps = np.array([f[2:] for f in fixed]) if has_trap else None
    scene = Scene.make(lights, traps, tracks[:, 0].copy())
    headings = bool((~np.isnan(tracks[:, 1:, 2])).any())
    return Tracks(scene, tracks, tuple(labels), steps, headings, has_trap, sum(len(fr) for fr in frames), unused)


def write_tracks(
    path: str | Path, scene: Scene, tracks: np.ndarray, dt: float, labels: Sequence[str] | None = None,
    trap: bool | None = None,
) -> None:
    """Write ``tracks`` ``(K, T + 1, 3)`` under ``scene`` as a track file (atomically).

    Frames that are NaN are left out; a NaN heading is an empty cell (the
    column is written only if some heading is known). ``trap``: write the
    trap columns (default: when some trap is nearer than 1e8 cm).
    """
    tracks = np.asarray(tracks, dtype=float)
    labels = [str(k) for k in range(len(scene))] if labels is None else list(labels)
    with_heading = bool((~np.isnan(tracks[:, 1:, 2])).any() or np.any(tracks[:, 0, 2] != 0))
    with_trap = bool((np.abs(scene.traps) < 1e8).any()) if trap is None else trap
    header = ["trajectory", "t", "x", "y", "light_x", "light_y"]
    header += ["heading"] if with_heading else []
    header += ["trap_x", "trap_y"] if with_trap else []
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for k in range(len(scene)):
        for step in range(tracks.shape[1]):
            x, y, h = tracks[k, step]
            if np.isnan(x):
                continue
            row = [labels[k], f"{step * dt:.10g}", repr(float(x)), repr(float(y)),
                   repr(float(scene.lights[k, 0])), repr(float(scene.lights[k, 1]))]
            if with_heading:
                row.append("" if np.isnan(h) else repr(float(h)))
            if with_trap:
                row += [repr(float(scene.traps[k, 0])), repr(float(scene.traps[k, 1]))]
            w.writerow(row)
    atomic_write_text(path, buf.getvalue())
