"""Predicting the actor: the models' trajectories, ensembles, the baseline.

* the models' paths come from :func:`robotom.rollout.rollout`;
* :func:`ensemble_mean` is the ensemble's prediction, the mean position of
  its members at every step, and :func:`ensemble_spread` its disagreement
  (mean distance of the members from that mean), the confidence estimate
  of Section 3.3;
* :func:`straight_line` is the model-free baseline of Section 3.4: the
  actor goes to the light in a straight line, at the mean speed the
  observer has seen it move, and stops there;
* :func:`prediction_error` is the mean Euclidean distance, over steps,
  between a predicted and the actual trajectory (cm); :func:`approach_error`
  the same over the *approach*, the steps until the actor first comes within
  :data:`APPROACH_RADIUS` of the light. After that, some actors circle or
  hop across the light chaotically (``report.json``'s
  ``actor.predictability``), and the approach is what luring an actor into a
  trap depends on.
"""

from __future__ import annotations

import numpy as np

from .worlds.base import Scene


def noise_floor(sigma: float) -> float:
    """The mean distance (cm) of the actor's own path from a track with Gaussian noise of ``sigma``
    cm on x and y: the mean of a Rayleigh distribution, ``sigma sqrt(pi / 2)``. A model of the
    actor's class follows such a track about that closely at best (one fitted to the noise itself
    comes a little under it), so a model's :func:`track_distance` over it says how far its search
    is from what the data allow without knowing the actor (README, "Search or information")."""
    return float(sigma) * float(np.sqrt(np.pi / 2.0))


def ensemble_mean(pred: np.ndarray) -> np.ndarray:
    """Mean (x, y) of members ``(M, K, T + 1, >=2)`` -> ``(K, T + 1, 2)``."""
    return pred[..., :2].mean(axis=0)


def ensemble_spread(pred: np.ndarray) -> np.ndarray:
    """Disagreement per scene: mean over steps and members of the distance to the mean."""
    mean = ensemble_mean(pred)
    return np.linalg.norm(pred[..., :2] - mean[None], axis=-1).mean(axis=(0, 2))


def mean_step_length(trajectories: np.ndarray, window: int = 1) -> float:
    """Mean distance per step over observed trajectories ``(K, T + 1, >=2)``.

    Frames a tracker did not report (NaN, :mod:`robotom.observation`) are
    skipped: a displacement between reported frames ``m`` steps apart
    counts as ``m`` steps. With ``window`` > 1 displacements are taken
    between reported frames at least ``window`` steps apart, so that
    tracking noise does not lengthen every step (the sum of noisy steps
    grows with the noise, a displacement over many steps hardly does).
    """
    trajectories = np.asarray(trajectories)
    seen = ~np.isnan(trajectories[..., 0])
    if seen.all() and window <= 1:
        steps = np.linalg.norm(np.diff(trajectories[..., :2], axis=-2), axis=-1)
        return float(steps.mean())
    length = frames = 0.0
    for k in range(trajectories.shape[0]):
        t = np.flatnonzero(seen[k])
        if window > 1 and t.size:
            keep = [t[0]]
            for i in t[1:]:
                if i - keep[-1] >= window:
                    keep.append(i)
            t = np.asarray(keep)
        if t.size > 1:
            length += float(np.linalg.norm(np.diff(trajectories[k, t, :2], axis=0), axis=-1).sum())
            frames += float(t[-1] - t[0])
    return length / frames if frames else 0.0


def straight_line(scene: Scene, steps: int, step_length: float) -> np.ndarray:
    """Straight-line estimation: ``(K, steps + 1, 2)`` towards each light."""
    start = scene.starts[:, :2]
    to_light = scene.lights - start
    dist = np.linalg.norm(to_light, axis=-1, keepdims=True)
    unit = to_light / np.maximum(dist, 1e-12)
    s = np.minimum(np.arange(steps + 1)[None, :] * step_length, dist)  # (K, T+1)
    return start[:, None, :] + s[..., None] * unit[:, None, :]


def prediction_error(pred: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """Per scene mean distance over steps, ``(..., K)``, between (x, y) paths."""
    return np.linalg.norm(pred[..., 1:, :2] - actual[..., 1:, :2], axis=-1).mean(axis=-1)


def track_distance(pred: np.ndarray, tracks: np.ndarray) -> np.ndarray:
    """Per trajectory mean distance ``(K,)`` between (x, y) paths ``(K, T + 1, >=2)`` and what a
    tracker reported ``(K, T + 1, >=2)``, over the reported positions after the start (frames the
    tracker did not report are NaN and skipped)."""
    seen = ~np.isnan(tracks[:, 1:, 0])
    d = np.linalg.norm(pred[:, 1:, :2] - np.nan_to_num(tracks[:, 1:, :2]), axis=-1)
    return (d * seen).sum(axis=1) / seen.sum(axis=1)


#: cm: the approach ends when the actor first comes this close to the light
APPROACH_RADIUS = 5.0


def approach_mask(actual: np.ndarray, lights: np.ndarray, radius: float = APPROACH_RADIUS) -> np.ndarray:
    """Steps 1..T of the approach ``(K, T)``: up to and including the first step within
    ``radius`` of the light (all of them for an actor that never gets that close)."""
    near = np.linalg.norm(actual[:, 1:, :2] - lights[:, None, :], axis=-1) <= radius  # (K, T)
    first = np.where(near.any(axis=1), near.argmax(axis=1), near.shape[1] - 1)
    return np.arange(near.shape[1])[None, :] <= first[:, None]


def approach_error(pred: np.ndarray, actual: np.ndarray, lights: np.ndarray, radius: float = APPROACH_RADIUS) -> np.ndarray:
    """Per scene mean distance ``(..., K)`` between (x, y) paths over the actor's approach
    (:func:`approach_mask`, taken from the actual path)."""
    mask = approach_mask(actual, lights, radius)
    d = np.linalg.norm(pred[..., 1:, :2] - actual[..., 1:, :2], axis=-1)
    return (d * mask).sum(axis=-1) / mask.sum(axis=-1)


def closest_approach(traj: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Smallest distance of each trajectory ``(..., K, T + 1, >=2)`` to its point ``(K, 2)``."""
    return np.linalg.norm(traj[..., :2] - points[:, None, :], axis=-1).min(axis=-1)
