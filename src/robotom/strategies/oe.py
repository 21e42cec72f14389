"""``oe``: output error, Levenberg-Marquardt on free-running positions against the track.

``lm`` fits one-step residuals: the model is put at every observed pose and
its next pose compared with the next observation. That is exact on exact
poses, but with a tracker's noise the model's *inputs* (the sensed light,
computed from a noisy pose) are noisy too, and the fit is biased (errors
in variables); without a heading it must guess one, and a learned actor
that drives backwards gets it wrong by pi.

``oe`` fits what the observer actually saw: every model is rolled out
free-running from the known start under each bank light (as the paper's
ES does), and the residuals are its positions minus the reported
positions, at the reported frames only (:mod:`robotom.observation`). With
Gaussian tracking noise that is the maximum-likelihood fit, and it needs no
heading and no frame between reports. Free-running fits of a whole path
have local minima where the ES strategies stall, so each fresh start (and
each restart) fits the output error over a horizon that grows with the
estimation phases it has done, from a tenth of the path in its first to
all of it from its fourth on (:data:`HORIZON_STAGES`). Each island is a race
of ``oe_starts`` random starts, halved after every phase (successive
halving: 32, 16, 8, 4, 2, then the best one), since which start reaches the
global optimum shows only as the horizon grows; the best start of the race
is the island's model meanwhile. (A warm start from ``lm``'s
one-step fit of the filled track was tried and is worse: from noisy
positions a few millimetres apart the inferred heading is noise.) Islands are
ranked and restarted as in ``lm``. A subclass may set :attr:`OEStrategy.race_ridge`:
the race's fits then add ``lam |w|^2`` over every parameter (:func:`ridge_weight`:
falling as the bank grows, 0 from :data:`RIDGE_UNTIL` trajectories on), and
its starts are still ranked by the bank distance alone. On exact poses ``lm`` is exact and
``oe`` is not needed (a chaotic actor makes the whole path's output error
a needle): the command line uses ``oe`` by default only when the
observation is not exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..lm import JacobianFn
from ..observation import seen_frames
from ..rollout import rollout
from ..tangents import rollout_jacobian
from .base import Bank, Problem, finite
from .lm import LMIsland, LMStrategy, exact_jacobians, iterate, random_starts

#: horizons (fractions of the path) of a fresh island's output-error stages
HORIZON_STAGES = (0.1, 0.25, 0.5, 1.0)
#: a strategy's ridge on the race (:attr:`OEStrategy.race_ridge`), relative to the actor's own output
#: error, is multiplied by this for every trajectory the bank holds beyond the first ...
RIDGE_DECAY = 0.5
#: ... and is 0 once the bank holds this many (the last phases fit the output error alone)
RIDGE_UNTIL = 9
#: cm: the tracking noise the ridge's strength was set at; under another known noise ``sigma`` the
#: ridge is scaled by ``(sigma / RIDGE_NOISE) ** 2``, as the actor's own output error is
RIDGE_NOISE = 0.5


def _targets(bank: Bank, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """The track's positions over steps ``1..horizon`` (0 where not reported) and the mask of
    reported frames, shaped to multiply residuals ``(P, K, horizon, 2)``."""
    obs = bank.traj[:, 1 : horizon + 1, :2]
    seen = seen_frames(obs)
    return np.where(seen[..., None], obs, 0.0), seen[None, ..., None].astype(np.float64)


def output_residual_fn(problem: Problem, bank: Bank, horizon: int) -> Callable[[np.ndarray], np.ndarray]:
    """Residuals ``(P, R)``: free-running positions minus the track's, over steps ``1..horizon``.

    Frames the tracker did not report give a residual of 0; a model that
    blows up gives NaN (its cost is then infinite).
    """
    world, layers = problem.world, problem.layers
    target, mask = _targets(bank, horizon)

    def residuals(params: np.ndarray) -> np.ndarray:
        pred = rollout(world, params, layers, bank.scene, horizon)[:, :, 1:, :2]
        with np.errstate(invalid="ignore"):  # inf times an unreported frame's 0: NaN, meant
            return ((pred - target) * mask).reshape(params.shape[0], -1)

    return residuals


def output_jacobian_fn(problem: Problem, bank: Bank, horizon: int) -> JacobianFn | None:
    """:func:`output_residual_fn`'s residuals with their exact Jacobian ``(P, R, N)``, from the
    rollout's forward mode (:mod:`robotom.tangents`); ``None`` where it takes differences."""
    if not exact_jacobians(problem):
        return None
    world, layers = problem.world, problem.layers
    target, mask = _targets(bank, horizon)

    def jacobian(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        got = rollout_jacobian(world, params, layers, bank.scene, horizon)
        assert got is not None  # exact_jacobians checked the world has kernels
        poses, jac = got
        n = params.shape[0]
        with np.errstate(invalid="ignore"):  # a model that blows up where nothing was reported: NaN, as above
            res = (poses[:, :, 1:, :2] - target) * mask
            jac = jac[:, :, 1:] * mask[..., None]
        return res.reshape(n, -1), jac.reshape(n, -1, jac.shape[-1])

    return jacobian


def ridge_weight(strength: float, bank: Bank, horizon: int, noise: float | None = None) -> float:
    """The ridge ``lam`` (cm^2 per unit weight^2) on a race's output-error fit over ``horizon`` steps
    of ``bank``: ``strength * RIDGE_DECAY ** (K - 1) * F / 200`` for a bank of ``K`` trajectories
    and ``F`` reported frames over the horizon, of all ``K`` trajectories, times
    ``(noise / RIDGE_NOISE) ** 2`` where the tracking ``noise`` (cm) is known; 0 from
    :data:`RIDGE_UNTIL` trajectories on.

    At 0.5 cm of tracking noise the actor's own output error costs about ``F / 2`` cm^2 (two
    residuals of variance 0.25 a frame), so a model whose weights have a norm of 10 pays
    ``strength * RIDGE_DECAY ** (K - 1)`` times that with ``K`` trajectories (``strength`` times in
    the first phase). ``F`` grows with ``K``, so it is this ratio that halves, not ``lam`` itself.
    The actor's own output error scales with the noise's variance, and so does the ridge, so that
    the ratio is the same under every known noise (without a known noise, that of 0.5 cm)."""
    k = len(bank)
    if strength == 0 or k >= RIDGE_UNTIL:
        return 0.0
    frames = float(_targets(bank, horizon)[1].sum())  # the frames the output error compares
    lam = float(strength) * RIDGE_DECAY ** (k - 1) * frames / 200.0
    return lam if noise is None else lam * (float(noise) / RIDGE_NOISE) ** 2


def with_ridge(residuals: Callable[[np.ndarray], np.ndarray], jacobian: JacobianFn | None,
               lam: float) -> tuple[Callable[[np.ndarray], np.ndarray], JacobianFn | None]:
    """``residuals`` and ``jacobian`` (``(P, R)``, ``(P, R, N)``) with ``sqrt(lam) * w`` appended for
    every parameter ``w``: the least-squares cost gains ``lam * |w|^2``."""
    root = float(np.sqrt(lam))

    def ridged(params: np.ndarray) -> np.ndarray:
        return np.concatenate([residuals(params), root * params], axis=1)

    if jacobian is None:
        return ridged, None
    jac_fn = jacobian

    def ridged_jacobian(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        res, jac = jac_fn(params)
        eye = np.broadcast_to(root * np.eye(params.shape[1]), (params.shape[0], params.shape[1], params.shape[1]))
        return np.concatenate([res, root * params], axis=1), np.concatenate([jac, eye], axis=1)

    return ridged, ridged_jacobian


@dataclass(frozen=True)
class OEIsland(LMIsland):
    """One island of ``oe``: the starts still in its race; ``weights`` is the best of them."""

    pool: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  #: (S, N_w) starts still racing
    pool_damping: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: (S,) their dampings


def racers(island: LMIsland) -> tuple[np.ndarray, np.ndarray]:
    """The starts still in an island's race and their dampings (the island's model alone once
    its race is over)."""
    if isinstance(island, OEIsland) and island.pool.shape[0]:
        return island.pool, island.pool_damping
    return island.weights[None], np.array([island.damping])


def race_size(starts: int, phases: int) -> int:
    """Starts left in an island's race after ``phases`` phases: halved each stage, at least 1."""
    return max(1, starts >> phases)


class OEStrategy(LMStrategy):
    name = "oe"
    kernels = ("rollout_jacobian",)
    description = "output error: Levenberg-Marquardt on free-running positions against the track, racing starts"
    #: the strength of a ridge on the race's weights (:func:`ridge_weight`; not ``LMConfig.ridge``,
    #: which keeps LM's normal equations invertible); 0: none
    race_ridge: float = 0.0

    def fits_headings(self, config: Any) -> bool:
        return False  # free-running positions against the track's, from starts of its own making

    def evaluations_per_unit(self, config: Any, n_weights: int) -> float:
        # the starts still racing, averaged over the run's phases (the early ones, on short
        # horizons, cost less per start; this only ranks runs for scheduling)
        racing = sum(race_size(config.oe_starts, p) for p in range(config.trajectories)) / config.trajectories
        return racing * super().evaluations_per_unit(config, n_weights)

    def init_island(self, problem: Problem, rng: np.random.Generator) -> OEIsland:
        w = random_starts(problem, rng, problem.config.oe_starts)
        damping = float(problem.config.lm.init_damping)
        return OEIsland(weights=w[0].copy(), damping=damping, pool=w, pool_damping=np.full(w.shape[0], damping))

    def estimate(
        self,
        problem: Problem,
        islands: Sequence[LMIsland],
        bank: Bank,
        budget: int,
        rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> list[LMIsland]:
        """``budget`` LM iterations of every start still racing in every island, over the horizon
        of the island's stage; then each race keeps its better half (no randomness inside)."""
        steps = bank.traj.shape[1] - 1
        starts = problem.config.oe_starts
        pools, dampings = zip(*(racers(s) for s in islands))
        owner = np.concatenate([np.full(p.shape[0], i) for i, p in enumerate(pools)])
        params, damping = np.concatenate(pools), np.concatenate(dampings)
        # each island's horizon grows with the phases it has done (:data:`HORIZON_STAGES`)
        stage = np.array([min(islands[i].phases, len(HORIZON_STAGES) - 1) for i in owner])
        fit = problem.distance(bank)
        f = np.full(params.shape[0], np.inf)
        traces: list[list[float]] = []  # per group: the best bank distance per trajectory, each iteration
        for j in np.unique(stage):
            idx = np.flatnonzero(stage == j)
            horizon = max(1, int(round(HORIZON_STAGES[j] * steps)))
            p, d = params[idx], damping[idx]
            traced: list[float] | None = [] if trace is not None else None  # bank distances only when traced
            if budget > 0:
                res, jac = output_residual_fn(problem, bank, horizon), output_jacobian_fn(problem, bank, horizon)
                lam = ridge_weight(self.race_ridge, bank, horizon, problem.config.track_noise)
                if lam > 0:  # the race ranks its starts by the bank distance all the same (iterate's f)
                    res, jac = with_ridge(res, jac, lam)
                p, d, f[idx] = iterate(problem, bank, p, d, res, budget, traced, jac)
            else:
                f[idx] = finite(fit(p))
            params[idx], damping[idx] = p, d
            if traced is not None:
                traces.append(traced)
        if trace is not None and traces:
            trace.extend(min(vals) for vals in zip(*traces))
        out = []
        for i, s in enumerate(islands):
            mine = np.flatnonzero(owner == i)
            order = mine[np.argsort(f[mine], kind="stable")]
            keep = order[: race_size(starts, s.phases + 1)] if s.pool.shape[0] > 1 else order[:1]
            best = order[0]
            out.append(OEIsland(params[best].copy(), float(damping[best]), float(f[best]), s.phases + 1,
                                pool=params[keep].copy() if keep.size > 1 else np.zeros((0, 0)),
                                pool_damping=damping[keep].copy() if keep.size > 1 else np.zeros(0)))
        return out

    def to_arrays(self, island: OEIsland) -> dict[str, np.ndarray]:
        return {**super().to_arrays(island), "pool": island.pool, "pool_damping": island.pool_damping}

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> OEIsland:
        base = super().from_arrays(arrays)
        pool = np.asarray(arrays.get("pool", np.zeros((0, 0))), dtype=np.float64)
        return OEIsland(base.weights, base.damping, base.fitness, base.phases,
                        pool=pool.reshape(-1, base.weights.size) if pool.size else np.zeros((0, 0)),
                        pool_damping=np.asarray(arrays.get("pool_damping", np.zeros(0)), dtype=np.float64))
