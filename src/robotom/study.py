"""How reliably does the observer identify an actor? Runs over many seeds.

For every seed and every variant (strategy x metric x exploration), the
observer runs EEA against the actor (either one fixed actor, or, by
default, the actor that ``robotom run --seed S`` would learn) and the study
records:

* the held-out prediction error of the best model and of the ensemble (cm)
  and its ratio to the actor's path extent; a run *succeeds* when the best
  model's ratio is at most ``threshold`` (10 % by default);
* the same over the actor's approach to the light only (until it first
  comes within 5 cm of it, :func:`robotom.prediction.approach_error`);
* the exploitation errors of the three strategies and the ToM/SLE ratios,
  beside the oracle (the actor itself as the model) and the model-free
  baseline (:mod:`robotom.exploitation`), and ToM's gap to the oracle;
* the rank correlation between the ensemble's disagreement and its actual
  error on the held-out lights (is the confidence estimate informative?);
* how well the best model and the actor itself fit the bank the observer
  saw (``report.json``'s ``bank_fit``), and so whether a failed run failed
  in the search (:data:`SEARCH_GAP`, :func:`search_table`) or in what the
  bank could tell;
* the wall time of the observer, kept out of the result files (which are
  byte-identical for the same arguments): :func:`timings`.

:func:`summarise` reduces the rows to one line per variant (success rate,
median and worst held-out error, median ratios, mean time) and
:func:`markdown_table` prints them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .actors import Actor
from .config import RunConfig, configure as configure_run, noisy_default
from .io import atomic_write_json, to_json
from .pipeline import NEAR_EPS, actor_phase, exploit_phase, generators, observe
from .progress import Progress
from .worlds.base import World

#: cm: the ensemble counts as no worse than the single model in exploitation
#: when its mean closest approach to the trap is at most this much larger
#: (a millimetre, a fiftieth of the trap's radius)
ENSEMBLE_RESOLUTION = 0.1
#: a failed run is *search-bound* when its best model's mean distance to the bank's track is more
#: than this many times the actor's own (:func:`search_bound`): the data allowed a model that
#: much closer to what the observer saw, and the search did not find it
SEARCH_GAP = 1.5


@dataclass(frozen=True)
class Variant:
    strategy: str
    metric: str
    exploration: str
    model: str = "network"  #: the model class (robotom.observer_config.MODELS)

    @property
    def label(self) -> str:
        """``strategy/metric/exploration``, the strategy marked ``+lag`` for lagged networks, ``+delay`` for delayed ones."""
        model = "" if self.model == "network" else f"+{self.model}"
        return f"{self.strategy}{model}/{self.metric}/{self.exploration}"


def variants(
    strategies: Sequence[str], metrics: Sequence[str], explorations: Sequence[str], models: Sequence[str] = ("network",)
) -> list[Variant]:
    return [Variant(s, m, e, c) for c, s, m, e in itertools.product(models, strategies, metrics, explorations)]


def default_strategies(variant_list: Sequence[Variant], world: Any) -> list[Variant]:
    """``variant_list`` with each variant's strategy the default for an observation that is not
    exact, for its world and model class (:func:`robotom.config.noisy_default`)."""
    return [dataclasses.replace(v, strategy=noisy_default(world, v.model)) for v in variant_list]


def configure(config: RunConfig, variant: Variant) -> RunConfig:
    """``config`` with the variant's strategy preset, metric, exploration and model class."""
    return configure_run(
        config, variant.strategy, metric=variant.metric, exploration=variant.exploration, model=variant.model
    )


def run_one(world: World, actor: Actor, seed: int, config: RunConfig, threshold: float) -> dict[str, Any]:
    t0 = time.perf_counter()
    outcome = observe(world, actor, seed, config)
    seconds = time.perf_counter() - t0
    held = outcome.report["heldout"]
    extent = held["path_extent"]
    # the actuator noise of exploitation: the first draw of the seed's own generator
    ex = exploit_phase(world, actor, outcome.eea, config, motor_rng=generators(seed)["motors"])
    sle = float(ex.errors["straight_line"].mean())
    best_ratio = held["tom_single"]["mean"] / extent
    return {
        "seed": seed,
        "heldout_best": held["tom_single"]["mean"],
        "heldout_ensemble": held["tom_ensemble"]["mean"],
        "heldout_straight_line": held["straight_line"]["mean"],
        "approach_best": held["approach"]["tom_single"]["mean"],
        "approach_ensemble": held["approach"]["tom_ensemble"]["mean"],
        "approach_straight_line": held["approach"]["straight_line"]["mean"],
        "path_extent": extent,
        "best_ratio": best_ratio,
        "success": bool(best_ratio <= threshold),
        "success_ratio": threshold,
        "exploit_straight_line": sle,
        "exploit_single": float(ex.errors["tom_single"].mean()),
        "exploit_ensemble": float(ex.errors["tom_ensemble"].mean()),
        "exploit_oracle": float(ex.errors["oracle"].mean()),
        "exploit_model_free": float(ex.errors["model_free"].mean()),
        "confidence_spearman": held["confidence"]["spearman"],
        "ensemble_members": held["confidence"]["members"],
        "bank_fit_best": outcome.report["bank_fit"]["tom_single"]["mean"],
        "bank_fit_oracle": outcome.report["bank_fit"]["oracle"]["mean"],
        "search_gap": outcome.report["bank_fit"]["search_gap"],
        "model_chosen": (outcome.report.get("model_selection") or {}).get("chosen"),
        "heldout_by_trajectories": [h.get("heldout_best") for h in outcome.report["history"]],
        "predictability": outcome.report["actor"]["predictability"],
        "seconds": seconds,
    }


def study(
    world: World,
    seeds: Sequence[int],
    config: RunConfig,
    variant_list: Sequence[Variant],
    actor: Actor | None = None,
    threshold: float = 0.1,
    progress: Progress | None = None,
    work: Path | None = None,
    fingerprint: Any = None,
) -> list[dict[str, Any]]:
    """One row per (variant, seed); see the module docstring.

    With a ``work`` folder, each finished row is kept there (``rows/``, atomically) with
    ``fingerprint`` (what made it: world, actor, configuration, threshold), and a row already
    there with the same fingerprint is taken instead of run again: a killed study resumes, and one
    with more seeds reuses the seeds done. A row of another fingerprint is removed, never mixed in.
    Every row passes through JSON, so a row taken from the folder equals one just run."""
    rows = []
    total = len(seeds) * len(variant_list)
    actors: dict[int, Actor] = {}
    key = None if work is None else json.loads(to_json(fingerprint))
    for i, (variant, seed) in enumerate(itertools.product(variant_list, seeds)):
        kept = None if work is None else row_file(work, variant, seed)
        row = None if kept is None else _kept_row(kept, key)
        if row is None:
            if actor is None and seed not in actors:
                actors[seed] = actor_phase(world, config, generators(seed)["actor"])[0]
            a = actor if actor is not None else actors[seed]
            done = run_one(world, a, seed, configure(config, variant), threshold)
            row = json.loads(to_json({"variant": variant.label, **dataclasses.asdict(variant), **done}))
            if kept is not None:
                # the row without its time (the result's files are the same bytes for the same
                # arguments); the time beside it, in timings/, for timings.json
                seconds = row.pop("seconds")
                timing = seconds_file(kept)
                timing.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_json(timing, seconds)
                kept.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_json(kept, {"fingerprint": key, "row": row})
                row["seconds"] = seconds
        elif kept is not None:
            row["seconds"] = _kept_seconds(kept)
        rows.append(row)
        if progress is not None:
            progress("study", i + 1, total)
    return rows


def keep_only(work: Path, variant_list: Sequence[Variant], seeds: Sequence[int]) -> None:
    """Remove from ``work``'s rows (and their times) those of other variants or seeds (an earlier,
    larger study's)."""
    wanted = {row_file(work, v, s).name for v in variant_list for s in seeds}
    for folder in ("rows", "timings"):
        for p in (work / folder).glob("*.json"):
            if p.name not in wanted:
                p.unlink(missing_ok=True)


def seconds_file(row: Path) -> Path:
    """Where the observer's seconds of the row kept at ``row`` are kept: ``timings/`` beside ``rows/``."""
    return row.parent.parent / "timings" / row.name


def _kept_seconds(row: Path) -> float | None:
    """The seconds kept for the row at ``row``; None where there are none (a row kept before they
    were kept apart, or a time that cannot be read)."""
    try:
        v = json.loads(seconds_file(row).read_text())
        return float(v) if isinstance(v, (int, float)) else None
    except (OSError, ValueError):
        return None


def row_file(work: Path, variant: Variant, seed: int) -> Path:
    """Where :func:`study` keeps the row of ``variant`` and ``seed`` in ``work``."""
    return work / "rows" / f"{hashlib.sha256(variant.label.encode()).hexdigest()[:16]}-{seed}.json"


def _kept_row(path: Path, fingerprint: Any) -> dict[str, Any] | None:
    """The row kept at ``path`` if it was made with ``fingerprint``; else None (and a row of another
    fingerprint, or one that cannot be read, is removed)."""
    if not path.exists():
        return None
    try:
        kept = json.loads(path.read_text())
        if kept["fingerprint"] == fingerprint and isinstance(kept["row"], dict):
            return kept["row"]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    path.unlink(missing_ok=True)
    return None


def _median(v: list[float]) -> float | None:
    v = [x for x in v if x is not None]
    return float(np.median(v)) if v else None


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for label in dict.fromkeys(r["variant"] for r in rows):
        rs = [r for r in rows if r["variant"] == label]
        single = [r["exploit_single"] / r["exploit_straight_line"] for r in rs]
        ens = [r["exploit_ensemble"] / r["exploit_straight_line"] for r in rs]
        has = [r for r in rs if "exploit_oracle" in r]  # rows of an older study have no baselines
        oracle = [r["exploit_oracle"] / r["exploit_straight_line"] for r in has]
        free = [r["exploit_model_free"] / r["exploit_straight_line"] for r in has]
        gap = [r["exploit_ensemble"] / r["exploit_oracle"] for r in has if r["exploit_oracle"] > 0]
        out.append(
            {
                "variant": label,
                "runs": len(rs),
                "success_rate": float(np.mean([r["success"] for r in rs])),
                "heldout_best_median": _median([r["heldout_best"] for r in rs]),
                "heldout_best_worst": float(max(r["heldout_best"] for r in rs)),
                "heldout_ensemble_median": _median([r["heldout_ensemble"] for r in rs]),
                "heldout_straight_line_median": _median([r["heldout_straight_line"] for r in rs]),
                "approach_best_median": _median([r.get("approach_best") for r in rs]),
                "approach_ensemble_median": _median([r.get("approach_ensemble") for r in rs]),
                "approach_straight_line_median": _median([r.get("approach_straight_line") for r in rs]),
                "path_extent": _median([r["path_extent"] for r in rs]),
                "exploit_single_ratio_median": _median(single),
                "exploit_ensemble_ratio_median": _median(ens),
                "exploit_oracle_ratio_median": _median(oracle),
                "exploit_model_free_ratio_median": _median(free),
                "ensemble_over_oracle_median": _median(gap),
                "ensemble_not_worse": float(
                    np.mean([r["exploit_ensemble"] <= r["exploit_single"] + ENSEMBLE_RESOLUTION for r in rs])
                ),
                "ensemble_not_worse_strict": float(
                    np.mean([r["exploit_ensemble"] <= r["exploit_single"] + 1e-9 for r in rs])
                ),
                "confidence_spearman_median": _median([r["confidence_spearman"] for r in rs]),
                **search_summary(rs),
                **predictability_summary(rs),
                **selection_summary(rs),
            }
        )
    return out


def selection_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """With ``--model auto``: how often each class was chosen, and the success rate of the runs
    that chose it (:mod:`robotom.selection`); nothing for runs of one class."""
    chosen = [r.get("model_chosen") for r in rows]
    if not any(chosen):
        return {}
    counts = {m: chosen.count(m) for m in dict.fromkeys(c for c in chosen if c)}
    success = {m: float(np.mean([r["success"] for r in rows if r.get("model_chosen") == m])) for m in counts}
    return {"models_chosen": counts, "success_by_model": success}


def selection_table(summary: list[dict[str, Any]]) -> str:
    """Markdown: per variant that chose its class from the bank, the classes chosen and how those runs
    fared; "" where no variant did."""
    rows = [s for s in summary if s.get("models_chosen")]
    if not rows:
        return ""
    lines = ["| strategy/metric/exploration | class chosen: runs (success) |", "|---|---|"]
    for s in rows:
        parts = [f"{m} {n} ({100 * s['success_by_model'][m]:.0f}%)" for m, n in s["models_chosen"].items()]
        lines.append(f"| {s['variant']} | {', '.join(parts)} |")
    return "\n".join(lines)


def search_bound(row: dict[str, Any], factor: float = SEARCH_GAP) -> bool | None:
    """Whether a run's best model fits the bank worse than ``factor`` times the actor itself
    does (its search did not reach a model the data allow, or the model class cannot follow an
    actor that is not of it); None where that is unknown (exact poses, where the actor's own
    distance is 0, or a row of an older study)."""
    gap = row.get("search_gap")
    return None if gap is None else bool(gap > factor)


def search_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per variant: median bank fit of the best model and of the actor itself (cm per reported
    position), the median search gap, and how many failed runs are search-bound
    (:func:`search_bound`) and how many are not (the bank does not tell the model from the
    actor); None where the rows do not say."""
    has = [r for r in rows if r.get("bank_fit_best") is not None]
    failed = [r for r in has if not r["success"]]
    known = [b for b in (search_bound(r) for r in failed) if b is not None]
    told = bool(has) and (bool(known) or not failed)  # no failure, or some that can be classified
    return {
        "bank_fit_best_median": _median([r["bank_fit_best"] for r in has]),
        "bank_fit_oracle_median": _median([r["bank_fit_oracle"] for r in has]),
        "search_gap_median": _median([r.get("search_gap") for r in has]),
        "failed": len(failed) if has else None,
        "failed_search_bound": sum(known) if told else None,
        "failed_data_bound": len(known) - sum(known) if told else None,
    }


def search_table(summary: list[dict[str, Any]]) -> str:
    """Markdown: per variant, how well the best model and the actor itself fit the bank, and
    whether the failed runs failed in the search or in the data (:func:`search_summary`)."""
    def f(x: Any) -> str:
        return "-" if x is None else (str(x) if isinstance(x, int) else f"{x:.2f}")

    lines = [
        "| strategy/metric/exploration | bank fit: best model, median cm | bank fit: the actor itself, median cm | "
        f"search gap, median | failed runs | of them, search gap over {SEARCH_GAP:g} | of them, not |",
        "|" + "---|" * 7,
    ]
    for s in summary:
        lines.append(
            f"| {s['variant']} | {f(s.get('bank_fit_best_median'))} | {f(s.get('bank_fit_oracle_median'))} | "
            f"{f(s.get('search_gap_median'))} | {f(s.get('failed'))} | {f(s.get('failed_search_bound'))} | "
            f"{f(s.get('failed_data_bound'))} |"
        )
    return "\n".join(lines)


def _near(row: dict[str, Any], eps: float) -> float | None:
    """A row's held-out error (cm) of the actor with every weight changed by a relative ``eps``
    (``report.json``'s ``actor.predictability.near``); None where the row does not say (an
    actor that is not a network, or a row of an older study)."""
    for n in (row.get("predictability") or {}).get("near", []):
        if n.get("eps") == eps:
            return n.get("heldout")
    return None


def predictability_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per variant: the median held-out error of the actor with its weights changed by each relative
    change of :data:`robotom.pipeline.NEAR_EPS`; the runs in which even the actor changed by the
    largest of them fails the success criterion (the actor is too sensitive for a model within
    that much of its weights to predict its whole path); and the failed runs whose best model errs
    more than that changed actor (the model is not within that much of the actor). Empty where no
    row says (actors that are not networks)."""
    if not any(_near(r, NEAR_EPS[-1]) is not None for r in rows):
        return {}
    coarse = NEAR_EPS[-1]
    has = [r for r in rows if _near(r, coarse) is not None]
    failed = [r for r in has if not r["success"]]
    return {
        "near_heldout_median": {f"{e:g}": _median([_near(r, e) for r in has]) for e in NEAR_EPS},
        "near_heldout_worst": {f"{e:g}": max(_near(r, e) for r in has) for e in NEAR_EPS},
        "near_runs": len(has),
        "near_fails": sum(_near(r, coarse) > r["path_extent"] * r["success_ratio"] for r in has),
        "failed_runs_near": len(failed),
        "failed_worse_than_near": sum(r["heldout_best"] > _near(r, coarse) for r in failed),
    }


def eps_label(eps: float) -> str:
    """A relative change as the tables write it: 1e-4, not 0.0001."""
    return f"{eps:.0e}".replace("e-0", "e-").replace("e+0", "e")


def predictability_table(summary: list[dict[str, Any]]) -> str:
    """Markdown: per variant whose actors are networks, how predictable the actors are
    (:func:`predictability_summary`); "" where none is."""
    rows = [s for s in summary if s.get("near_heldout_median")]
    if not rows:
        return ""
    coarse = eps_label(NEAR_EPS[-1])
    lines = [
        "| strategy/metric/exploration | " + " | ".join(f"the actor {eps_label(e)} off: held-out, median (worst) cm" for e in NEAR_EPS)
        + f" | runs where the actor {coarse} off fails | failed runs | of them, best model worse than the actor {coarse} off |",
        "|" + "---|" * (len(NEAR_EPS) + 4),
    ]

    def cm(x: float | None) -> str:
        return "-" if x is None else f"{x:.2f}"

    for s in rows:
        med = " | ".join(f"{cm(s['near_heldout_median'][f'{e:g}'])} ({cm(s['near_heldout_worst'][f'{e:g}'])})" for e in NEAR_EPS)
        lines.append(f"| {s['variant']} | {med} | {s['near_fails']} of {s['near_runs']} | {s['failed_runs_near']} | "
                     f"{s['failed_worse_than_near']} |")
    return "\n".join(lines)


def timings(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Mean seconds of the observer per run, per variant: kept apart from the
    result files, which are byte-identical for the same arguments."""
    out: dict[str, float] = {}
    for label in dict.fromkeys(r["variant"] for r in rows):
        timed = [r["seconds"] for r in rows if r["variant"] == label and r.get("seconds") is not None]
        if timed:  # (rows kept without a time are left out)
            out[label] = float(np.mean(timed))
    return out


def markdown_table(summary: list[dict[str, Any]], env: str) -> str:
    def f(x: Any, digits: int = 2) -> str:
        return "-" if x is None else f"{x:.{digits}f}"

    head = (
        "| world | strategy/metric/exploration | runs | success | held-out best, median (worst) cm | "
        "ensemble cm | straight line cm | approach: best cm | approach: straight line cm | "
        "ToM/SLE single | ToM/SLE ensemble | oracle/SLE | model-free/SLE | ensemble/oracle | "
        "ens. <= single (+1 mm) | confidence rho |"
    )
    lines = [head, "|" + "---|" * 16]
    for s in summary:
        lines.append(
            f"| {env} | {s['variant']} | {s['runs']} | {s['success_rate']:.0%} | "
            f"{f(s['heldout_best_median'])} ({f(s['heldout_best_worst'])}) | {f(s['heldout_ensemble_median'])} | "
            f"{f(s['heldout_straight_line_median'])} | {f(s.get('approach_best_median'))} | "
            f"{f(s.get('approach_straight_line_median'))} | {f(s['exploit_single_ratio_median'])} | "
            f"{f(s['exploit_ensemble_ratio_median'])} | {f(s.get('exploit_oracle_ratio_median'))} | "
            f"{f(s.get('exploit_model_free_ratio_median'))} | {f(s.get('ensemble_over_oracle_median'))} | "
            f"{s['ensemble_not_worse']:.0%} | {f(s['confidence_spearman_median'])} |"
        )
    return "\n".join(lines)


def by_trajectories(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per variant: median and quartiles of the best model's held-out error (cm)
    after each EEA cycle, i.e. against the number of trajectories in the bank."""
    out = []
    for label in dict.fromkeys(r["variant"] for r in rows):
        curves = np.array([r["heldout_by_trajectories"] for r in rows if r["variant"] == label], dtype=float)
        out.append(
            {
                "variant": label,
                "trajectories": list(range(1, curves.shape[1] + 1)),
                "median": [float(x) for x in np.nanmedian(curves, axis=0)],
                "q25": [float(x) for x in np.nanquantile(curves, 0.25, axis=0)],
                "q75": [float(x) for x in np.nanquantile(curves, 0.75, axis=0)],
            }
        )
    return out


def trajectories_table(curves: list[dict[str, Any]]) -> str:
    """Markdown: median (quartiles) held-out error against the bank's size."""
    n = len(curves[0]["trajectories"])
    cols = [k for k in (1, 2, 3, 4, 6, 8, 12, 16, 24) if k <= n] + ([n] if n not in (1, 2, 3, 4, 6, 8, 12, 16, 24) else [])
    lines = [
        "| strategy/metric/exploration | " + " | ".join(f"{k} traj." for k in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for c in curves:
        cells = [f"{c['median'][k - 1]:.2f} ({c['q25'][k - 1]:.2f}-{c['q75'][k - 1]:.2f})" for k in cols]
        lines.append(f"| {c['variant']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# -- EEA against random placement, paired by seed ----------------------------
def wilcoxon_signed_rank(d: Sequence[float]) -> float | None:
    """Two-sided p-value of the Wilcoxon signed-rank test that paired differences ``d``
    are centred on 0: exact (the rank sum's distribution under the null, by counting),
    zero differences dropped, tied magnitudes given their mean rank. None for no pairs."""
    x = np.asarray([v for v in d if v != 0 and np.isfinite(v)], dtype=float)
    n = x.size
    if n == 0:
        return None
    order = np.argsort(np.abs(x), kind="stable")
    mags = np.abs(x)[order]
    ranks = np.empty(n)
    i = 0
    while i < n:  # mean ranks over ties, doubled so that they are integers
        j = i
        while j + 1 < n and mags[j + 1] == mags[i]:
            j += 1
        ranks[i : j + 1] = i + j + 2  # 2 x the mean of ranks i+1 .. j+1
        i = j + 1
    r2 = np.empty(n, dtype=np.int64)
    r2[order] = ranks.astype(np.int64)
    w = int(r2[x > 0].sum())  # 2 x W+
    total = int(r2.sum())
    counts = np.zeros(total + 1)
    counts[0] = 1.0
    for r in r2:  # the number of sign patterns giving each (doubled) rank sum
        counts[r:] = counts[r:] + counts[: total + 1 - r].copy()
    probs = counts / counts.sum()
    low, high = probs[: w + 1].sum(), probs[w:].sum()
    return float(min(1.0, 2.0 * min(low, high)))


def _exact_two_sided(probs: Sequence[float], observed: int) -> float:
    """An exact test's two-sided p-value: the probability, under the null distribution ``probs``
    over the outcomes, of every outcome no more probable than the ``observed`` one."""
    here = probs[observed]
    return float(min(1.0, sum(q for q in probs if q <= here * (1 + 1e-9))))


def binomial_two_sided(k: int, n: int) -> float | None:
    """The exact two-sided binomial (sign) test's p-value of ``k`` of ``n`` at probability 1/2,
    for instance of the runs only one of two observers passes; None for ``n = 0``."""
    if n == 0:
        return None
    return _exact_two_sided([math.comb(n, i) / 2.0**n for i in range(n + 1)], k)


def fisher_two_sided(a: int, b: int, c: int, d: int) -> float:
    """Fisher's exact test, two-sided, of the table ``[[a, b], [c, d]]``: the probability, with
    the margins fixed, of a table no more probable than this one."""
    row, col, n = a + b, a + c, a + b + c + d
    lo, hi = max(0, row + col - n), min(row, col)
    probs = [math.comb(col, x) * math.comb(n - col, row - x) / math.comb(n, row) for x in range(lo, hi + 1)]
    return _exact_two_sided(probs, a - lo)


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson's score interval (95 % for the default ``z``) of a success rate of ``k`` in ``n``."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def paired_exploration(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """EEA against random placement for every pair of variants that differ only in their
    exploration, paired by seed: per bank size, the median held-out errors, how many seeds
    EEA does better on, and the Wilcoxon signed-rank test's two-sided p-value."""
    out = []
    by_label = {r["variant"]: r for r in rows}
    for label in dict.fromkeys(r["variant"] for r in rows):
        v = by_label[label]
        if v["exploration"] != "eea":
            continue
        other = next((r["variant"] for r in rows if r["exploration"] == "random" and r["strategy"] == v["strategy"]
                      and r["metric"] == v["metric"] and r.get("model", "network") == v.get("model", "network")), None)
        if other is None:
            continue
        eea = {r["seed"]: r["heldout_by_trajectories"] for r in rows if r["variant"] == label}
        rnd = {r["seed"]: r["heldout_by_trajectories"] for r in rows if r["variant"] == other}
        seeds = sorted(set(eea) & set(rnd))
        n_traj = min(len(eea[s]) for s in seeds)
        per = []
        for k in range(n_traj):
            a = np.array([eea[s][k] for s in seeds], dtype=float)
            b = np.array([rnd[s][k] for s in seeds], dtype=float)
            per.append({
                "trajectories": k + 1,
                "eea_median": float(np.median(a)),
                "random_median": float(np.median(b)),
                "eea_better": int((a < b).sum()),
                "pairs": len(seeds),
                "p_value": wilcoxon_signed_rank(a - b),
            })
        out.append({"eea": label, "random": other, "test": "Wilcoxon signed-rank, two-sided, exact", "per_size": per})
    return out


def paired_table(paired: list[dict[str, Any]]) -> str:
    """Markdown: EEA against random per bank size (median cm, seeds EEA did better on, p)."""
    lines = []
    for p in paired:
        sizes = [e for e in p["per_size"] if e["trajectories"] in (1, 2, 3, 4, 6, 8, 12, 16, 24) or e is p["per_size"][-1]]
        lines += [
            f"EEA ({p['eea']}) against random placement, paired by seed ({p['test']}):",
            "",
            "| trajectories | EEA median cm | random median cm | seeds EEA better | p |",
            "|---|---|---|---|---|",
        ]
        for e in sizes:
            pv = "-" if e["p_value"] is None else f"{e['p_value']:.3g}"
            lines.append(f"| {e['trajectories']} | {e['eea_median']:.2f} | {e['random_median']:.2f} | "
                         f"{e['eea_better']} of {e['pairs']} | {pv} |")
        lines.append("")
    return "\n".join(lines).rstrip()
