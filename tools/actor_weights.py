"""Which actors the camera observer's search misses: the learned actors' largest weights beside a study's runs.

For every run of one or more ``robotom study`` results (their
``study.json``), the actor that run observed (the one ``robotom run --seed
S`` learns, from the study's own configuration) is learned again, and its
largest weight in absolute value is printed beside the run's search gap
(the best model's distance from the track over the actor's own:
``report.json``'s ``bank_fit``) and whether the run succeeded. A summary
splits the runs at ``--threshold``: how many of each side's searches
missed the actor's basin (a gap over ``--gap``) and how many runs failed,
with Fisher's exact test (two-sided) for each. The largest weight is the
actor's, so this is evaluation only: no observer knows it.

The README ("Search or information") quotes this script's output::

    python tools/actor_weights.py docs/results/study/camera-pf-car-trap-machine-b.json docs/results/study/camera-pf-car-trap-20-39-machine-b.json

It reads the files and learns the actors (about a second each); the same
files give the same numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from robotom.config import RunConfig
from robotom.controller import Controller
from robotom.errors import RobotomError
from robotom.pipeline import actor_phase, generators
from robotom.study import fisher_two_sided
from robotom.worlds import make_world

#: the defaults: a weight this large (in absolute value) splits the actors; a search gap above
#: ``GAP`` is a search that missed the actor's basin (README, "Search or information")
THRESHOLD = 15.0
GAP = 1.5


def _run(path: str, r: Any) -> tuple[int, float, bool, str]:
    """One run's seed, search gap and success (and its variant), or a :class:`RobotomError` naming
    the file: a seed is an integer, a success true or false, a gap a finite number (a run on exact
    poses has none, and this compares searches of a camera's track)."""
    if not isinstance(r, dict):
        raise RobotomError(f"{path}: a run that is not an object")
    seed, gap, success = r.get("seed"), r.get("search_gap"), r.get("success")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise RobotomError(f"{path}: a run whose seed is not a non-negative integer ({seed!r})")
    if not isinstance(success, bool):
        raise RobotomError(f"{path}: seed {seed}: its success is not true or false ({success!r})")
    if isinstance(gap, bool) or not isinstance(gap, (int, float)) or not math.isfinite(gap):
        raise RobotomError(f"{path}: seed {seed}: no finite search gap ({gap!r}; a study on exact poses has none)")
    return seed, float(gap), success, str(r.get("variant", ""))


def load_rows(paths: list[str]) -> list[dict[str, Any]]:
    """Every run of the studies ``paths``, each with its study's world and configuration; a
    file that is not a study of learned actors seen with noise, or an actor counted twice (two
    variants, or two files of the same seeds), is a :class:`RobotomError`."""
    rows: list[dict[str, Any]] = []
    seen: dict[tuple[str, int], str] = {}
    for path in paths:
        try:
            study = json.loads(Path(path).read_text())
            env, runs = study["env"], study["rows"]
            config = RunConfig.from_dict(study["config"])
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise RobotomError(f"{path}: not a study.json that robotom study wrote ({exc})") from None
        except RobotomError as exc:
            raise RobotomError(f"{path}: {exc}") from None
        if not isinstance(runs, list) or not isinstance(env, str):
            raise RobotomError(f"{path}: not a study.json that robotom study wrote (its rows are not a list)")
        if study.get("actor") is not None:
            raise RobotomError(f"{path}: its actor is {study['actor']}, not the learned actors this compares")
        for r in runs:
            seed, gap, success, variant = _run(path, r)
            if (env, seed) in seen:  # the same actor twice would count twice in the test
                raise RobotomError(f"{path}: the actor of {env} seed {seed} is also in {seen[env, seed]}: "
                                   "give each actor once (one variant, seeds that do not overlap)")
            seen[env, seed] = path
            rows.append({"env": env, "config": config, "seed": seed, "variant": variant, "gap": gap, "success": success})
    if not rows:
        raise RobotomError("no runs in the studies given")
    return rows


def largest_weight(env: str, config: RunConfig, seed: int) -> float:
    """The largest weight, in absolute value, of the actor a run of ``seed`` learns."""
    actor, _ = actor_phase(make_world(env), config, generators(seed)["actor"])
    if not isinstance(actor, Controller):
        raise RobotomError(f"seed {seed}: the actor is not a network")
    return float(np.abs(actor.params).max())


def summary(rows: list[dict[str, Any]], threshold: float, gap: float) -> list[tuple[str, int, int, int]]:
    """Per side of ``threshold``: its label, runs, searches that missed (gap over ``gap``), failed runs."""
    out = []
    for label, side in ((f"largest weight above {threshold:g}", [r for r in rows if r["weight"] > threshold]),
                        (f"largest weight at most {threshold:g}", [r for r in rows if r["weight"] <= threshold])):
        missed = sum(1 for r in side if r["gap"] > gap)
        out.append((label, len(side), missed, sum(1 for r in side if not r["success"])))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("studies", nargs="+", help="study.json files of robotom study")
    parser.add_argument("--threshold", type=float, default=THRESHOLD, help="the largest weight that splits the actors")
    parser.add_argument("--gap", type=float, default=GAP, help="a search gap above this missed the actor's basin")
    try:
        args = parser.parse_args(argv)
        if not (args.threshold > 0 and args.gap > 0 and math.isfinite(args.threshold) and math.isfinite(args.gap)):
            raise RobotomError("--threshold and --gap must be positive numbers")
        rows = load_rows(args.studies)
        for r in rows:
            r["weight"] = largest_weight(r["env"], r["config"], r["seed"])
    except RobotomError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("| world | variant | seed | largest weight | search gap | success |")
    print("|---|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: (r["env"], r["variant"], r["seed"])):
        print(f"| {r['env']} | {r['variant']} | {r['seed']} | {r['weight']:.1f} | {r['gap']:.2f} | {'yes' if r['success'] else 'no'} |")
    print()
    (la, na, ma, fa), (lb, nb, mb, fb) = summary(rows, args.threshold, args.gap)
    print(f"| actors | runs | searches that missed (gap over {args.gap:g}) | failed runs |")
    print("|---|---|---|---|")
    print(f"| {la} | {na} | {ma} | {fa} |")
    print(f"| {lb} | {nb} | {mb} | {fb} |")
    print(f"| Fisher's exact test, two-sided | | p = {fisher_two_sided(ma, na - ma, mb, nb - mb):.2g} | "
          f"p = {fisher_two_sided(fa, na - fa, fb, nb - fb):.2g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
