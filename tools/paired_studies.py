"""Two observers on the same actors: their ``robotom study`` runs paired by seed.

Each side is one or more ``study.json`` files (a study's folder or the copy
in ``docs/results/study/``, comma-separated: the blocks of seeds of one
observer). Runs are paired by seed, over the seeds both sides have, and the
script prints, as Markdown:

* the successes of each side, with Wilson's 95 % interval of each side's
  success rate, and the seeds only one side passes, with the
  two-sided exact binomial test of those discordant runs (a sign test: under
  the null each is as likely to go either way);
* for the held-out error as a share of the path's extent (``best_ratio``),
  the approach error and the full-path held-out error (cm): each side's
  median, the runs in which A is lower and higher, and the exact two-sided
  Wilcoxon signed-rank test of the paired differences
  (:func:`robotom.study.wilcoxon_signed_rank`, equal pairs dropped);
* the runs whose search gap is over 1.5 on each side.

The README's "A second search from a second reconstruction" quotes, for
instance::

    python tools/paired_studies.py \\
        --a docs/results/study/camera-pf-redraw-car-trap-machine-c.json,docs/results/study/camera-pf-redraw-car-trap-20-39-machine-c.json,docs/results/study/camera-pf-redraw-car-trap-40-59-machine-c.json \\
        --b docs/results/study/camera-pf-refit-until-car-trap-machine-c.json,docs/results/study/camera-pf-refit-until-car-trap-20-39-machine-c.json,docs/results/study/camera-pf-refit-until-car-trap-40-59-machine-c.json

With ``--unpaired`` the two sides are other actors (another block of
seeds, say) and only their success rates are compared, by Fisher's exact
test (two-sided); "Sixty actors" quotes::

    python tools/paired_studies.py --unpaired --a docs/results/study/camera-pf-car-trap-40-59-machine-c.json \\
        --b docs/results/study/camera-pf-car-trap-machine-c.json,docs/results/study/camera-pf-car-trap-20-39-machine-c.json

A study of several variants is refused: name files of one variant each.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from robotom.study import binomial_two_sided, fisher_two_sided, wilcoxon_signed_rank
from robotom.study import wilson_interval as wilson

#: the paired errors: row key and what the table calls it
ERRORS = (("best_ratio", "held-out, share of the path's extent"), ("approach_best", "approach cm"),
          ("heldout_best", "held-out cm"))
#: a search gap over this is a search that missed (README, "Search or information")
GAP = 1.5


class Refused(Exception):
    """A one-line reason the arguments cannot be used."""


def read_side(spec: str) -> dict[int, dict[str, Any]]:
    """The rows of one side, by seed, from comma-separated ``study.json`` files (or study folders)."""
    rows: dict[int, dict[str, Any]] = {}
    for name in (s for s in spec.split(",") if s):
        path = Path(name)
        if path.is_dir():
            path = path / "study.json"
        try:
            data = json.loads(path.read_text())
            found = data["rows"]
        except FileNotFoundError:
            raise Refused(f"{path}: no such file")
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise Refused(f"{path}: not a robotom study.json ({type(e).__name__})")
        variants = {r.get("variant") for r in found}
        if len(variants) > 1:
            raise Refused(f"{path}: holds {len(variants)} variants; name a study of one")
        for r in found:
            if r["seed"] in rows:
                raise Refused(f"{path}: seed {r['seed']} is in two of this side's files")
            rows[r["seed"]] = r
    if not rows:
        raise Refused(f"no runs in {spec!r}")
    return rows


def compare(a: dict[int, dict[str, Any]], b: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """The paired comparison of the module docstring, as numbers."""
    seeds = sorted(set(a) & set(b))
    if not seeds:
        raise Refused("the two sides share no seed")
    only_a = [s for s in seeds if a[s]["success"] and not b[s]["success"]]
    only_b = [s for s in seeds if b[s]["success"] and not a[s]["success"]]
    errors = []
    for key, label in ERRORS:
        x = np.array([a[s][key] for s in seeds], dtype=float)
        y = np.array([b[s][key] for s in seeds], dtype=float)
        errors.append({"error": label, "median_a": float(np.median(x)), "median_b": float(np.median(y)),
                       "a_lower": int((x < y).sum()), "a_higher": int((x > y).sum()),
                       "p_value": wilcoxon_signed_rank(x - y)})
    return {
        "runs": len(seeds),
        "success_a": sum(bool(a[s]["success"]) for s in seeds),
        "success_b": sum(bool(b[s]["success"]) for s in seeds),
        "only_a": only_a,
        "only_b": only_b,
        "sign_p": binomial_two_sided(len(only_a), len(only_a) + len(only_b)),
        "errors": errors,
        "gap_a": sum(a[s]["search_gap"] > GAP for s in seeds),
        "gap_b": sum(b[s]["search_gap"] > GAP for s in seeds),
    }


def _p(p: float | None) -> str:
    return "-" if p is None else f"{p:.3g}"


def table(c: dict[str, Any]) -> str:
    """Markdown for :func:`compare`'s numbers."""
    seeds = lambda s: ", ".join(map(str, s)) or "none"  # noqa: E731
    ci = lambda k: "{:.0f}-{:.0f} %".format(*(100 * x for x in wilson(k, c["runs"])))  # noqa: E731
    lines = [
        f"{c['runs']} runs paired by seed: A succeeds in {c['success_a']} (Wilson's 95 % interval {ci(c['success_a'])}), "
        f"B in {c['success_b']} ({ci(c['success_b'])}); "
        f"only A passes {seeds(c['only_a'])}, only B {seeds(c['only_b'])} "
        f"(exact two-sided binomial test of the discordant runs: p = {_p(c['sign_p'])}); "
        f"runs with a search gap over {GAP:g}: A {c['gap_a']}, B {c['gap_b']}",
        "",
        "| error | median A | median B | runs A lower | runs A higher | Wilcoxon signed-rank p (exact, two-sided) |",
        "|---|---|---|---|---|---|",
    ]
    for e in c["errors"]:
        lines.append(f"| {e['error']} | {e['median_a']:.3f} | {e['median_b']:.3f} | {e['a_lower']} | {e['a_higher']} | {_p(e['p_value'])} |")
    return "\n".join(lines)


def unpaired(a: dict[int, dict[str, Any]], b: dict[int, dict[str, Any]]) -> str:
    """The two sides' success rates, each over all its runs, with Wilson's intervals and Fisher's
    exact test (``--unpaired``: other actors on each side)."""
    k1, n1 = sum(bool(r["success"]) for r in a.values()), len(a)
    k2, n2 = sum(bool(r["success"]) for r in b.values()), len(b)
    ci = lambda k, n: "{:.0f}-{:.0f} %".format(*(100 * x for x in wilson(k, n)))  # noqa: E731
    return (f"A succeeds in {k1} of {n1} (Wilson's 95 % interval {ci(k1, n1)}), B in {k2} of {n2} ({ci(k2, n2)}); "
            f"Fisher's exact test, two-sided: p = {_p(fisher_two_sided(k1, n1 - k1, k2, n2 - k2))}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--a", required=True, help="side A: comma-separated study.json files (or study folders)")
    parser.add_argument("--b", required=True, help="side B: likewise")
    parser.add_argument("--unpaired", action="store_true", help="other actors on each side: compare the success rates only")
    args = parser.parse_args(argv)
    try:
        a, b = read_side(args.a), read_side(args.b)
        print(unpaired(a, b) if args.unpaired else table(compare(a, b)))
    except Refused as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
