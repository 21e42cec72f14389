"""Steps 2 and 3: observer learning with the Estimation-Exploration Algorithm.

Section 3.2 and 3.3, Figure 4. The observer keeps a *bank* of the actor's
trajectories and alternates:

* **estimation**: evolve models (networks of the actor's world) whose
  trajectories, from the same start under the same light, match every
  trajectory in the bank; fitness is the trajectory distance of
  :mod:`robotom.rollout` (``"delta"``: per-step dx, dy as in Figure 3, or
  ``"position"``). Each phase starts from the population the last phase
  ended with, re-scored on the grown bank;
* **exploration**: evolve a placement (:mod:`robotom.placement`) that
  maximises the disagreement, by Euclidean distance of predicted positions,
  among the current best models; run the actor there and add that one
  trajectory to the bank (or, with ``exploration="random"``, place the light
  at random: the passive baseline).

After the last estimation phase the best ``n_models`` models (five in the
paper) are returned, best first.

**Strategies** (issue "An observer that does not stall"). ``"paper"`` is the
algorithm as published: one population of 20, and the ensemble is its top
five. Measured on the car world, that single population stalls in about
half of the runs (its models circle near the actor's paths and more
generations do not rescue them), and its top five are near-copies of one
model. ``"islands"`` runs ``islands`` independent populations of the same
ES on the same bank (each phase evaluates all of them in one kernel call);
the ensemble is the best model of each island, genuinely different models.
``"restarts"`` does the same and, after each estimation phase, starts an
island afresh when its best is worse than ``restart_ratio`` times the best
island's. ``"cmaes"`` runs CMA-ES islands through pycma (an optional
extra, :mod:`robotom.cmaes`). ``"lm"``, the default, leaves evolution for
the prediction-error method of system identification: each island is one
random start that Levenberg-Marquardt (:mod:`robotom.lm`) fits to the
bank's *one-step* residuals, the model put at every observed pose and its
next pose compared with the actor's (:func:`robotom.rollout.onestep_residuals`);
islands far behind the best are restarted as in ``"restarts"``. Errors do
not compound along a path there, so the landscape has none of the
stand-still and circling traps that stall the free-run fits.

Islands are ranked by their bank distance (``metric``, free-running by
default, for every strategy). Only members whose bank distance is within
``ensemble_tolerance`` (a ratio) of the best one, or whose mean error per
step on the bank is below ``ensemble_floor`` (cm), vote in exploration and
prediction, so a stalled island neither steers the next light nor spoils
the ensemble, and models that all fit the bank to a millimetre all vote.

The observer never reads the actor: it calls ``observe(scene)`` and gets
poses back. All randomness comes from the generator passed in.
"""

from __future__ import annotations

import dataclasses
import io
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import cmaes
from .cmaes import CMAConfig
from .controller import Controller, layer_sizes, n_params
from .errors import RobotomError
from .es import ESConfig, ESState, SelfAdaptiveES, state_from_arrays, state_to_arrays
from .io import atomic_write_bytes
from .lm import LMConfig, lm_iterate
from .placement import decode, placement_dim, random_placements
from .prediction import ensemble_spread, prediction_error
from .rollout import ALL_METRICS, bank_distance, onestep_residuals, rollout
from .worlds.base import Scene, World
from .progress import Progress

ObserveFn = Callable[[Scene], np.ndarray]

EXPLORATIONS = ("eea", "random")
STRATEGIES = ("paper", "islands", "restarts", "lm", "cmaes")
#: strategies that start an island afresh when it falls far behind the best
RESTARTING = ("restarts", "lm", "cmaes")


#: the observer's ES for the strategies other than "paper": the Section 3.1
#: operator with a larger initial step size (0.5 instead of 0.05), since the
#: actors' weights grow far beyond the initial range (see the README's study)
ROBUST_ES = ESConfig(init_sigma=0.5)


@dataclass(frozen=True)
class ObserverConfig:
    """Observer learning and EEA (Sections 3.2-3.3); defaults: the robust strategy.

    :func:`strategy_preset` gives the paper's settings.
    """

    es: ESConfig = ROBUST_ES
    hidden: tuple[int, ...] = (4,)  #: the models' hidden layers
    metric: str = "position"  #: "delta" (Figure 3, per-step dx, dy) or "position"
    generations: int = 3000  #: estimation generations in all, split over the cycles
    trajectories: int = 12  #: trajectories in the bank at the end (EEA cycles)
    n_models: int = 5  #: models returned (the paper's ensemble of five)
    exploration: str = "eea"  #: "eea" (disagreement) or "random" (passive baseline)
    explore_es: ESConfig = field(default_factory=lambda: ESConfig(population=20, init_sigma=0.1))
    explore_generations: int = 20
    strategy: str = "lm"  #: "lm", "paper", "islands", "restarts" or "cmaes" (module docstring)
    islands: int = 5  #: independent populations ("islands", "restarts")
    restart_ratio: float = 3.0  #: "restarts": restart an island this much worse than the best
    #: members within this ratio of the best model's bank distance form the
    #: ensemble; None: all n_models (the paper's plain ensemble of five)
    ensemble_tolerance: float | None = 2.0
    #: cm: a model whose mean bank distance per step is below this always
    #: joins the ensemble (ratios mean little when the best fits exactly)
    ensemble_floor: float = 0.1
    lm: LMConfig = LMConfig()  #: "lm": the Levenberg-Marquardt settings
    lm_iterations: int = 40  #: "lm": iterations per estimation phase
    cma: CMAConfig = CMAConfig()  #: "cmaes": the CMA-ES settings

    def n_islands(self) -> int:
        return 1 if self.strategy == "paper" else self.islands

    def island_size(self) -> int:
        """Models per island: one start for "lm", an ES population otherwise."""
        if self.strategy == "lm":
            return 1
        return self.cma.popsize if self.strategy == "cmaes" else self.es.population

    def validate(self) -> None:
        if self.metric not in ALL_METRICS:
            raise RobotomError(f"unknown metric {self.metric!r} (known: {', '.join(ALL_METRICS)})")
        if self.exploration not in EXPLORATIONS:
            raise RobotomError(f"unknown exploration {self.exploration!r} (known: eea, random)")
        if self.trajectories < 1:
            raise RobotomError("trajectories must be at least 1")
        if self.generations < self.trajectories:
            raise RobotomError("generations must be at least the number of trajectories")
        if not 1 <= self.n_models <= self.island_size() * self.n_islands():
            raise RobotomError("n_models must be between 1 and the number of individuals")
        if self.strategy not in STRATEGIES:
            raise RobotomError(f"unknown strategy {self.strategy!r} (known: {', '.join(STRATEGIES)})")
        if self.islands < 1:
            raise RobotomError("islands must be at least 1")
        if self.lm_iterations < 1:
            raise RobotomError("lm_iterations must be at least 1")
        if self.strategy == "cmaes":
            cmaes.require()  # fail before any work when pycma is missing

    def generations_per_cycle(self) -> int:
        """ES generations (for "lm": LM iterations) per estimation phase."""
        if self.strategy == "lm":
            return self.lm_iterations
        return self.generations // self.trajectories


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
    trace: np.ndarray  #: best bank distance per trajectory, every generation
    cycle_best: np.ndarray  #: (cycles, N_w) the best model after each cycle

    def controllers(self, world: str) -> list[Controller]:
        return [Controller(world, self.layers, m) for m in self.models]

    @property
    def ensemble(self) -> np.ndarray:
        """The ensemble members' parameters, best first."""
        return self.models[self.members]


def ensemble_members(fitness: np.ndarray, tolerance: float | None, floor: float = 0.0) -> np.ndarray:
    """Indices of models (sorted best first) within ``tolerance`` x the best distance.

    Models with a distance at most ``floor`` are members too; ``tolerance``
    None makes every model a member.
    """
    if tolerance is None:
        return np.arange(fitness.size)
    return np.flatnonzero((fitness <= tolerance * fitness[0] + 1e-12) | (fitness <= floor))


class Observer:
    """EEA over a world; holds static configuration only."""

    def __init__(self, world: World, config: ObserverConfig = ObserverConfig()) -> None:
        config.validate()
        self.world = world
        self.config = config
        self.layers = layer_sizes(world.n_inputs, config.hidden, world.n_outputs)
        self.es = SelfAdaptiveES(n_params(self.layers), config.es)
        self.explore_es = SelfAdaptiveES(placement_dim(world), config.explore_es)
        self.metric = config.metric

    # -- estimation ---------------------------------------------------------
    def bank_fitness(self, scene: Scene, traj: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        def fitness(params: np.ndarray) -> np.ndarray:
            return bank_distance(self.world, params, self.layers, scene, traj, self.metric)

        return fitness

    def init_island(self, rng: np.random.Generator) -> ESState:
        """A fresh island: an ES population, for "lm" one random start, for
        "cmaes" a random start and the initial step size.

        Every island is an :class:`ESState`, so ranking, restarts and
        checkpoints treat all strategies alike: an "lm" island is a
        population of one with its damping in ``sigmas``, a "cmaes" island
        holds its best models and its step size there.
        """
        if self.config.strategy == "cmaes":  # a start and a step size; sigmas holds the latter
            c = self.config.cma
            w = np.tile(cmaes.random_start(self.es.n_weights, c, rng), (c.popsize, 1))
            return ESState(weights=w, sigmas=np.full((c.popsize, 1), c.sigma0), fitness=np.full(c.popsize, np.inf))
        if self.config.strategy != "lm":
            return self.es.init(rng)
        c = self.config.lm
        w = rng.uniform(-c.init_range, c.init_range, size=(1, self.es.n_weights))
        return ESState(weights=w, sigmas=np.full((1, 1), c.init_damping), fitness=np.full(1, np.inf))

    def estimate_lm(
        self, states: list[ESState], scene: Scene, traj: np.ndarray, trace: list[float] | None = None
    ) -> list[ESState]:
        """One "lm" phase: ``lm_iterations`` LM iterations of every island on the bank.

        LM minimises the squared one-step residuals; islands are ranked by
        the bank distance of ``metric`` (free-running, by default).
        """
        k = len(scene)
        fit = self.bank_fitness(scene, traj)

        def residuals(params: np.ndarray) -> np.ndarray:
            return onestep_residuals(self.world, params, self.layers, scene, traj).reshape(params.shape[0], -1)

        last: list[np.ndarray] = []  # the bank distances after the latest iteration

        def record(params: np.ndarray, _cost: np.ndarray) -> None:
            if trace is not None:
                last[:] = [fit(params)]
                trace.append(float(np.nan_to_num(last[0], nan=np.inf).min()) / k)

        params, damping, _ = lm_iterate(
            np.concatenate([s.weights for s in states]),
            np.array([float(s.sigmas[0, 0]) for s in states]),
            residuals,
            self.config.lm_iterations,
            self.config.lm,
            record,
        )
        f = last[0] if last else fit(params)
        f = np.where(np.isnan(f), np.inf, f)
        return [
            ESState(weights=params[i : i + 1], sigmas=np.full((1, 1), damping[i]), fitness=f[i : i + 1], generation=s.generation + 1)
            for i, s in enumerate(states)
        ]

    def estimate(
        self,
        states: list[ESState],
        scene: Scene,
        traj: np.ndarray,
        generations: int,
        rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> list[ESState]:
        """One estimation phase: every island, re-scored on the bank, then evolved.

        All islands' candidates go through the kernel in one batch.
        """
        if self.config.strategy == "lm":
            return self.estimate_lm(states, scene, traj, trace)
        if self.config.strategy == "cmaes":
            return self.estimate_cma(states, scene, traj, generations, rng, trace)
        fit = self.bank_fitness(scene, traj)
        n = len(states)
        scores = np.split(fit(np.concatenate([s.weights for s in states])), n)
        states = [replace(s, fitness=np.where(np.isnan(f), np.inf, f)) for s, f in zip(states, scores)]
        k = len(scene)
        for _ in range(generations):
            offspring = [self.es.ask(s, rng) for s in states]
            scores = np.split(fit(np.concatenate([o.weights for o in offspring])), n)
            states = [self.es.tell(s, o, f) for s, o, f in zip(states, offspring, scores)]
            if trace is not None:
                trace.append(min(float(s.fitness.min()) for s in states) / k)
        return states

    def estimate_cma(
        self,
        states: list[ESState],
        scene: Scene,
        traj: np.ndarray,
        generations: int,
        rng: np.random.Generator,
        trace: list[float] | None = None,
    ) -> list[ESState]:
        """One "cmaes" phase: every island's CMA-ES, all candidates in one kernel call.

        An island keeps, as its ``weights``, the best ``popsize`` models it
        has sampled (re-scored on the grown bank at the start of a phase);
        the phase's CMA-ES starts at the best of them (see :mod:`robotom.cmaes`).
        """
        fit = self.bank_fitness(scene, traj)
        c, n, k = self.config.cma, len(states), len(scene)
        pop = c.popsize
        elite_w = [s.weights for s in states]
        elite_f = [np.where(np.isnan(f), np.inf, f) for f in np.split(fit(np.concatenate(elite_w)), n)]
        opt = [cmaes.new_es(w[int(np.argmin(f))], float(s.sigmas[0, 0]), pop, rng) for w, f, s in zip(elite_w, elite_f, states)]
        for _ in range(generations):
            for i in range(n):
                if cmaes.stopped(opt[i]):
                    opt[i] = cmaes.new_es(cmaes.random_start(self.es.n_weights, c, rng), c.sigma0, pop, rng)
            xs = [cmaes.ask(o) for o in opt]
            scores = np.split(fit(np.concatenate(xs)), n)
            for i in range(n):
                f = np.where(np.isnan(scores[i]), np.inf, scores[i])
                cmaes.tell(opt[i], xs[i], f)
                allw = np.concatenate([elite_w[i], xs[i]])
                allf = np.concatenate([elite_f[i], f])
                keep = np.argsort(allf, kind="stable")[:pop]
                elite_w[i], elite_f[i] = allw[keep], allf[keep]
            if trace is not None:
                trace.append(min(float(f.min()) for f in elite_f) / k)
        return [
            ESState(elite_w[i], np.full((pop, 1), float(opt[i].sigma)), elite_f[i], states[i].generation + generations)
            for i in range(n)
        ]

    def top_models(self, states: list[ESState]) -> tuple[np.ndarray, np.ndarray]:
        """The best ``n_models`` models and their bank distances, best first.

        First the best of each island, then the next best of all, so one
        population (the paper) gives its top ``n_models``.
        """
        weights = np.concatenate([s.weights for s in states])
        fitness = np.concatenate([s.fitness for s in states])
        pop = states[0].weights.shape[0]
        leaders = [i * pop + int(np.argmin(s.fitness)) for i, s in enumerate(states)]
        leaders.sort(key=lambda j: (fitness[j], j))
        rest = [j for j in np.argsort(fitness, kind="stable") if j not in set(leaders)]
        chosen = np.array((leaders + rest)[: self.config.n_models])
        order = np.argsort(fitness[chosen], kind="stable")
        chosen = chosen[order]
        return weights[chosen], fitness[chosen]

    def restart(self, states: list[ESState], rng: np.random.Generator) -> tuple[list[ESState], int]:
        """Start afresh the islands much worse than the best ("restarts")."""
        if self.config.strategy not in RESTARTING:
            return states, 0
        best = min(float(s.fitness.min()) for s in states)
        out, n = [], 0
        for s in states:
            if float(s.fitness.min()) > self.config.restart_ratio * best:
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
        es = self.explore_es
        pop = c.explore_es.population
        w = random_placements(self.world, pop, rng)
        state = ESState(weights=w, sigmas=np.full_like(w, c.explore_es.init_sigma), fitness=np.full(pop, np.inf))
        state = es.run(state, lambda u: -self.disagreement(models, u), c.explore_generations, rng)
        return state.best.copy(), float(-state.fitness.min())

    # -- the loop -----------------------------------------------------------
    def run(
        self,
        observe: ObserveFn,
        rng: np.random.Generator,
        progress: Progress | None = None,
        heldout: tuple[Scene, np.ndarray] | None = None,
        checkpoint: str | Path | None = None,
    ) -> EEAResult:
        """Run EEA against the actor behind ``observe``; see the module docstring.

        ``heldout`` (scenes and the actor's trajectories there, never shown
        to the estimation) only feeds the per-cycle history (Figure 8/9 data).
        With ``checkpoint``, the whole state (bank, populations, generator)
        is saved there atomically after every cycle, and a run that finds a
        checkpoint resumes from it: a killed run, resumed, ends with the same
        result as an uninterrupted one.
        """
        c = self.config
        per_cycle = c.generations_per_cycle()
        st = load_checkpoint(checkpoint, self, rng) if checkpoint is not None else None
        if st is None:
            u = random_placements(self.world, 1, rng)  # the first light: no models yet
            scene = decode(self.world, u)
            st = EEAState(0, u, scene, observe(scene), [self.init_island(rng) for _ in range(c.n_islands())], [], [], [])
        while st.cycle < c.trajectories:
            st.islands = self.estimate(st.islands, st.scene, st.traj, per_cycle, rng, st.trace)
            models, fitness = self.top_models(st.islands)
            st.cycle_best.append(models[0].copy())
            voters = models[self.members(fitness, len(st.scene))]
            entry: dict[str, Any] = {
                "trajectories": len(st.scene),
                # ES generations, or for "lm" LM iterations, done so far
                ("iteration" if c.strategy == "lm" else "generation"): (st.cycle + 1) * per_cycle,
                "best_distance": float(fitness[0]),
            }
            if heldout is not None:
                pred = rollout(self.world, models[:1], self.layers, heldout[0])[0]
                entry["heldout_best"] = float(prediction_error(pred, heldout[1]).mean())
            if st.cycle < c.trajectories - 1:
                # A lone voter cannot disagree with itself: then all models vote.
                new_u, dis = self.explore(voters if len(voters) > 1 else models, rng)
                new_scene = decode(self.world, new_u[None])
                st.traj = np.concatenate([st.traj, observe(new_scene)])
                st.scene = st.scene.concat(new_scene)
                st.u = np.concatenate([st.u, new_u[None]])
                entry["disagreement"] = dis
                st.islands, entry["restarts"] = self.restart(st.islands, rng)
            st.history.append(entry)
            st.cycle += 1
            if checkpoint is not None:
                save_checkpoint(checkpoint, st, self, rng)
            if progress is not None:
                progress("observer", st.cycle, c.trajectories)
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


@dataclass
class EEAState:
    """Everything EEA needs to continue after ``cycle`` completed cycles."""

    cycle: int
    u: np.ndarray
    scene: Scene
    traj: np.ndarray
    islands: list[ESState]
    history: list[dict[str, Any]]
    trace: list[float]
    cycle_best: list[np.ndarray]


def _fingerprint(observer: Observer) -> str:
    return json.dumps(
        {"world": observer.world.describe(), "config": dataclasses.asdict(observer.config)}, sort_keys=True, default=str
    )


def save_checkpoint(path: str | Path, st: EEAState, observer: Observer, rng: np.random.Generator) -> None:
    """Write the EEA state and the generator's state atomically (``.npz``, no pickle)."""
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
        "meta": np.asarray(json.dumps({"history": st.history, "rng": rng.bit_generator.state, "fingerprint": _fingerprint(observer)})),
    }
    for i, s in enumerate(st.islands):
        arrays.update(state_to_arrays(s, f"island{i}_"))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | Path, observer: Observer, rng: np.random.Generator) -> EEAState | None:
    """The state saved at ``path`` (and ``rng`` set to its saved state), or None if absent."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        meta = json.loads(str(a["meta"]))
    except (OSError, ValueError, KeyError) as exc:
        raise RobotomError(f"checkpoint {path} is unreadable ({exc}); delete it to start afresh") from None
    if meta["fingerprint"] != _fingerprint(observer):
        raise RobotomError(f"checkpoint {path} was made with another world or configuration; delete it to start afresh")
    rng.bit_generator.state = meta["rng"]
    n = int(a["n_islands"])
    return EEAState(
        cycle=int(a["cycle"]),
        u=a["u"],
        scene=Scene(a["lights"], a["traps"], a["starts"]),
        traj=a["traj"],
        islands=[state_from_arrays(a, f"island{i}_") for i in range(n)],
        history=meta["history"],
        trace=list(a["trace"]),
        cycle_best=list(a["cycle_best"]),
    )


def strategy_preset(name: str) -> dict[str, Any]:
    """ObserverConfig fields that make up strategy ``name``.

    ``"paper"`` is Section 3.1-3.3 as published: one population, initial
    step size 0.05, the plain ensemble of the top five. The others use
    :data:`ROBUST_ES` and the fitness-gated ensemble.
    """
    if name == "paper":
        return {"strategy": "paper", "es": ESConfig(), "ensemble_tolerance": None}
    if name in STRATEGIES:
        return {"strategy": name, "es": ROBUST_ES, "ensemble_tolerance": 2.0}
    raise RobotomError(f"unknown strategy {name!r} (known: {', '.join(STRATEGIES)})")


def with_overrides(config: ObserverConfig, **kw: Any) -> ObserverConfig:
    """``config`` with the given fields replaced (``None`` values ignored)."""
    return replace(config, **{k: v for k, v in kw.items() if v is not None})
