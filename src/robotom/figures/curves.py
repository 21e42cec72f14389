"""Learning curves: Figure 8 (observer progress) and EEA vs random placement."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..runfolder import RunData
from .common import PALETTE, PANEL, _band, _new_figure, _ordered


def _budget_unit(run: RunData) -> str:
    """What one round of the run's observer is called on Figure 8's x axis.

    The strategy named in the run's configuration says
    (:attr:`robotom.strategies.Strategy.budget_unit`: "iteration" for LM,
    "generation" for the ES strategies); a run of a strategy not registered
    in this process is read from the key its history carries.
    """
    from ..strategies import STRATEGIES

    name = run.report.get("config", {}).get("observer", {}).get("strategy")
    if isinstance(name, str) and name in STRATEGIES:
        return STRATEGIES[name].budget_unit
    return "iteration" if run.history and "iteration" in run.history[0] else "generation"


def _normalised(trace: np.ndarray) -> np.ndarray:
    t = np.where(np.isfinite(trace), trace, np.nan)
    ok = np.flatnonzero(np.isfinite(t) & (t > 0))
    if ok.size == 0:
        return np.full_like(t, np.nan)
    return t / t[ok[0]]


def fig8_observer_progress(runs: Mapping[str, list[RunData]]) -> Any:
    """Figure 8: total error on a fixed set of lights against generation (LM iteration for "lm").

    The paper's total error is the trajectory distance between actor and
    model summed over all possible light positions, so it is measured on one
    fixed set: here the run's held-out lights (mean distance of the best
    model's paths to the actor's, after each EEA cycle), normalised by its
    value after the first cycle, mean over runs.
    """
    worlds = _ordered(runs)
    fig, axes = _new_figure(1, 1, PANEL * 1.6, PANEL)
    ax = axes[0, 0]
    log_ok = True
    units: set[str] = set()
    for i, (env, rs, _) in enumerate(worlds):
        n = min(len(r.history) for r in rs)
        if n == 0:
            continue
        unit = _budget_unit(rs[0])
        units.add(unit)
        x = np.array([float(h.get(unit, c + 1)) for c, h in enumerate(rs[0].history[:n])])
        ys = [_normalised(np.array([float(h["heldout_best"]) for h in r.history[:n]])) for r in rs]
        log_ok &= all(np.all(y[np.isfinite(y)] > 0) for y in ys)
        _band(ax, x, ys, PALETTE[i % len(PALETTE)], f"{env} (mean of {len(rs)} runs)", marker="o", ms=3)
    if log_ok:
        ax.set_yscale("log")
    ax.set_xlabel(" / ".join(sorted(units, key=len)) or "generation")
    ax.set_ylabel("total error / its value after cycle 1")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(
        "Figure 8. Progress of observer learning (EEA): best model's error on a fixed\n"
        "set of held-out lights after each cycle, normalised per run; band = min..max over runs", fontsize=10,
    )
    return fig


def _heldout_curve(histories: list[Sequence[dict[str, Any]]]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Bank sizes seen in every run and each run's held-out error there."""
    per_run = []
    for h in histories:
        d = {int(e["trajectories"]): float(e["heldout_best"]) for e in h if e.get("heldout_best") is not None}
        per_run.append(d)
    per_run = [d for d in per_run if d]
    if not per_run:
        return np.zeros(0), []
    common = sorted(set.intersection(*(set(d) for d in per_run)))
    x = np.asarray(common, dtype=np.float64)
    return x, [np.array([d[n] for n in common]) for d in per_run]


def fig_eea_vs_random(runs: Mapping[str, list[RunData]]) -> Any:
    """Held-out error of the best model vs bank size, EEA vs random light placement."""
    worlds = _ordered(runs)
    fig, axes = _new_figure(1, len(worlds), PANEL + 0.4, PANEL)
    for ax, (env, rs, _) in zip(axes[0], worlds):
        drawn = False
        positive = True
        for label, hists, color in (
            ("EEA (most disagreement)", [r.history for r in rs], "tab:blue"),
            ("random light placement", [r.random_history for r in rs], "tab:orange"),
        ):
            x, ys = _heldout_curve(hists)
            if x.size == 0:
                continue
            _band(ax, x, ys, color, f"{label}, {len(ys)} run{'s' if len(ys) > 1 else ''}", marker="o", ms=4)
            drawn = True
            positive &= all(np.all(y[np.isfinite(y)] > 0) for y in ys)
        if not drawn:
            ax.text(0.5, 0.5, "no held-out errors in these runs", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel("trajectories in the bank")
        ax.set_ylabel("held-out prediction error (cm)")
        if drawn and positive:  # errors span decades once the models fit
            ax.set_yscale("log")
            ax.set_ylim(bottom=max(ax.get_ylim()[0], 1e-3))  # below 10 um is exact recovery
        else:
            ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
        ax.set_title(env, fontsize=10)
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if drawn:
            ax.legend(fontsize=7, loc="best")
    fig.suptitle(
        "Active vs passive observation: best model's error on held-out lights\n"
        "(mean over runs, band = min..max)", fontsize=10,
    )
    return fig
