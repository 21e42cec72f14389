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
"""

from __future__ import annotations

import numpy as np

from .errors import RobotomError
from .observation import seen_frames

#: steps on either side of each step that :func:`smooth_track` fits a quadratic to
HALF_WINDOW = 6
#: the fewest reported frames a window needs (it widens until it has them)
MIN_FRAMES = 4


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
