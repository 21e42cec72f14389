"""Smoothing a tracked path: poses from noisy positions, for a one-step fit's warm start.

A camera reports positions with noise and no heading. :func:`smooth_track`
fits a quadratic in time to the reported positions within ``half`` steps of
each step (a Savitzky-Golay filter that skips unreported frames); the pose
at that step is the fit's value, its heading the direction of the fit's
velocity. Where an actor turns slowly over the window (an e-puck's spiral),
this recovers the heading that consecutive noisy positions a millimetre
apart cannot give; where it turns fast (a learned car turns up to a radian
per step) or drives backwards (its heading is then wrong by pi), it does
not, and a fit that starts from it loses to the others
(:mod:`robotom.strategies.oe_warm`).

:func:`step_headings` is the alternative for a body that moves along its
heading, forwards or backwards (both of robotom's bodies, in their Euler
step): the heading at a step is the direction of the step to the next
position, or its opposite, whichever keeps it continuous from the heading
the observer started the actor with, and it is held where the body barely
moves. On a narrow window (:data:`STEP_HALF_WINDOW`) it follows a car that
turns fast and drives backwards (``oe-steps``,
:mod:`robotom.strategies.oe_warm`).
"""

from __future__ import annotations

import numpy as np

from .errors import RobotomError
from .observation import seen_frames

#: steps on either side of each step that :func:`smooth_track` fits a quadratic to
HALF_WINDOW = 6
#: the fewest reported frames a window needs (it widens until it has them)
MIN_FRAMES = 4
#: :func:`smooth_track`'s half window under :func:`step_headings` (``oe-steps``): five frames
STEP_HALF_WINDOW = 2
#: a step shorter than this (cm) keeps the heading before it (:func:`step_headings`); measured with
#: 0.5 cm of tracking noise, where a standstill's smoothed steps are a few millimetres
STANDSTILL = 0.8


def smooth_track(track: np.ndarray, half: int = HALF_WINDOW) -> np.ndarray:
    """Poses ``(K, T + 1, 3)`` at every step of a track ``(K, T + 1, 3)`` whose unreported
    frames are NaN (:mod:`robotom.observation`); its headings, reported or not, are not used."""
    track = np.asarray(track, dtype=np.float64)
    if track.ndim != 3 or track.shape[2] != 3 or half < 1:
        raise RobotomError("smooth_track needs a (K, T + 1, 3) track and a half window of at least 1")
    seen = seen_frames(track)
    k, t1, _ = track.shape
    out = np.empty_like(track)
    steps = np.arange(t1)
    for i in range(k):
        t_seen = steps[seen[i]]
        if t_seen.size < MIN_FRAMES:
            raise RobotomError(f"a track with fewer than {MIN_FRAMES} reported positions cannot be smoothed")
        xy = track[i, seen[i], :2]
        for t in range(t1):
            w = half
            while True:
                near = np.abs(t_seen - t) <= w
                if near.sum() >= MIN_FRAMES:
                    break
                w *= 2
            s = (t_seen[near] - t).astype(np.float64)
            basis = np.stack([np.ones_like(s), s, s * s], axis=1)
            coef = np.linalg.lstsq(basis, xy[near], rcond=None)[0]  # value, velocity, curvature per axis
            out[i, t, :2] = coef[0]
            out[i, t, 2] = np.arctan2(coef[1, 1], coef[1, 0])
    return out


def step_headings(poses: np.ndarray, start_headings: np.ndarray, standstill: float = STANDSTILL) -> np.ndarray:
    """``poses`` ``(K, T + 1, 3)`` (a smoothed track) with each heading replaced by the direction of
    the step to the next position, or its opposite, whichever is nearer (as an angle) the heading
    of the step before, from ``start_headings`` ``(K,)`` at step 0; a step shorter than
    ``standstill`` cm keeps the heading before it, as does the last pose.

    A body that moves along its heading and turns by less than pi/2 per step gets its headings
    back exactly from exact positions, driving backwards included (``tests/test_smoothing.py``).
    """
    poses = np.asarray(poses, dtype=np.float64)
    start = np.asarray(start_headings, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[2] != 3 or start.shape != poses.shape[:1] or not standstill >= 0:
        raise RobotomError("step_headings needs (K, T + 1, 3) poses, K start headings and a standstill of at least 0")
    step = np.diff(poses[..., :2], axis=1)  # (K, T)
    moving = np.hypot(step[..., 0], step[..., 1]) > standstill
    direction = np.arctan2(step[..., 1], step[..., 0])
    out = poses.copy()
    heading = start.copy()
    out[:, 0, 2] = heading
    for t in range(1, poses.shape[1]):
        if t < step.shape[1]:
            d = direction[:, t]
            off = np.abs(np.angle(np.exp(1j * (d - heading))))  # |d - heading| wrapped to [0, pi]
            turned = np.where(off <= 0.5 * np.pi, d, np.angle(np.exp(1j * (d + np.pi))))
            heading = np.where(moving[:, t], turned, heading)
        out[:, t, 2] = heading
    return out
