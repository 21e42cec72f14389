"""The ``robotom`` command line: a thin layer over :mod:`robotom.pipeline`.

Every user error (a :class:`~robotom.errors.RobotomError`) is printed as one
line ``robotom: error: ...`` on standard error with exit status 2; malformed
options get click's usage message, also with status 2. Nothing is written
before all the work is done.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import click
import numpy as np

from . import __version__
from .errors import (
    RobotomError,
    Terminated,
    check_terminated,
    install_stop_handlers,
    note_stop_signal,
    on_stop_signal,
    one_line,
    restore_handlers,
    stop_status,
    stopped_by,
)
from .observation import MAX_NOISE, MIN_NOISE
from .cli_options import (
    world_choices,
    ACTOR_TIMEOUT,
    COORDINATE,
    ENV,
    EXPLORATION,
    ITERATIONS,
    METRIC,
    SCALE,
    SEED,
    STRATEGY,
    FiniteFloat,
    comma_names,
    choices_of,
    exploration_names,
    LIGHT_ANGLES,
    HIDDEN,
    MODEL,
    actor_options,
    observation_options,
    refit_options,
    metric_names,
    model_names,
    strategy_names,
)


def _world(name: str):
    from .worlds import make_world

    return make_world(name)


#: characters of a message shown at most (a 5000-digit value is not repeated whole)
MESSAGE_LIMIT = 500


def _fail(msg: str) -> None:
    click.echo(f"robotom: error: {one_line(msg, MESSAGE_LIMIT)}", err=True)
    sys.exit(2)


def _quiet_unraisable() -> None:
    """A stop signal that lands in a finaliser is not a traceback (it is re-raised at the next commit)."""
    default = sys.unraisablehook
    if getattr(default, "robotom", False):
        return

    def hook(unraisable: Any) -> None:
        if not isinstance(unraisable.exc_value, (Terminated, KeyboardInterrupt)):
            default(unraisable)

    hook.robotom = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook


class Group(click.Group):
    """Every command: a RobotomError, OSError, MemoryError or bad option is one line and exit 2; Ctrl-C 130, SIGTERM 143."""

    def main(self, args: Any = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, **extra: Any) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.exceptions.NoArgsIsHelpError as exc:  # plain `robotom`: the help, as --help shows it
            click.echo(exc.ctx.get_help() if exc.ctx is not None else str(exc))
            sys.exit(0)
        except click.UsageError as exc:  # a wrong option or value: one line, with where to look
            where = exc.ctx.command_path if exc.ctx is not None else "robotom"
            click.echo(f"robotom: error: {one_line(exc.format_message(), MESSAGE_LIMIT)} (see '{where} --help')", err=True)
            sys.exit(2)
        except click.ClickException as exc:
            click.echo(f"robotom: error: {one_line(exc.format_message(), MESSAGE_LIMIT)}", err=True)
            sys.exit(exc.exit_code)
        except click.Abort:  # a Ctrl-C that came before robotom's handlers
            word, status = stop_status()
            click.echo(f"\nrobotom: {word}", err=True)
            sys.exit(status)
        sys.exit(rv if isinstance(rv, int) else 0)

    def invoke(self, ctx: click.Context) -> Any:
        # Until the command itself starts (options parsed, its modules
        # imported), a stop signal is only recorded: see robotom.__main__.
        restore = install_stop_handlers(note_stop_signal)
        if restore:
            _quiet_unraisable()
        try:
            return super().invoke(ctx)
        except SystemExit:
            raise
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt) or stopped_by() is not None:
                # Terminated is a KeyboardInterrupt; a library may turn either into
                # a plain one, or a stop may surface as another error: the stop wins.
                word, status = stop_status()
                click.echo(f"\nrobotom: {word}", err=True)
                sys.exit(status)
            if isinstance(exc, RobotomError):
                _fail(str(exc))
            if isinstance(exc, OSError):  # a file system that says no where no check could foresee it
                where = f"{exc.filename}: " if exc.filename else ""
                _fail(f"{where}{exc.strerror or exc}")
            if isinstance(exc, MemoryError):  # numpy's says how much it asked for
                _fail(f"out of memory ({str(exc).strip() or 'no more could be allocated'}): fewer or shorter "
                      "trajectories, or a smaller scale, need less")
            raise
        finally:
            restore_handlers(restore)


#: modules every working command needs, imported before stop signals are acted on
_COMMAND_MODULES = ("robotom.pipeline", "robotom.actors", "robotom.outdir", "robotom.progress", "robotom.tracks")


class Command(click.Command):
    """A robotom command: stop signals raise (KeyboardInterrupt, Terminated) from when it starts.

    Its common modules are imported first, while a stop is still only
    recorded, so that a Ctrl-C lands in robotom's code, not inside an
    import; one that came earlier is raised at once.
    """

    def invoke(self, ctx: click.Context) -> Any:
        import importlib

        for name in _COMMAND_MODULES:
            importlib.import_module(name)
        restore = install_stop_handlers(on_stop_signal)
        try:
            check_terminated()
            return super().invoke(ctx)
        finally:
            restore_handlers(restore)


Group.command_class = Command


@click.group(cls=Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="robotom")
def main() -> None:
    """A theory of mind for simulated robots (Kim & Lipson).

    An observer watches an actor robot move towards a light, reverse-
    engineers its neural controller from the trajectories alone, chooses
    the light placements that expose it best (EEA), and then uses its
    models to lure the actor into a trap.
    """


def _scores(selection: dict[str, Any]) -> str:
    """``report.json``'s ``model_selection`` as ``"network 6.44, lag 0.84, ..."`` (``-``: a class whose models blew up)."""
    return ", ".join(f"{m} {d:.2f}" if d is not None else f"{m} -" for m, d in selection["bank_distance"].items())


def _refits_note(selection: dict[str, Any]) -> str:
    """With ``--refit-until``: how many refits were done of those asked for, and why not the others;
    with ``--redraw-particles``, that each started from its own draw of the particles."""
    drawn = " (each from its own draw of the particles)" if selection.get("redraw_particles") else ""
    if "refits_done" not in selection:
        return f" [refits{drawn}]" if drawn else ""
    done, asked = selection["refits_done"], selection["refits_asked"]
    why = (f"; then the fit kept was within {selection['refit_until']:g} times the tracker's noise floor "
           f"({selection['noise_floor_cm']:.2f} cm)" if done < asked else "")
    return f" [{done} of {asked} refits done{drawn}{why}]"


def _observer_line(report: dict[str, Any]) -> str:
    """Which observer ran: its strategy and, for a model with state, its class."""
    obs = report.get("config", {}).get("observer", {})
    model = obs.get("model", "network")
    return f"observer: {obs.get('strategy')}" + ("" if model == "network" else f", {model} models")


def _summary(report: dict[str, Any], seconds: float) -> None:
    lines = [_observer_line(report)]
    if "errors" in report:
        e = report["errors"]
        sle = e["straight_line"]["mean"]
        lines.append("exploitation, mean closest approach to the trap over %d traps (cm):" % len(e["straight_line"]["per_trap"]))
        gap = report.get("exploitation", {}).get("oracle_gap", {})
        for k in ("straight_line", "tom_single", "tom_ensemble", "model_free", "oracle"):
            if k not in e:
                continue
            m = e[k]["mean"]
            line = f"  {k:<14} {m:8.2f}   ratio to straight line {m / sle if sle else float('nan'):.2f}"
            if gap.get(k) is not None:
                line += f", to the oracle {gap[k]:.2f}"
            lines.append(line)
    h = report["heldout"]
    near = h.get("approach")
    lines.append("held-out prediction, mean distance between predicted and actual paths (cm)"
                 + (f", whole path and approach (until {near['radius_cm']:g} cm from the light):" if near else ":"))
    for k in ("straight_line", "tom_single", "tom_ensemble"):
        lines.append(f"  {k:<14} {h[k]['mean']:8.2f}" + (f" {near[k]['mean']:8.2f}" if near else ""))
    lines.append(f"  (actor's path extent {h['path_extent']:.1f} cm; {seconds:.1f} s)")
    fitted = report.get("bank_fit")
    if fitted is not None:
        gap = fitted.get("search_gap")
        lines.append(f"bank fit, mean distance from what the observer saw (cm): best model {fitted['tom_single']['mean']:.2f}, "
                     f"the actor itself {fitted['oracle']['mean']:.2f}" + (f" (search gap {gap:.2f})" if gap is not None else ""))
    chosen = report.get("model_selection")
    if chosen is not None:
        lines.append(f"model class chosen from the bank: {chosen['chosen']} (best model's mean distance from what the observer saw, cm: {_scores(chosen)}){_refits_note(chosen)}")
    actor = report.get("actor", {})
    pred = actor.get("predictability")
    if pred is not None:
        n = len(pred["seconds_per_light"])
        parting = round(pred["share_parting"] * n)
        when = f"median {pred['median_seconds']:.1f} s" if pred["median_seconds"] is not None else "most never"
        lines.append(f"actor predictability: a {pred['eps']:g} change of its weights moves its path {pred['gap_cm']:g} cm "
                     f"on {parting} of {n} held-out lights ({when}); no model can be asked to do better")
        near = [n for n in pred.get("near", []) if n.get("heldout") is not None]
        if near:
            from .study import eps_label

            lines.append("held-out error of the actor itself with every weight changed by "
                         + ", ".join(f"{eps_label(n['eps'])}: {n['heldout']:.2f}" for n in near) + " cm")
    check = actor.get("reach_check")
    if isinstance(check, dict) and check.get("passed") is False:
        lines.append(f"warning: the actor passed its reach check in none of {actor.get('attempts')} attempts; "
                     "the best-scoring attempt is used")
    click.echo("\n".join(lines), err=True)


def _configure(scale: str, env: str, world: Any, strategy: str | None = None, observation: dict[str, Any] | None = None,
               embodiment: dict[str, Any] | None = None, light_angles: int | None = None, **observer: Any):
    """The scale's configuration for world ``env`` (built as ``world``) with the strategy's preset,
    the observer options, the observation and actor options given (the one place); the frame
    interval and the actor's body are checked against the world before any work."""
    import dataclasses

    from .config import configure, embodied, observing, scale_config, strategy_for
    from .embodiment import actor_world

    config = observing(scale_config(scale, env), **(observation or {}))
    config = embodied(config, **(embodiment or {}))
    config = configure(config, strategy_for(strategy, config.observation, world, observer.get("model")), **observer)
    if light_angles is not None:
        config = dataclasses.replace(config, exploit=dataclasses.replace(config.exploit, n_candidates=light_angles))
    config.observation.stride(world.dt, world.steps)
    actor_world(world, config.embodiment)
    from .pipeline import knowing_its_tracker, refits_checked

    refits_checked(knowing_its_tracker(config), world)  # before the output folder is made
    return config


def _compile_ahead(strategies: Any) -> None:
    """On a fresh machine the observer's kernels compile on a second core while this process
    compiles the rollout and learns its actor (:mod:`robotom.precompile`)."""
    from . import precompile
    from .strategies import get_strategy

    precompile.start(k for s in strategies for k in get_strategy(s).kernels)


def _run_into(place: Any, world: Any, scale: str, work: Any, **report: Any) -> tuple[Any, float]:
    """``work(progress)`` under a progress bar, its report given ``scale`` and ``report``'s keys,
    then written into ``place`` (staged, swapped in whole); returns the outcome and the seconds."""
    from . import pipeline
    from .progress import TerminalProgress

    bar = TerminalProgress()
    t0 = time.monotonic()
    try:
        outcome = work(bar)
    finally:
        bar.close()
    outcome.report["scale"] = scale
    for key, value in report.items():
        outcome.report[key] = {**outcome.report.get(key, {}), **value}
    staged = place.stage()
    pipeline.write_outcome(staged, outcome, world)
    place.commit(staged)
    return outcome, time.monotonic() - t0


@main.command()
@ENV
@SEED
@SCALE
@click.option("--out", type=str, required=True, help="Output folder.")
@STRATEGY
@METRIC
@EXPLORATION
@MODEL
@HIDDEN
@refit_options
@observation_options
@actor_options
@LIGHT_ANGLES
def run(env: str, seed: int, scale: str, out: str, strategy: str | None, metric: str | None, exploration: str | None, model: str | None, hidden: tuple[int, ...] | None, refitting: dict[str, Any], observation: dict[str, Any], embodiment: dict[str, Any], light_angles: int | None) -> None:
    """Actor learning, then EEA, then exploitation; writes OUT/report.json."""
    from . import pipeline

    from .outdir import Output

    world = _world(env)
    config = _configure(scale, env, world, strategy, observation, embodiment, light_angles, metric=metric, exploration=exploration, model=model, hidden=hidden, **refitting)
    with Output(out) as place:  # checked and locked before any work
        _compile_ahead([config.observer.strategy])
        outcome, seconds = _run_into(place, world, scale, lambda bar: pipeline.run(world, seed, config, bar))
    _summary(outcome.report, seconds)
    click.echo(f"wrote {place.path}/report.json, actor.json, models/", err=True)


@main.command()
@ENV
@click.option("--actor", "actor_spec", required=True, metavar="SPEC", help="A controller file or a Python callable MODULE:NAME.")
@ACTOR_TIMEOUT
@click.option("--trajectories", type=click.IntRange(min=1, max=1000), default=None, help="Trajectories in the bank at the end. [default: 12]")
@click.option("--generations", type=click.IntRange(min=1, max=10**9), default=None, help="ES strategies: estimation generations in all. [default: the scale's]")
@ITERATIONS
@SCALE
@SEED
@click.option("--out", type=str, required=True, help="Output folder.")
@STRATEGY
@METRIC
@EXPLORATION
@MODEL
@HIDDEN
@refit_options
@observation_options
@actor_options
def observe(env: str, actor_spec: str, actor_timeout: float, trajectories: int | None, generations: int | None, iterations: int | None, scale: str, seed: int, out: str, strategy: str | None, metric: str | None, exploration: str | None, model: str | None, hidden: tuple[int, ...] | None, refitting: dict[str, Any], observation: dict[str, Any], embodiment: dict[str, Any]) -> None:
    """EEA against a given actor; writes OUT/report.json and OUT/models/."""
    from . import pipeline
    from .actors import load_actor

    from .outdir import Output

    world = _world(env)
    config = _configure(
        scale, env, world, strategy, observation, embodiment, trajectories=trajectories, generations=generations, metric=metric,
        exploration=exploration, lm_iterations=iterations, model=model, hidden=hidden, **refitting,
    )
    # whatever the actor writes goes to standard error, as robotom's own messages do
    with Output(out) as place, _actor_output_to_stderr():  # checked and locked before any work
        actor = load_actor(actor_spec, world, timeout=actor_timeout)
        _compile_ahead([config.observer.strategy])
        outcome, seconds = _run_into(place, world, scale, lambda bar: pipeline.observe(world, actor, seed, config, bar),
                                     actor={"spec": actor_spec})
    _summary(outcome.report, seconds)
    click.echo(f"wrote {place.path}/report.json, models/", err=True)


@main.command()
@ENV
@click.option("--controller", "spec", required=True, metavar="SPEC", help="A controller file or a Python callable MODULE:NAME.")
@ACTOR_TIMEOUT
@click.option("--light", nargs=2, type=COORDINATE, required=True, metavar="X Y", help="Light position (cm, within 1e6 of the origin).")
@click.option("--start", nargs=3, type=COORDINATE, default=(0.0, 0.0, 0.0), metavar="X Y HEADING", help="Start pose (cm, cm, rad; within 1e6). [default: 0 0 0]")
@click.option("--steps", type=click.IntRange(min=1, max=1_000_000), default=None, help="Steps. [default: the world's]")
@click.option("--trap", nargs=2, type=COORDINATE, default=None, metavar="X Y", help="Trap position (cm, within 1e6), felt by trap sensors.")
@click.option("--world", "engine", type=click.Choice(world_choices()), default="fast", show_default=True, help="Where the robot lives: the fast simulator or an engine (enki: e-puck, physx: cars).")
@click.option("--engine-noise/--no-engine-noise", default=True, show_default=True, help="The engine's own noise (Enki's wheel speeds), seeded.")
def simulate(env: str, spec: str, actor_timeout: float, light: tuple[float, float], start: tuple[float, float, float], steps: int | None, trap: tuple[float, float] | None, engine: str, engine_noise: bool) -> None:
    """Print one trajectory as CSV: t (s), x, y (cm), heading (rad)."""
    from .actors import load_actor, observe_actor
    from .embodiment import EmbodimentConfig
    from .engines import engine_world
    from .worlds import Scene

    EmbodimentConfig(engine=engine, engine_noise=engine_noise)  # checked: noise to turn off where there is none
    world = engine_world(_world(env), engine, engine_noise)
    if trap is not None and not world.trap_sensors:
        click.echo(f"robotom: note: {env} has no trap sensors, so --trap changes nothing "
                   "(a world that senses traps: --env car-trap)", err=True)
    with _actor_output_to_stderr() as csv:  # whatever the actor writes goes to standard error
        actor = load_actor(spec, world, timeout=actor_timeout)
        scene = Scene.make([light], None if trap is None else [trap], [start])
        traj = observe_actor(world, actor, scene, steps)[0]  # a pose that overflows is an error, not a row of nan
        lines = ["t,x,y,heading"]
        for i, (x, y, h) in enumerate(traj):
            lines.append(f"{i * world.dt:.6g},{x:.6f},{y:.6f},{h:.6f}")
        click.echo("\n".join(lines), file=csv)


@contextlib.contextmanager
def _actor_output_to_stderr() -> Iterator[Any]:
    """File descriptor 1 sent to standard error while actor code may run (so an actor's
    threads and ``os.write(1, ...)`` cannot reach standard output), and a stream to the real
    standard output for robotom's own; restored afterwards. Where standard output is not the
    process's (an embedding program's stream, the tests' capture), that stream, untouched."""
    import io
    import os

    try:
        real = sys.stdout.fileno() == 1
    except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
        real = False
    if not real:
        yield None
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    out = os.fdopen(os.dup(saved), "w", encoding=sys.stdout.encoding, errors=sys.stdout.errors)
    try:
        yield out
        out.flush()
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        out.close()


@main.command()
@ENV
@click.option("--seeds", type=click.IntRange(min=1, max=10000), default=20, show_default=True, help="Observer runs (seeds FIRST..FIRST+N-1).")
@click.option("--first-seed", type=click.IntRange(min=0, max=2**31 - 1), default=0, show_default=True, help="The first seed (FIRST): another block of seeds, for actors a choice was not made on.")
@click.option("--strategy", default=None, callback=choices_of(strategy_names), help="Comma-separated strategies to compare. [default: that of run, for each --model class]")
@click.option("--metric", default=None, callback=choices_of(metric_names), help="Comma-separated trajectory distances to compare.")
@click.option("--exploration", default=None, callback=choices_of(exploration_names), help="Comma-separated: eea, random.")
@click.option("--actor", "actor_spec", default=None, metavar="SPEC", help="A fixed actor (file or MODULE:NAME). [default: each seed's learned actor, as `run` makes it]")
@ACTOR_TIMEOUT
@click.option("--threshold", type=FiniteFloat(min=0, min_open=True), default=0.1, show_default=True, help="Success: best model's held-out error at most this fraction of the actor's path extent.")
@click.option("--trajectories", type=click.IntRange(min=1, max=1000), default=None, help="Trajectories in the bank at the end.")
@click.option("--generations", type=click.IntRange(min=1, max=10**9), default=None, help="ES strategies: estimation generations in all.")
@ITERATIONS
@SCALE
@click.option("--out", type=str, default=None, help="Write OUT/study.json (rows and summary), OUT/study.md, each run in OUT/rows/ (its time in OUT/timings/, the mean per variant in OUT/timings.json); the same command after a kill, or with more --seeds, runs only the runs not done.")
@click.option("--model", default=None, callback=choices_of(model_names), help="Comma-separated model classes to compare: any of run's --model (`robotom run --help`; auto and auto+clip choose the class from the bank in each run); a name not known is an error that lists them.")
@HIDDEN
@refit_options
@observation_options
@actor_options
@LIGHT_ANGLES
def study(env: str, seeds: int, first_seed: int, strategy, metric, exploration, actor_spec, actor_timeout, threshold, trajectories, generations, iterations, scale, out, model, hidden, refitting, observation, embodiment, light_angles) -> None:
    """Observer reliability over many seeds: success rate, errors, time."""
    from . import study as st
    from .actors import identity, load_actor
    from .io import atomic_write_json, atomic_write_text
    from .outdir import Output
    from .progress import TerminalProgress
    from .provenance import code_digest

    world = _world(env)
    config = _configure(scale, env, world, None, observation, embodiment, light_angles, trajectories=trajectories, generations=generations, lm_iterations=iterations, hidden=hidden, **refitting)
    obs = config.observer
    variant_list = st.variants(strategy or [obs.strategy], metric or [obs.metric], exploration or [obs.exploration], model or [obs.model])
    if not strategy and not config.observation.exact:  # each class its own default (oe-pf fits only networks)
        variant_list = st.default_strategies(variant_list, world)
    from .pipeline import knowing_its_tracker, refits_checked

    for v in variant_list:  # each variant's refits as run would check them, before the output folder is made
        refits_checked(knowing_its_tracker(st.configure(config, v)), world)
    # checked and locked before any work; whatever the actor writes goes to standard error, the table to standard output
    with Output(out, "study") if out is not None else contextlib.nullcontext() as place, _actor_output_to_stderr() as stdout:
        actor = load_actor(actor_spec, world, timeout=actor_timeout) if actor_spec else None
        _compile_ahead(dict.fromkeys(v.strategy for v in variant_list))
        bar = TerminalProgress()
        # with --out, each finished run is kept in the work folder beside it: the same command resumes
        work = place.work_folder() if place is not None else None
        block = range(first_seed, first_seed + seeds)
        made_of = {"env": env, "actor": actor_spec, "scale": scale, "threshold": threshold, "config": config.to_dict(),
                   "code": code_digest()}  # rows kept by other code are run again, not mixed in
        if actor is not None:  # what the actor is, not only its name: rows of an actor since changed are run again
            made_of["actor_identity"] = identity(actor)
        try:
            rows = st.study(world, list(block), config, variant_list, actor, threshold, bar, work, made_of)
        finally:
            bar.close()
        timings = st.timings(rows)  # seconds: not part of the (reproducible) result files
        rows = [{k: v for k, v in r.items() if k != "seconds"} for r in rows]
        summary = st.summarise(rows)
        curves = st.by_trajectories(rows)
        label = env + (f" ({actor_spec})" if actor_spec else "")
        if first_seed:  # another block than the usual 0..N-1: the table says which
            label += f", seeds {block.start}-{block.stop - 1}"
        if config.embodiment.engine != "fast":
            from .tables import ENGINE_LABELS

            label += f", actor in {ENGINE_LABELS.get(config.embodiment.engine, config.embodiment.engine)}"
        table = st.markdown_table(summary, label)
        table += "\n\nHeld-out error of the best model (cm), median (quartiles) over seeds, against trajectories in the bank:\n\n"
        table += st.trajectories_table(curves)
        table += ("\n\nSearch or information: mean distance (cm) of the best model and of the actor itself from every "
                  "position the observer saw in the bank, and the failed runs whose best model is more than "
                  f"{st.SEARCH_GAP:g} times as far as the actor (the search missed a model the data allow):\n\n")
        table += st.search_table(summary)
        near = st.predictability_table(summary)
        if near:
            eps = [st.eps_label(e) for e in st.NEAR_EPS]
            table += ("\n\nHow predictable the actors are: the held-out error (cm) of the actor itself with every weight "
                      f"changed by a relative {', '.join(eps[:-1])} and {eps[-1]} (a model that near the actor errs so much), "
                      f"the runs in which even the actor {eps[-1]} off fails the success criterion, and the failed runs whose "
                      "best model errs more than it:\n\n" + near)
        chosen = st.selection_table(summary)
        if chosen:
            table += "\n\nThe model class chosen from the bank (`--model auto`), and the share of those runs that succeeded:\n\n" + chosen
        paired = st.paired_exploration(rows)
        if paired:
            table += "\n\n" + st.paired_table(paired)
        click.echo(table, file=stdout)  # shown even if the disk then refuses the files
        click.echo("\n".join(f"{label}: {sec:.1f} s of observer per run" for label, sec in timings.items()), err=True)
        if work is not None:
            st.keep_only(work, variant_list, block)  # the result holds this study's runs, and no others
            atomic_write_json(work / "study.json", {**made_of, "seeds": [block.start, block.stop - 1], "summary": summary, "by_trajectories": curves, "paired_exploration": paired, "rows": rows})
            atomic_write_text(work / "study.md", table + "\n")
            atomic_write_json(work / "timings.json", timings)
            place.commit(work)


@main.command()
@ENV
@click.option("--tracks", "tracks_file", required=True, metavar="FILE.csv", help="Recorded trajectories: CSV with columns trajectory,t,x,y,light_x,light_y and optional heading, trap_x, trap_y (README: Recorded tracks).")
@ITERATIONS
@SCALE
@SEED
@click.option("--out", type=str, required=True, help="Output folder.")
@STRATEGY
@MODEL
@HIDDEN
@refit_options
@click.option("--track-noise", type=FiniteFloat(min=MIN_NOISE, max=MAX_NOISE), default=None, metavar="CM",
              help="The tracker's accuracy (cm on x and y): with it --strategy oe-pf reconstructs a car's poses by particles (README: The particle smoother).")
def fit(env: str, tracks_file: str, iterations: int | None, scale: str, seed: int, out: str, strategy: str | None, model: str | None, hidden: tuple[int, ...] | None, refitting: dict[str, Any], track_noise: float | None) -> None:
    """Fit models to trajectories recorded elsewhere; writes OUT/models/best.json and OUT/report.json."""
    from . import pipeline
    from .outdir import Output
    from .tracks import MAX_GAP_STEPS, SPARSE_GAP_STEPS, read_tracks

    world = _world(env)
    recorded = read_tracks(tracks_file, world)  # checked before any work
    if recorded.traps and not world.trap_sensors:
        click.echo(f"robotom: note: {env} has no trap sensors, so the file's trap_x and trap_y are not used "
                   "(a world that senses traps: --env car-trap)", err=True)
    from .config import noisy_default

    # recorded tracks are never exact poses: the world's noisy default unless another strategy is named
    observation = {"positions_only": None if recorded.headings else True}
    config = _configure(scale, env, world, strategy or noisy_default(world, model), observation, lm_iterations=iterations, model=model, hidden=hidden, **refitting,
                        track_noise=track_noise)
    if recorded.median_gap > SPARSE_GAP_STEPS:
        click.echo(f"robotom: note: the file's frames are {recorded.median_gap * world.dt:g} s apart in the median "
                   f"({recorded.median_gap:g} steps of the world), {recorded.steps} steps in all: t is read in seconds "
                   "(times in milliseconds would make a fit 1000 times as long)", err=True)
    if recorded.unused:
        click.echo(f"robotom: note: {recorded.unused} of the file's {recorded.given} frames are at no step of the world "
                   f"({world.dt:g} s) and too far from the frames around it to interpolate (more than "
                   f"{MAX_GAP_STEPS:g} steps apart), so they are not used (README: Recorded tracks)", err=True)
    if recorded.headings and not config.observer.search.fits_headings(config.observer):
        click.echo(f"robotom: note: {config.observer.strategy} fits positions, so the file's headings after each start "
                   "are not used (--strategy lm fits the reported poses, headings included)", err=True)
    with Output(out) as place:  # checked and locked before any work
        _compile_ahead([config.observer.strategy])
        outcome, seconds = _run_into(
            place, world, scale, lambda bar: pipeline.fit(world, recorded, seed, config, bar, source=Path(tracks_file).name)
        )
    f = outcome.report["fit"]
    lines = [_observer_line(outcome.report),
             f"fitted {len(recorded.scene)} trajectories ({recorded.frames} frames), "
             "mean distance between free-running prediction and recorded positions (cm):"]
    for k in ("straight_line", "tom_single", "tom_ensemble"):
        lines.append(f"  {k:<14} {f[k]['mean']:8.2f}")
    if "noise_floor" in f:  # --track-noise: what the actor itself would score, so the search can be judged
        ratio = f["over_noise_floor"]
        lines.append(f"  {'noise floor':<14} {f['noise_floor']:8.2f}  (the tracker's noise alone; the best model is "
                     + (f"{ratio:.2f} times as far" if ratio is not None else "not finite") + ")")
    lines.append(f"  ({seconds:.1f} s)")
    chosen = outcome.report.get("model_selection")
    if chosen is not None:
        lines.append(f"model class chosen: {chosen['chosen']} ({_scores(chosen)} cm){_refits_note(chosen)}")
    click.echo("\n".join(lines), err=True)
    click.echo(f"wrote {place.path}/report.json, models/", err=True)


@main.command()
@click.option("--out", type=str, required=True, help="Output folder; an existing one is resumed.")
@SCALE
@click.option("--runs", type=click.IntRange(min=1, max=1000), default=5, show_default=True, help="Runs per world (the paper: 5).")
@click.option("--envs", default=None, help="Comma-separated worlds. [default: car,car-trap,epuck; with --world ENGINE, the worlds that engine holds]")
@SEED
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Parallel runs. [default: all cores]")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True, help="Local process pool, or Ray (pip install 'robotom[ray]').")
@click.option("--address", default=None, metavar="ADDR", help="With --executor ray: an existing cluster's address.")
@STRATEGY
@METRIC
@click.option("--verbose", is_flag=True, help="Print a line per finished run.")
@observation_options
@actor_options
def reproduce(out, scale, runs, envs, seed, workers, executor, address, strategy, metric, verbose, observation, embodiment) -> None:
    """Table 3, Figures 7-12 and EEA vs random, over several runs per world."""
    import os

    from . import reproduce as rp
    from .progress import TerminalProgress

    if envs is None:
        from .engines import ENGINES

        engine = embodiment.get("engine") or "fast"
        envs = ",".join(ENGINES[engine].worlds) if engine in ENGINES else "car,car-trap,epuck"
    env_list = comma_names(envs, param_hint="--envs")
    if not env_list:
        raise click.BadParameter("no world given", param_hint="--envs")
    from .observation import ObservationConfig

    from .config import RunConfig, embodied

    seen = ObservationConfig(**{k: v for k, v in observation.items() if v is not None})  # checked before any work
    actor = embodied(RunConfig(), **embodiment).embodiment
    for e in env_list:
        w = _world(e)
        seen.stride(w.dt, w.steps)
    if address and executor != "ray":
        raise click.BadParameter("--address needs --executor ray", param_hint="--address")
    workers = workers or os.cpu_count() or 1
    bar = TerminalProgress()
    t0 = time.monotonic()

    def progress(phase: str, done: int, total: int) -> None:
        bar(phase, done, total)
        if verbose and done:
            click.echo(f"\n{done}/{total} runs done ({time.monotonic() - t0:.0f} s)", err=True)

    try:
        result = rp.reproduce(out, env_list, runs, scale, seed, workers, executor, address, strategy, metric, progress, observation=seen, embodiment=actor)
    finally:
        bar.close()
    click.echo(rp.table3_markdown(result["table3"]))
    click.echo()
    click.echo(rp.active_vs_passive_markdown(result["active_vs_passive"]))
    click.echo(f"\nwrote {out}/table3.md, table3.csv, table3.json, active_vs_passive.md, figures/ ({time.monotonic() - t0:.0f} s)", err=True)


@main.command()
@ENV
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def info(env: str, as_json: bool) -> None:
    """The world's parameters: dt, steps, light distance, sensors, body limits (and which of them --actor-body may change), and the observer's default on a camera's track."""
    from .config import noisy_default
    from .embodiment import body_fields

    world = _world(env)
    d = {**world.describe(), "body_parameters": body_fields(world), "noisy_strategy": noisy_default(world)}
    if as_json:
        click.echo(json.dumps(d, indent=2, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))
        return

    def flat(prefix: str, obj: Any) -> list[str]:
        if isinstance(obj, dict):
            return [line for k, v in obj.items() for line in flat(f"{prefix}{k}.", v)]
        return [f"{prefix[:-1]:<28} {obj}"]

    click.echo("\n".join(flat("", d)))


@main.command("compare-worlds")
@ENV
@click.option("--world", "engines", default=None, callback=choices_of(lambda: _engines()), help="Comma-separated engines to compare with the fast world. [default: every engine that holds ENV]")
@click.option("--controllers", type=click.IntRange(min=1, max=10000), default=20, show_default=True, help="Random networks compared (weights from N(0, 1)).")
@click.option("--lights", type=click.IntRange(min=1, max=10000), default=8, show_default=True, help="Lights, at random angles in the world's range.")
@SEED
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def compare_worlds(env: str, engines: list[str] | None, controllers: int, lights: int, seed: int, as_json: bool) -> None:
    """How well the fast world models the engines: per-step position gap of the same controllers under the same lights, and the fast world's body parameters fitted to the engine."""
    from .engines import ENGINES, check_engine
    from .engines.calibrate import Probe, agreement, calibrate

    world = _world(env)
    if controllers * lights > MAX_COMPARED:  # every path is held in memory several times over
        _fail(f"--controllers x --lights is at most {MAX_COMPARED} paths (asked for {controllers * lights})")
    names = engines or [n for n, spec in ENGINES.items() if env in spec.worlds]
    if not names:
        held = "; ".join(f"{n}: {', '.join(s.worlds)}" for n, s in ENGINES.items())
        _fail(f"no engine holds {env} (engines and their worlds: {held})")
    probe = Probe(controllers=controllers, lights=lights, seed=seed)
    out = {}
    for name in names:
        check_engine(name, env)
        t0 = time.monotonic()
        out[name] = {"agreement": agreement(world, name, probe), "calibration": calibrate(world, name, probe),
                     "seconds": time.monotonic() - t0}
    if as_json:
        click.echo(json.dumps({"env": env, "controllers": controllers, "lights": lights, "seed": seed,
                               "steps": world.steps, "engines": out}, indent=1))
        return
    for name, d in out.items():
        a, c = d["agreement"], d["calibration"]
        click.echo(f"{env} in {name} against robotom's fast {env}: {controllers} random networks x {lights} lights, "
                   f"{world.steps} steps (paths {a['path_extent_cm']:.1f} cm across on average)")
        click.echo(f"  {'per-step position gap (cm)':<32}{'mean':>8}{'median':>8}{'p90':>8}{'max':>8}{'at the end':>12}")
        for label in ("noise_off", "noise_on") if ENGINES[name].noisy else ("noise_off",):
            g = a[label]
            click.echo(f"  {'free running, ' + label.replace('_', ' '):<32}{g['mean_cm']:8.3f}{g['median_cm']:8.3f}"
                       f"{g['p90_cm']:8.3f}{g['max_cm']:8.3f}{g['final_mean_cm']:12.3f}")
        if not ENGINES[name].noisy:
            click.echo(f"  ({name} draws nothing at random: no noise of its own)")
        o = a["onestep"]
        click.echo(f"  {'one step from the engine pose':<32}{o['mean_cm']:8.3f}{'':>8}{'':>8}{o['max_cm']:8.3f}")
        fitted = ", ".join(f"{k} {c['default'][k]:g} -> {c['fitted'][k]:.4g}" for k in c["parameters"])
        click.echo(f"  calibration (fast world's body fitted to {c['transitions']} engine steps): {fitted}; "
                   f"one-step RMS {c['rms_onestep_default']:.4f} -> {c['rms_onestep_fitted']:.4f} cm")
        click.echo(f"  ({d['seconds']:.1f} s)")


#: paths compare-worlds runs at most (controllers x lights): about 0.5 GB of poses in the e-puck's world
MAX_COMPARED = 40_000


def _engines() -> tuple[str, ...]:
    from .engines import ENGINES

    return tuple(ENGINES)


def _kernel_worlds() -> tuple[str, ...]:
    from .worlds import WORLDS, make_world

    return tuple(n for n in WORLDS if make_world(n).kernel_spec() is not None)


@main.command()
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
@click.option("--env", "envs", default=None, callback=choices_of(lambda: _kernel_worlds()), help="Comma-separated worlds (those with kernels). [default: car, car-trap, epuck]")
@click.option("--lights", default="1,4,12,20", show_default=True, metavar="K[,K..]", help="Comma-separated numbers of lights.")
@click.option("--candidates", type=click.IntRange(min=1, max=100000), default=40, show_default=True, help="Candidates timed side by side.")
@click.option("--min-seconds", type=FiniteFloat(min=0), default=0.2, show_default=True, help="Repeat each timing at least this long (the best counts).")
@click.option("--no-jax", is_flag=True, help="Leave out JAX even when it is installed.")
@click.option("--no-engines", is_flag=True, help="Leave out the engines (Enki, PhysX) even when they are installed.")
def bench(as_json: bool, envs: list[str] | None, lights: str, candidates: int, min_seconds: float, no_jax: bool, no_engines: bool) -> None:
    """Time the observer's inner loops against the NumPy reference and JAX, in candidate-steps per second."""
    from . import bench as b
    from .jaxmodel import jax_available

    try:
        ks = tuple(int(k) for k in lights.split(","))
    except ValueError:
        ks = ()
    if not ks or any(k < 1 or k > 10000 for k in ks):
        _fail(f"--lights wants comma-separated whole numbers from 1 to 10000, not {lights!r}")
    config = b.BenchConfig(envs=tuple(envs) if envs else b.BenchConfig.envs, candidates=candidates, lights=ks,
                           min_seconds=min_seconds, jax=not no_jax, engines=not no_engines)
    if not as_json and config.jax and not jax_available():
        click.echo("JAX is not installed (pip install 'robotom[jax]'): its column stays empty", err=True)
    rows = b.bench(config, progress=lambda msg: click.echo(f"timing {msg}", err=True) if not as_json else None)
    if as_json:
        click.echo(json.dumps(rows, indent=1))
    else:
        click.echo(b.format_table(rows))
        click.echo("\nmillions of candidate-steps per second, best of repeated timings on every side"
                   " (engines: thousands of robot-steps per second)", err=True)


if __name__ == "__main__":  # pragma: no cover
    main()
