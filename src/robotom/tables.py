"""Table 3 and the active-versus-passive table from finished runs' reports, beside the paper's.

Table 3 (Section 4 of the paper) is the mean and standard error over runs
of the exploitation errors (mean closest approach of the actor to the trap
over 100 trap angles, cm) of straight-line estimation, the single best
model and the ensemble; the ratios are ratios of those means.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .exploitation import STRATEGIES as STRATEGY_KEYS  # the exploitation strategies' keys

#: Table 3 of the paper: mean exploitation error +- standard error, 5 runs.
PAPER_TABLE3: dict[str, dict[str, Any]] = {
    "car": {"label": "PhysX", "straight_line": [5.93, 0.54], "tom_single": [3.87, 0.69], "tom_ensemble": [1.10, 0.28]},
    "car-trap": {"label": "PhysX with Trap Sensors", "straight_line": [18.21, 2.60], "tom_single": [18.29, 2.72], "tom_ensemble": [11.97, 2.24]},
    "epuck": {"label": "EnKi", "straight_line": [10.75, 1.26], "tom_single": [0.89, 0.30], "tom_ensemble": [29.08, 5.75]},
}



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
        "| world (paper's) | runs | straight line | ToM single | ToM ensemble | single/SLE | ensemble/SLE | paper: straight line | paper: single | paper: ensemble | paper: single/SLE | paper: ensemble/SLE |",
        "|" + "---|" * 12,
    ]
    for env, row in t.items():
        p = row.get("paper")
        ours = " | ".join(_cell(row[k]) for k in STRATEGY_KEYS)
        ratios = f"{row['ratio']['tom_single']:.2f} | {row['ratio']['tom_ensemble']:.2f}"
        if p:
            theirs = " | ".join(_cell(p[k]) for k in STRATEGY_KEYS)
            pr = f"{p['ratio']['tom_single']:.3g} | {p['ratio']['tom_ensemble']:.2g}"
            label = f"{env} ({p['label']})"
        else:
            theirs, pr, label = "- | - | -", "- | -", env
        lines.append(f"| {label} | {len(row['straight_line']['runs'])} | {ours} | {ratios} | {theirs} | {pr} |")
    lines.append("")
    lines.append("Mean closest approach of the actor to the trap over 100 trap angles (cm), mean ± standard error over runs.")
    return "\n".join(lines)


def table3_csv(t: dict[str, Any]) -> str:
    rows = ["world,source,strategy,mean,se,ratio_to_straight_line,runs"]
    for env, row in t.items():
        for k in STRATEGY_KEYS:
            ratio = 1.0 if k == "straight_line" else row["ratio"][k]
            se = "" if row[k]["se"] is None else f"{row[k]['se']:.6g}"
            runs = ";".join(f"{v:.6g}" for v in row[k]["runs"])
            rows.append(f"{env},robotom,{k},{row[k]['mean']:.6g},{se},{ratio:.6g},{runs}")
            if "paper" in row:
                p = row["paper"]
                pr = 1.0 if k == "straight_line" else p["ratio"][k]
                rows.append(f"{env},paper,{k},{p[k]['mean']:.6g},{p[k]['se']:.6g},{pr:.6g},")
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
