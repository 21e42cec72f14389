"""The paper's figures (7, 8, 9, 11, 12 and EEA vs random) from saved runs.

Drawing only: the run folders are read by :mod:`robotom.runfolder`
(:func:`~robotom.runfolder.load_run` gives a
:class:`~robotom.runfolder.RunData`; both are re-exported here). Figures by
family:

* :mod:`.paths`: paths in the plane, Figures 7, 9 and 11 (re-simulated from
  the saved networks with the package's own rollout, so a figure shows
  exactly the physics the run used);
* :mod:`.curves`: learning curves, Figure 8 and EEA vs random placement;
* :mod:`.networks`: Figure 12, the actor's network vs the best model;
* :mod:`.common`: sizes, colours, markers and checks they share.

:func:`make_figures` writes the PNG files. Everything is drawn on
:class:`matplotlib.figure.Figure` objects rendered by the Agg backend;
pyplot's global state is never touched. Units: cm, s, rad.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

from ..errors import RobotomError
from ..runfolder import NPZ_ARRAYS, RunData, load_run, load_runs
from .common import _ordered, _save
from .curves import fig8_observer_progress, fig_eea_vs_random
from .networks import fig12_network_comparison
from .paths import fig7_actor_trajectories, fig9_eea_progress, fig11_exploitation

FIGURE_FILES = (
    "fig7_actor_trajectories.png",
    "fig8_observer_progress.png",
    "fig9_eea_progress.png",
    "fig11_exploitation.png",
    "fig12_network_comparison.png",
    "fig_eea_vs_random.png",
)

FIGURES: dict[str, Callable[[Mapping[str, list[RunData]]], Any]] = dict(
    zip(
        FIGURE_FILES,
        (fig7_actor_trajectories, fig8_observer_progress, fig9_eea_progress,
         fig11_exploitation, fig12_network_comparison, fig_eea_vs_random),
    )
)


def make_figures(runs: Mapping[str, list[RunData]], out_dir: str | Path) -> list[Path]:
    """Write the six figure PNGs under ``out_dir`` (created); returns their paths.

    ``runs`` maps a world name to its finished runs (any subset of worlds;
    worlds with no runs are left out). Each file is written atomically.
    """
    _ordered(runs)  # checks every run once, before anything is drawn
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RobotomError(f"cannot create {out_dir}: {exc.strerror}") from None
    paths = []
    for name, draw in FIGURES.items():
        paths.append(_save(draw(runs), out_dir / name))
    return paths


__all__ = [
    "FIGURES",
    "FIGURE_FILES",
    "NPZ_ARRAYS",
    "RunData",
    "fig11_exploitation",
    "fig12_network_comparison",
    "fig7_actor_trajectories",
    "fig8_observer_progress",
    "fig9_eea_progress",
    "fig_eea_vs_random",
    "load_run",
    "load_runs",
    "make_figures",
]
