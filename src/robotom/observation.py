"""What the observer sees of the actor: the observation model.

The actor's world produces exact poses ``(K, T + 1, 3)`` (x, y in cm,
heading in rad) at every step. A real observer (a robot watching another,
a camera over an e-puck) sees less: positions with tracking noise, no
heading, a few frames a second. Every observation the observer gets passes
through :func:`observe_track`, which turns exact poses into such a *track*:

* ``position_noise``: Gaussian noise of this standard deviation (cm) on x
  and y of every reported frame;
* ``heading_noise``: the same on the heading (rad);
* ``positions_only``: no heading at all (the observer must infer it);
* ``frame_interval``: the tracker reports every this many seconds, a
  multiple of the world's step (``None``: every step).

A track has the shape of the poses; what the tracker did not report is
NaN (the heading when ``positions_only``, whole frames between reports).
Frame 0 is the start pose, which the observer knows exactly: it placed the
actor there. The noise is drawn from the generator passed in, in one fixed
order, so a seed gives the same track. The defaults are the exact,
every-step poses the paper's observer saw, and then the track is the poses
themselves.

Strategies that need a full pose at every step (``lm``'s one-step
residuals) use :func:`fill_track`, which infers what the track lacks; the
free-running distances (:func:`robotom.rollout.distance`) skip what was
not seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import RobotomError


#: cm: the smallest tracking noise other than none, and the largest (a Gaussian likelihood of a
#: noise under ``MIN_NOISE`` is all or nothing in floating point: :mod:`robotom.particles`)
MIN_NOISE = 1e-6
MAX_NOISE = 1e4


def noise_checked(value: float, name: str, zero: bool) -> None:
    """A one-line error unless ``value`` is a tracking noise in cm: ``MIN_NOISE`` to ``MAX_NOISE``,
    or 0 (none) where ``zero``."""
    ok = (not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
          and ((zero and value == 0) or MIN_NOISE <= value <= MAX_NOISE))
    if not ok:
        none = "0 (none) or " if zero else ""
        raise RobotomError(f"{name} must be {none}a number of cm from {MIN_NOISE:g} to {MAX_NOISE:g} (got {value!r})")


@dataclass(frozen=True)
class ObservationConfig:
    """How the observer sees the actor (see the module docstring); the defaults see everything exactly."""

    position_noise: float = 0.0  #: cm, standard deviation on x and y
    heading_noise: float = 0.0  #: rad, standard deviation on the heading
    positions_only: bool = False  #: no heading is reported
    frame_interval: float | None = None  #: s between reported frames (None: every step)

    def __post_init__(self) -> None:
        noise_checked(self.position_noise, "observation: position_noise", zero=True)
        v = self.heading_noise
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise RobotomError(f"observation: heading_noise must be a finite number at least 0 (got {v!r})")
        if not isinstance(self.positions_only, bool):
            raise RobotomError("observation: positions_only must be true or false")
        f = self.frame_interval
        if f is not None and (isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) or f <= 0):
            raise RobotomError(f"observation: frame_interval must be a positive number of seconds (got {f!r})")

    @property
    def exact(self) -> bool:
        """True if the observer sees every pose exactly (the paper's setting)."""
        return self == ObservationConfig()

    def stride(self, dt: float, steps: int) -> int:
        """Steps between reported frames, for a world of step ``dt`` s and ``steps`` steps."""
        if self.frame_interval is None:
            return 1
        ratio = self.frame_interval / dt
        m = int(round(ratio))
        if m < 1 or abs(ratio - m) > 1e-6 * max(1.0, ratio):
            raise RobotomError(
                f"--frame-interval {self.frame_interval:g} s is not a multiple of the world's step ({dt:g} s)"
            )
        if m > steps:
            raise RobotomError(
                f"--frame-interval {self.frame_interval:g} s is longer than a trajectory ({steps} steps of {dt:g} s)"
            )
        return m


def observe_track(poses: np.ndarray, config: ObservationConfig, dt: float, rng: np.random.Generator) -> np.ndarray:
    """The track a tracker reports of exact ``poses`` ``(K, T + 1, 3)``: same shape, NaN where not seen.

    Returns ``poses`` itself when ``config`` is exact (nothing drawn).
    """
    if config.exact:
        return poses
    poses = np.asarray(poses, dtype=np.float64)
    k, t1, _ = poses.shape
    track = poses.copy()
    # one draw of every noise term, in a fixed order, whatever is reported
    pos = rng.standard_normal((k, t1 - 1, 2))
    head = rng.standard_normal((k, t1 - 1))
    track[:, 1:, :2] += config.position_noise * pos
    if config.positions_only:
        track[:, 1:, 2] = np.nan
    else:
        track[:, 1:, 2] += config.heading_noise * head
    m = config.stride(dt, t1 - 1)
    if m > 1:
        seen = np.zeros(t1, dtype=bool)
        seen[::m] = True
        track[:, ~seen] = np.nan
    return track


def seen_frames(track: np.ndarray) -> np.ndarray:
    """``(K, T + 1)`` True where the track reports a position."""
    return np.isfinite(track[..., 0]) & np.isfinite(track[..., 1])


def fill_track(track: np.ndarray) -> np.ndarray:
    """Full poses inferred from a track: what a one-step method needs.

    Missing positions are interpolated linearly in time between reported
    frames (held after the last one); a missing heading is the direction
    of travel, ``atan2`` of the displacement to the next position (to the
    previous at the end). This is the naive inference: an actor driving
    backwards gets a heading wrong by pi. A complete track is returned as
    it is.
    """
    track = np.asarray(track, dtype=np.float64)
    if np.all(np.isfinite(track)):
        return track
    out = track.copy()
    k, t1, _ = out.shape
    t = np.arange(t1)
    seen = seen_frames(out)
    for i in range(k):
        s = seen[i]
        if not s.any():
            raise RobotomError("a track with no reported position")
        for c in (0, 1):
            out[i, :, c] = np.interp(t, t[s], out[i, s, c])
        missing = ~np.isfinite(out[i, :, 2])
        if missing.any():
            d = np.diff(out[i, :, :2], axis=0)
            forward = np.arctan2(d[:, 1], d[:, 0])
            head = np.concatenate([forward, forward[-1:]])
            out[i, missing, 2] = head[missing]
    return out
