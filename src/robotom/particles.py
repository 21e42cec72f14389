"""Poses from a car's noisy track: a particle smoother over the car's kinematics.

A camera reports a car's positions with noise and no heading. The car
(:mod:`robotom.worlds.car`, Section 4's heuristic) moves a signed distance
``s`` along its heading and then turns by ``|s| c``: it cannot turn
without moving, and it turns the same way forwards and backwards. Read off
the track, a step's direction gives the heading only up to pi (forwards or
backwards), and the ambiguity is resolved only by continuity from the known
start. Smoothing the track first (:mod:`robotom.smoothing`) loses the
learned cars exactly where that matters: near the light they chatter,
full speed forwards and backwards on alternate steps while turning half a
radian a step, and a smoothed track sees a car standing still whose
heading, held, is soon pi off (README, "The particle smoother").

:func:`particle_track` reconstructs the poses with the kinematics
themselves. Each of :data:`PARTICLES` particles carries a pose and the
controls of its last step, ``s`` in [-max_step, max_step] cm and ``c`` in
[-max_turn, max_turn] rad per cm (:class:`robotom.worlds.base.Kinematics`).
At every step a particle's controls

* reverse (probability :data:`P_REVERSE`): ``s`` to ``-s``, ``c`` to ``+-c``,
  each with a small random walk, the chattering of a bang-bang controller;
* or start afresh (:data:`P_FRESH`): ``s`` exactly 0 (a stop, kept until the
  next fresh start) with probability :data:`P_STOP`, else uniform, and ``c``
  uniform;
* or drift: a random walk of :data:`STEP_WALK` and :data:`TURN_WALK` (of the
  limits) on each, ``c`` starting afresh with probability :data:`P_TURN`;

the particle moves by the car's step, is weighted by the Gaussian
likelihood of the reported position (tracking noise ``sigma`` on x and y;
an unreported frame weighs nothing) and the particles are resampled
(systematic resampling). The poses returned are one particle's ancestral
line, traced back from the end: a path the car can drive that follows the
track. :data:`TRIES` filters run on every trajectory, and the one with the
largest marginal likelihood gives the poses: a filter that loses the
heading pays for it in the steps the car needs to turn it back.

``sigma`` is the tracker's accuracy, known to whoever uses it as a Kalman
filter's measurement noise is (``ObserverConfig.track_noise``; a run
assumes the noise it simulates, :func:`robotom.pipeline.knowing_its_tracker`).
It cannot be estimated from the track with this model: with a free step
and turn at every step the particles follow much of the noise, and the
filter's marginal likelihood, maximised over sigma, read 0.17-0.35 cm for
0.05-0.2 cm of noise, 0.70 for 0.5 and over 2 for 1 on a chattering car
(``tests/test_particles.py``'s, with 2000 particles; not reproduced by a
command). Without it, ``oe-pf``
starts from ``oe-steps``' reconstruction.

The particles' random numbers come from a generator seeded by the
trajectory's own reported positions and start (:mod:`robotom.seeding`):
the same trajectory gets the same poses in every phase, run and resumed
run, whatever else is in the bank, and the result is a function of the
positions alone (a reported heading, which the particles do not use,
changes nothing). A refit with ``--redraw-particles``
(:attr:`~robotom.observer_config.ObserverConfig.redraw_particles`) takes
draw ``i`` of the same trajectory for its ``i``-th refit (the EEA's is
draw 0): the reconstruction is a random draw too, and a second search that
starts from the same poses starts from the same errors in them.
"""

from __future__ import annotations

import numpy as np

from .errors import RobotomError
from .observation import MAX_NOISE, MIN_NOISE, seen_frames
from .seeding import digest, keyed_generator
from .worlds.base import Kinematics

#: particles of each filter
PARTICLES = 5000
#: independent filters per trajectory; the one whose marginal likelihood is largest gives the poses
TRIES = 2
#: per step: the controls reverse, or start afresh, or (otherwise) drift
P_REVERSE = 0.25
P_FRESH = 0.2
#: a fresh start is a stop (s exactly 0) this often
P_STOP = 0.2
#: a drifting turn starts afresh this often
P_TURN = 0.3
#: the random walks' steps, as fractions of the limits
STEP_WALK = 0.1
TURN_WALK = 0.1
#: the body's limits are widened by this factor, for an actor a little faster or turning a little
#: tighter than the body the observer assumes
LIMIT_SLACK = 1.0
#: salt of the particles' generator (a trajectory's numbers are the rest of its seed)
SALT = 20261222


def trajectory_digest(track: np.ndarray, start: np.ndarray) -> bytes:
    """16 bytes that name a trajectory's reported positions ``(T + 1, 3)`` (its x and y, NaN
    included; headings, which the particles do not use, are not part of it) and its start
    ``(3,)``: the particles' seed."""
    return digest(np.asarray(track)[:, :2], start)


def _generator(track: np.ndarray, start: np.ndarray, draw: int = 0) -> np.random.Generator:
    """A generator seeded by a trajectory ``(T + 1, 3)`` and its start ``(3,)`` (:func:`trajectory_digest`)
    and by ``draw``: draw 0 is the EEA's, and each other draw (a refit's, ``--redraw-particles``)
    an independent stream of the same trajectory."""
    return keyed_generator(SALT if draw == 0 else (SALT, draw), trajectory_digest(track, start))


def filter_track(
    track: np.ndarray, start: np.ndarray, kin: Kinematics, sigma: float, particles: int, rng: np.random.Generator
) -> tuple[np.ndarray, float]:
    """One trajectory ``(T + 1, 3)`` (unreported frames NaN; headings unused) from the known
    ``start`` ``(3,)``: the poses ``(T + 1, 3)`` of one particle's ancestral line and the filter's
    log marginal likelihood of the reported positions (module docstring)."""
    t1 = track.shape[0]
    seen = seen_frames(track[None])[0]
    n = particles
    ms, mc = LIMIT_SLACK * kin.max_step, LIMIT_SLACK * kin.max_turn
    pose = np.broadcast_to(np.asarray(start, dtype=np.float64), (n, 3)).copy()
    s = rng.uniform(-ms, ms, n)
    c = rng.uniform(-mc, mc, n)
    history = np.empty((t1, n, 3))
    history[0] = pose
    parent = np.empty((t1, n), dtype=np.int64)
    parent[0] = np.arange(n)
    loglik = 0.0
    grid = np.arange(n) / n
    for t in range(t1 - 1):
        u = rng.random(n)
        reverse = u < P_REVERSE
        fresh = (u >= P_REVERSE) & (u < P_REVERSE + P_FRESH)
        start_s = np.where(rng.random(n) < P_STOP, 0.0, rng.uniform(-ms, ms, n))
        walk_s = np.where(s == 0.0, 0.0, s + STEP_WALK * ms * rng.standard_normal(n))  # a stop stays a stop
        back_s = -s + STEP_WALK * ms * rng.standard_normal(n)
        s = np.clip(np.where(reverse, back_s, np.where(fresh, start_s, walk_s)), -ms, ms)
        walk_c = c + TURN_WALK * mc * rng.standard_normal(n)
        sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        new_c = (rng.random(n) < P_TURN) | fresh
        c = np.clip(np.where(reverse, sign * walk_c, np.where(new_c, rng.uniform(-mc, mc, n), walk_c)), -mc, mc)
        # the car's step (robotom.worlds.car): along the old heading, then the turn |s| c
        moved = pose.copy()
        moved[:, 0] += s * np.cos(pose[:, 2])
        moved[:, 1] += s * np.sin(pose[:, 2])
        moved[:, 2] += np.abs(s) * c
        pose = moved
        if seen[t + 1]:
            d2 = (pose[:, 0] - track[t + 1, 0]) ** 2 + (pose[:, 1] - track[t + 1, 1]) ** 2
            logw = -d2 / (2.0 * sigma * sigma)
            top = logw.max()
            w = np.exp(logw - top)
            total = w.sum()
            loglik += top + np.log(total / n) - np.log(2.0 * np.pi * sigma * sigma)
            pick = np.minimum(np.searchsorted(np.cumsum(w / total), grid + rng.random() / n), n - 1)
            pose, s, c = pose[pick], s[pick], c[pick]
        else:
            pick = np.arange(n)
        history[t + 1] = pose
        parent[t + 1] = pick
    out = np.empty((t1, 3))
    j = 0
    for t in range(t1 - 1, -1, -1):
        out[t] = history[t, j]
        j = parent[t, j]
    return out, float(loglik)


def particle_track(track: np.ndarray, starts: np.ndarray, kin: Kinematics, sigma: float,
                   particles: int = PARTICLES, draw: int = 0) -> np.ndarray:
    """Poses ``(K, T + 1, 3)`` for a car's track ``(K, T + 1, 3)`` (unreported frames NaN, headings
    unused) from the known ``starts`` ``(K, 3)``, under tracking noise ``sigma`` cm on x and y
    (module docstring), with the random numbers of draw ``draw`` (:func:`_generator`)."""
    track = np.asarray(track, dtype=np.float64)
    starts = np.asarray(starts, dtype=np.float64)
    if track.ndim != 3 or track.shape[2] != 3 or starts.shape != (track.shape[0], 3):
        raise RobotomError("particle_track needs a (K, T + 1, 3) track and (K, 3) starts")
    if isinstance(sigma, bool) or not (isinstance(sigma, (int, float)) and MIN_NOISE <= sigma <= MAX_NOISE):
        raise RobotomError(f"particle_track: the tracking noise must be a positive number of cm, "
                           f"{MIN_NOISE:g} to {MAX_NOISE:g} (got {sigma!r})")
    if isinstance(draw, bool) or not isinstance(draw, (int, np.integer)) or draw < 0:
        raise RobotomError(f"particle_track: the draw must be a whole number of at least 0 (got {draw!r})")
    out = np.empty_like(track)
    for k in range(track.shape[0]):
        rng = _generator(track[k], starts[k], int(draw))
        runs = [filter_track(track[k], starts[k], kin, float(sigma), particles, rng) for _ in range(TRIES)]
        out[k] = max(runs, key=lambda r: r[1])[0]
    return out
