"""Steps 2 and 3: observer learning with the Estimation-Exploration Algorithm.

Section 3.2 and 3.3, Figure 4. The observer keeps a *bank* of the actor's
trajectories and alternates:

* **estimation**: fit models (networks of the actor's world) whose
  trajectories, from the same start under the same light, match every
  trajectory in the bank. How is the strategy's business
  (:mod:`robotom.strategies`: the paper's ES, ES islands, CMA-ES, or the
  default, Levenberg-Marquardt on one-step residuals); each phase continues
  from the islands the last phase ended with, on the grown bank;
* **exploration**: evolve a placement (:mod:`robotom.placement`) that
  maximises the disagreement, by Euclidean distance of predicted positions,
  among the current best models; run the actor there and add that one
  trajectory to the bank (or, with ``exploration="random"``, place the light
  at random: the passive baseline).

After the last estimation phase the best ``n_models`` models (five in the
paper) are returned, best first. Islands are ranked by their bank distance
(``metric``, free-running by default, for every strategy). Only members
whose bank distance is within ``ensemble_tolerance`` (a ratio) of the best
one, or whose mean error per step on the bank is below ``ensemble_floor``
(cm), vote in exploration and prediction, so a stalled island neither
steers the next light nor spoils the ensemble, and models that all fit the
bank to a millimetre all vote.

The loop knows nothing of held-out errors, checkpoints or progress bars:
those are :class:`Hook` objects it calls (:class:`HeldoutHook`,
:class:`ProgressHook`, :class:`robotom.checkpoint.Checkpoint`). The
observer never reads the actor: it calls ``observe(scene)`` and gets poses
back. All randomness comes from the generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from .controller import Controller, layer_sizes, model_output
from .es import ESState, SelfAdaptiveES
from .observer_config import ObserverConfig
from .placement import decode, placement_dim, random_placements
from .prediction import ensemble_spread, prediction_error
from .progress import Progress
from .rollout import rollout
from .strategies import Bank, Problem
from .worlds.base import Scene, World

ObserveFn = Callable[[Scene], np.ndarray]


@dataclass(frozen=True)
class EEAResult:
    models: np.ndarray  #: (n_models, N_w), best first
    fitness: np.ndarray  #: their distance on the whole bank
    members: np.ndarray  #: indices of the models that form the ensemble
    layers: tuple[int, ...]
    placements: np.ndarray  #: (K, d) placements the observer chose
    scene: Scene  #: the bank's scenes
    trajectories: np.ndarray  #: the bank, (K, T + 1, 3)
    history: list[dict[str, Any]]  #: one entry per cycle
    trace: np.ndarray  #: best bank distance per trajectory, every budget unit
    cycle_best: np.ndarray  #: (cycles, N_w) the best model after each cycle
    #: how the models' class was chosen from the bank (:mod:`robotom.selection`, ``--model auto``); None: it was not
    selection: dict[str, Any] | None = None

    def controllers(self, world: str) -> list[Controller]:
        return [Controller(world, self.layers, m) for m in self.models]

    @property
    def ensemble(self) -> np.ndarray:
        """The ensemble members' parameters, best first."""
        return self.models[self.members]


@dataclass
class EEAState:
    """Everything EEA needs to continue after ``cycle`` completed cycles."""

    cycle: int
    u: np.ndarray  #: (K, d) placements so far
    scene: Scene
    traj: np.ndarray  #: (K, T + 1, 3) the bank
    islands: list[Any]  #: the strategy's island states
    history: list[dict[str, Any]]
    trace: list[float]
    cycle_best: list[np.ndarray]
    rng: np.random.Generator  #: the generator the loop draws from

    @property
    def bank(self) -> Bank:
        return Bank(self.scene, self.traj)


class Hook:
    """Something the EEA loop calls; every method is optional (no-op here)."""

    def resume(self, observer: "Observer") -> EEAState | None:
        """A state to continue from (a checkpoint), or None to start afresh."""
        return None

    def after_estimation(
        self, observer: "Observer", state: EEAState, models: np.ndarray, entry: dict[str, Any]
    ) -> None:
        """After each estimation phase; may add keys to the cycle's history ``entry``."""

    def after_cycle(self, observer: "Observer", state: EEAState) -> None:
        """After each completed cycle (the state is consistent: save it, report progress)."""


class HeldoutHook(Hook):
    """The best model's mean prediction error (cm) on held-out lights, per cycle (Figures 8 and 9).

    ``scene`` and ``actual`` (the actor's trajectories there) are never
    shown to the estimation.
    """

    def __init__(self, scene: Scene, actual: np.ndarray) -> None:
        self.scene, self.actual = scene, actual

    def after_estimation(self, observer: "Observer", state: EEAState, models: np.ndarray, entry: dict[str, Any]) -> None:
        pred = rollout(observer.world, models[:1], observer.layers, self.scene)[0]
        entry["heldout_best"] = float(prediction_error(pred, self.actual).mean())


class ProgressHook(Hook):
    """``progress("observer", cycles done, cycles)`` after every cycle."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress

    def after_cycle(self, observer: "Observer", state: EEAState) -> None:
        self.progress("observer", state.cycle, observer.config.trajectories)


def ensemble_members(fitness: np.ndarray, tolerance: float | None, floor: float = 0.0) -> np.ndarray:
    """Indices of models (sorted best first) within ``tolerance`` x the best distance.

    Models with a distance at most ``floor`` are members too; ``tolerance``
    None makes every model a member.
    """
    if tolerance is None:
        return np.arange(fitness.size)
    return np.flatnonzero((fitness <= tolerance * fitness[0] + 1e-12) | (fitness <= floor))


class Observer:
    """EEA over a world with one strategy; holds static configuration only."""

    def __init__(self, world: World, config: ObserverConfig = ObserverConfig()) -> None:
        self.world = world
        self.config = config
        self.strategy = config.search
        self.layers = layer_sizes(world.n_inputs, config.hidden, world.n_outputs, model_output(config.model))
        self.problem = Problem(world, self.layers, config)
        self.explore_es = SelfAdaptiveES(placement_dim(world), config.explore_es)

    # -- estimation ---------------------------------------------------------
    def init_island(self, rng: np.random.Generator) -> Any:
        return self.strategy.init_island(self.problem, rng)

    def estimate(
        self,
        islands: Sequence[Any],
        bank: Bank,
        rng: np.random.Generator,
        trace: list[float] | None = None,
        budget: int | None = None,
    ) -> list[Any]:
        """One estimation phase of every island (``budget``: the config's per-cycle budget)."""
        budget = self.config.budget_per_cycle() if budget is None else budget
        return self.strategy.estimate(self.problem, islands, bank, budget, rng, trace)

    def top_models(self, islands: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
        """The best ``n_models`` models and their bank distances, best first.

        First the best of each island, then the next best of all, so one
        population (the paper) gives its top ``n_models``.
        """
        cands = [self.strategy.candidates(s) for s in islands]
        weights = np.concatenate([w for w, _ in cands])
        fitness = np.concatenate([f for _, f in cands])
        offsets = np.cumsum([0] + [f.size for _, f in cands])
        leaders = [int(offsets[i]) + int(np.argmin(f)) for i, (_, f) in enumerate(cands)]
        leaders.sort(key=lambda j: (fitness[j], j))
        lead = set(leaders)
        rest = [j for j in np.argsort(fitness, kind="stable") if j not in lead]
        chosen = np.array((leaders + rest)[: self.config.n_models])
        chosen = chosen[np.argsort(fitness[chosen], kind="stable")]
        return weights[chosen], fitness[chosen]

    def restart(self, islands: Sequence[Any], rng: np.random.Generator) -> tuple[list[Any], int]:
        """Start afresh the islands much worse than the best (restarting strategies)."""
        if not self.strategy.restarts:
            return list(islands), 0
        best_of = [float(self.strategy.candidates(s)[1].min()) for s in islands]
        best = min(best_of)
        out, n = [], 0
        for s, b in zip(islands, best_of):
            if b > self.config.restart_ratio * best:
                out.append(self.init_island(rng))
                n += 1
            else:
                out.append(s)
        return out, n

    def members(self, fitness: np.ndarray, n_scenes: int) -> np.ndarray:
        """The ensemble among models ranked by ``fitness`` on a bank of ``n_scenes``."""
        c = self.config
        return ensemble_members(fitness, c.ensemble_tolerance, c.ensemble_floor * n_scenes * self.world.steps)

    # -- exploration --------------------------------------------------------
    def disagreement(self, models: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Disagreement of ``models`` at placements ``u``: mean distance to their mean (cm)."""
        pred = rollout(self.world, models, self.layers, decode(self.world, u))
        return ensemble_spread(pred)

    def explore(self, models: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """The placement that makes ``models`` disagree most (Section 3.3)."""
        c = self.config
        if c.exploration == "random":
            u = random_placements(self.world, 1, rng)
            return u[0], float(self.disagreement(models, u)[0])
        pop = c.explore_es.population
        w = random_placements(self.world, pop, rng)
        state = ESState(weights=w, sigmas=np.full_like(w, c.explore_es.init_sigma), fitness=np.full(pop, np.inf))
        state = self.explore_es.run(state, lambda u: -self.disagreement(models, u), c.explore_generations, rng)
        return state.best.copy(), float(-state.fitness.min())

    def next_scene(self, st: "EEAState", models: np.ndarray, rng: np.random.Generator) -> tuple[Scene, np.ndarray, float]:
        """The next experiment: its scene, its placement and the models' disagreement there."""
        u, dis = self.explore(models, rng)
        return decode(self.world, u[None]), u, dis

    # -- the loop -----------------------------------------------------------
    def start(self, observe: ObserveFn, rng: np.random.Generator) -> EEAState:
        """Cycle 0: a random first light (no models yet), its trajectory, fresh islands."""
        u = random_placements(self.world, 1, rng)
        scene = decode(self.world, u)
        islands = [self.init_island(rng) for _ in range(self.config.n_islands())]
        return EEAState(0, u, scene, observe(scene), islands, [], [], [], rng)

    def cycle(self, st: EEAState, observe: ObserveFn, hooks: Sequence[Hook] = ()) -> None:
        """One EEA cycle on ``st`` (in place): estimation, then (but after the last) exploration."""
        c, rng = self.config, st.rng
        per_cycle = c.budget_per_cycle()
        st.islands = self.estimate(st.islands, st.bank, rng, st.trace, per_cycle)
        models, fitness = self.top_models(st.islands)
        st.cycle_best.append(models[0].copy())
        voters = models[self.members(fitness, len(st.scene))]
        entry: dict[str, Any] = {
            "trajectories": len(st.scene),
            self.strategy.budget_unit: (st.cycle + 1) * per_cycle,  # budget spent so far
            "best_distance": float(fitness[0]),
        }
        for hook in hooks:
            hook.after_estimation(self, st, models, entry)
        if st.cycle < c.trajectories - 1:
            if self.grows(st):
                # A lone voter cannot disagree with itself: then all models vote.
                new_scene, new_u, dis = self.next_scene(st, voters if len(voters) > 1 else models, rng)
                st.traj = np.concatenate([st.traj, observe(new_scene)])
                st.scene = st.scene.concat(new_scene)
                st.u = np.concatenate([st.u, new_u[None]])
                entry["disagreement"] = dis
            st.islands, entry["restarts"] = self.restart(st.islands, rng)
        st.history.append(entry)
        st.cycle += 1
        for hook in hooks:
            hook.after_cycle(self, st)

    def grows(self, st: EEAState) -> bool:
        """Whether the bank takes another trajectory after this cycle's estimation (EEA: after
        every cycle but the last)."""
        return True

    def result(self, st: EEAState) -> EEAResult:
        models, fitness = self.top_models(st.islands)
        return EEAResult(
            models=models.copy(),
            fitness=fitness.copy(),
            members=self.members(fitness, len(st.scene)),
            layers=self.layers,
            placements=st.u,
            scene=st.scene,
            trajectories=st.traj,
            history=st.history,
            trace=np.asarray(st.trace),
            cycle_best=np.asarray(st.cycle_best),
        )

    def run(self, observe: ObserveFn, rng: np.random.Generator, hooks: Sequence[Hook] = ()) -> EEAResult:
        """Run EEA against the actor behind ``observe``; see the module docstring.

        A hook that can ``resume`` (a checkpoint) supplies the state to
        continue from, with its own generator; otherwise the loop starts
        afresh and draws from ``rng``.
        """
        st = next((s for s in (h.resume(self) for h in hooks) if s is not None), None)
        if st is None:
            st = self.start(observe, rng)
        while st.cycle < self.config.trajectories:
            self.cycle(st, observe, hooks)
        return self.result(st)


class Replay(Observer):
    """Estimation only, on trajectories recorded elsewhere (``robotom fit``).

    The bank grows by one recorded trajectory per cycle, in the order
    given, so the fit follows the same schedule and budget as EEA's
    estimation (the strategies' horizons and restarts included); nothing is
    chosen, and each cycle's history records the models' disagreement on the
    trajectory that comes next. Placements are NaN: the scenes are given.
    A file with fewer trajectories than EEA's cycles (``config.trajectories``)
    gets EEA's number of estimation phases all the same: after its last
    trajectory the remaining phases refit the whole bank, so that one long
    recording is fitted with the budget of a run, not of its first cycle.
    """

    def __init__(self, world: World, config: ObserverConfig, scene: Scene, tracks: np.ndarray) -> None:
        import dataclasses

        super().__init__(world, dataclasses.replace(config, trajectories=max(len(scene), config.trajectories)))
        self.scene, self.tracks = scene, tracks

    def grows(self, st: "EEAState") -> bool:
        return len(st.scene) < len(self.scene)

    def _track(self, k: int) -> np.ndarray:
        return self.tracks[k : k + 1]

    def start(self, observe: ObserveFn, rng: np.random.Generator) -> "EEAState":
        islands = [self.init_island(rng) for _ in range(self.config.n_islands())]
        u = np.full((1, placement_dim(self.world)), np.nan)
        return EEAState(0, u, self.scene.subset([0]), self._track(0), islands, [], [], [], rng)

    def next_scene(self, st: "EEAState", models: np.ndarray, rng: np.random.Generator) -> tuple[Scene, np.ndarray, float]:
        nxt = self.scene.subset([len(st.scene)])
        dis = float(ensemble_spread(rollout(self.world, models, self.layers, nxt))[0])
        return nxt, np.full(placement_dim(self.world), np.nan), dis

    def fit(self, rng: np.random.Generator, hooks: Sequence[Hook] = ()) -> EEAResult:
        """Fit the models to all the recorded tracks; see the class docstring."""
        served = [1]  # the start took track 0; each cycle's observe asks for the next one

        def observe(scene: Scene) -> np.ndarray:
            k = served[0]
            served[0] += 1
            return self._track(k)

        return self.run(observe, rng, hooks)
