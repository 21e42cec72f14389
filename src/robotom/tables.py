"""Table 3 and the active-versus-passive table from finished runs' reports, beside the paper's.

Table 3 (Section 4 of the paper) is the mean and standard error over runs
of the exploitation errors (mean closest approach of the actor to the trap
over 100 trap angles, cm) of straight-line estimation, the single best
model and the ensemble. The paper's ratios are ratios of those means; a
ratio of means is pulled by the runs whose straight line did worst, so
beside it robotom gives the median over runs of each run's own ratio
(``ratio_median``). Where the runs' reports have them, the oracle (the
actor itself as the model) and the model-free baseline are given too
(:mod:`robotom.exploitation`), with each strategy's gap to the oracle.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .exploitation import BASELINES, STRATEGIES as STRATEGY_KEYS  # the exploitation strategies' keys

#: Table 3 of the paper: mean exploitation error +- standard error, 5 runs.
PAPER_TABLE3: dict[str, dict[str, Any]] = {
    "car": {"label": "PhysX", "straight_line": [5.93, 0.54], "tom_single": [3.87, 0.69], "tom_ensemble": [1.10, 0.28]},
    "car-trap": {"label": "PhysX with Trap Sensors", "straight_line": [18.21, 2.60], "tom_single": [18.29, 2.72], "tom_ensemble": [11.97, 2.24]},
    "epuck": {"label": "EnKi", "straight_line": [10.75, 1.26], "tom_single": [0.89, 0.30], "tom_ensemble": [29.08, 5.75]},
}



#: how Table 3 names the engine an actor lived in (``--world``)
ENGINE_LABELS = {"enki": "Enki", "physx": "PhysX"}


def _mean_se(values: Sequence[float]) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else float("nan")
    return float(v.mean()), se


def table3(reports: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Mean and standard error over runs, beside the paper's cells and ratios."""
    out: dict[str, Any] = {}
    for env, runs in reports.items():
        row: dict[str, Any] = {}
        for k in STRATEGY_KEYS:
            per_run = [r["errors"][k]["mean"] for r in runs]
            m, se = _mean_se(per_run)
            row[k] = {"mean": m, "se": None if math.isnan(se) else se, "runs": per_run}
        sle = row["straight_line"]["mean"]
        row["ratio"] = {k: row[k]["mean"] / sle for k in ("tom_single", "tom_ensemble")}
        row["ratio_median"] = {
            k: float(np.median([r["errors"][k]["mean"] / r["errors"]["straight_line"]["mean"] for r in runs]))
            for k in ("tom_single", "tom_ensemble")
        }
        if all(b in r["errors"] for r in runs for b in BASELINES):
            for b in BASELINES:
                per_run = [r["errors"][b]["mean"] for r in runs]
                m, se = _mean_se(per_run)
                row[b] = {"mean": m, "se": None if math.isnan(se) else se, "runs": per_run}
            row["oracle_gap"] = {
                k: row[k]["mean"] / row["oracle"]["mean"] if row["oracle"]["mean"] > 0 else None
                for k in (*STRATEGY_KEYS, "model_free")
            }
        row["actor_world"] = runs[0].get("config", {}).get("embodiment", {}).get("engine", "fast")
        paper = PAPER_TABLE3.get(env)
        if paper is not None:
            row["paper"] = {k: {"mean": paper[k][0], "se": paper[k][1]} for k in STRATEGY_KEYS}
            row["paper"]["label"] = paper["label"]
            row["paper"]["ratio"] = {k: paper[k][0] / paper["straight_line"][0] for k in ("tom_single", "tom_ensemble")}
        out[env] = row
    return out


def _cell(c: dict[str, Any]) -> str:
    return f"{c['mean']:.2f} ± {c['se']:.2f}" if c.get("se") is not None else f"{c['mean']:.2f}"


def table3_markdown(t: dict[str, Any]) -> str:
    lines = [
        "| world (paper's) | runs | straight line | ToM single | ToM ensemble | single/SLE | ensemble/SLE | single/SLE, median of runs | ensemble/SLE, median of runs | paper: straight line | paper: single | paper: ensemble | paper: single/SLE | paper: ensemble/SLE |",
        "|" + "---|" * 14,
    ]
    for env, row in t.items():
        p = row.get("paper")
        ours = " | ".join(_cell(row[k]) for k in STRATEGY_KEYS)
        ratios = f"{row['ratio']['tom_single']:.2f} | {row['ratio']['tom_ensemble']:.2f}"
        med = row.get("ratio_median")
        ratios += f" | {med['tom_single']:.2f} | {med['tom_ensemble']:.2f}" if med else " | - | -"
        if p:
            theirs = " | ".join(_cell(p[k]) for k in STRATEGY_KEYS)
            pr = f"{p['ratio']['tom_single']:.3g} | {p['ratio']['tom_ensemble']:.2g}"
            label = f"{env} ({p['label']})"
        else:
            theirs, pr, label = "- | - | -", "- | -", env
        if row.get("actor_world", "fast") != "fast":
            label += f", actor in {ENGINE_LABELS.get(row['actor_world'], row['actor_world'])}"
        lines.append(f"| {label} | {len(row['straight_line']['runs'])} | {ours} | {ratios} | {theirs} | {pr} |")
    lines.append("")
    lines.append("Mean closest approach of the actor to the trap over 100 trap angles (cm), mean ± standard error over runs. "
                 "X/SLE: the ratio of the means (the paper's); median of runs: the median of each run's own ratio.")
    base = baselines_markdown(t)
    if base:
        lines += ["", base]
    return "\n".join(lines)


def baselines_markdown(t: dict[str, Any]) -> str:
    """The oracle and the model-free baseline beside ToM, and each one's gap to the oracle ("" without them)."""
    rows = [(env, row) for env, row in t.items() if "oracle" in row]
    if not rows:
        return ""
    lines = [
        "| world | runs | oracle | model-free | ToM ensemble | straight line/oracle | model-free/oracle | single/oracle | ensemble/oracle |",
        "|" + "---|" * 9,
    ]

    def gap(x: float | None) -> str:
        return "-" if x is None else f"{x:.2f}"

    for env, row in rows:
        g = row["oracle_gap"]
        lines.append(
            f"| {env} | {len(row['oracle']['runs'])} | {_cell(row['oracle'])} | {_cell(row['model_free'])} | "
            f"{_cell(row['tom_ensemble'])} | {gap(g['straight_line'])} | {gap(g['model_free'])} | "
            f"{gap(g['tom_single'])} | {gap(g['tom_ensemble'])} |"
        )
    lines.append("")
    lines.append("Oracle: the actor itself used as the model (evaluation only, never available to the observer), "
                 "over the same candidate lights; model-free: the bank's crossings of the trap's circle, interpolated "
                 "over the light's angle; X/oracle: ratio of the means.")
    return "\n".join(lines)


def table3_csv(t: dict[str, Any]) -> str:
    """One line per world, source and strategy (the baselines where the reports have them);
    ``median_ratio_to_straight_line`` is the median of the runs' own ratios; ``actor_world``
    where robotom's actors lived (``fast``, ``enki``, ``physx``; empty for the paper's rows)."""
    rows = ["world,source,strategy,mean,se,ratio_to_straight_line,median_ratio_to_straight_line,runs,actor_world"]
    for env, row in t.items():
        where = row.get("actor_world", "fast")
        for k in (*STRATEGY_KEYS, *(b for b in BASELINES if b in row)):
            runs_sle = row["straight_line"]["runs"]
            ratio = row[k]["mean"] / row["straight_line"]["mean"]
            median = float(np.median([v / s for v, s in zip(row[k]["runs"], runs_sle)]))
            se = "" if row[k]["se"] is None else f"{row[k]['se']:.6g}"
            runs = ";".join(f"{v:.6g}" for v in row[k]["runs"])
            rows.append(f"{env},robotom,{k},{row[k]['mean']:.6g},{se},{ratio:.6g},{median:.6g},{runs},{where}")
            if "paper" in row and k in STRATEGY_KEYS:
                p = row["paper"]
                pr = 1.0 if k == "straight_line" else p["ratio"][k]
                rows.append(f"{env},paper,{k},{p[k]['mean']:.6g},{p[k]['se']:.6g},{pr:.6g},,,")
    return "\n".join(rows) + "\n"


def active_vs_passive(reports: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Held-out error of the best model against bank size, EEA vs random.

    ``target`` is the worse of the two final mean errors; ``needed`` is, for
    each placement, the smallest bank whose mean error reaches it.
    """
    out: dict[str, Any] = {}
    for env, runs in reports.items():
        curves = {}
        for name, get in (("eea", lambda r: r["history"]), ("random", lambda r: r["random"]["history"])):
            per_run = np.array([[h["heldout_best"] for h in get(r)] for r in runs])
            curves[name] = {
                "trajectories": [h["trajectories"] for h in get(runs[0])],
                "mean": per_run.mean(axis=0).tolist(),
                "min": per_run.min(axis=0).tolist(),
                "max": per_run.max(axis=0).tolist(),
            }
        target = max(curves["eea"]["mean"][-1], curves["random"]["mean"][-1])
        needed = {}
        for name, c in curves.items():
            hit = [n for n, m in zip(c["trajectories"], c["mean"]) if m <= target + 1e-12]
            needed[name] = hit[0] if hit else None
        out[env] = {"curves": curves, "target_cm": target, "needed": needed}
    return out


def active_vs_passive_markdown(a: dict[str, Any]) -> str:
    lines = ["| world | final held-out error, EEA (cm) | random (cm) | trajectories to reach the worse of the two: EEA | random |", "|---|---|---|---|---|"]
    for env, row in a.items():
        c = row["curves"]
        lines.append(
            f"| {env} | {c['eea']['mean'][-1]:.2f} | {c['random']['mean'][-1]:.2f} | {row['needed']['eea']} | {row['needed']['random']} |"
        )
    return "\n".join(lines)
