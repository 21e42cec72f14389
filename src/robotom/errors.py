"""User-facing errors.

Every problem caused by what a user gave robotom (an unknown world, a malformed
controller file, an actor that returns NaN, an out-of-range option) is raised
as :class:`RobotomError` with a one-line message that names what was wrong.
The command line prints that line and exits with status 2; it never shows a
traceback for these.
"""

from __future__ import annotations


class RobotomError(Exception):
    """A problem with the user's input, reported as one clear line."""


class ActorError(RobotomError):
    """An actor (a controller file or a ``MODULE:NAME`` callable) misbehaved."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process is so that everything unwinds (workers, staging folders).

    A ``KeyboardInterrupt``, so that it passes through ``except Exception``
    and libraries that stop cleanly on Ctrl-C (Ray's waits) stop cleanly on
    it too; the command line tells the two apart. :func:`on_stop_signal` also records the signal, and
    :func:`check_terminated` raises it again at the points that must not be
    passed once the process was told to stop (committing a result), in case
    the first raise landed where Python swallows exceptions (a finaliser).
    """


_stopped: list[int] = []  #: the stop signals that have come


def note_stop_signal(signum: int, frame: object) -> None:
    """Handler that only records a stop signal, for the time the command line is starting.

    While Python imports modules and click parses options, a
    ``KeyboardInterrupt`` can land where Python turns it into something
    else (a ``RuntimeError`` from a class being created, an exception
    ignored in an import lock's callback, after which the run would go on).
    So the stop waits, recorded, until :func:`check_terminated` raises it
    once the command starts.
    """
    _stopped.append(signum)


def on_stop_signal(signum: int, frame: object) -> None:
    """Handler for SIGINT (KeyboardInterrupt) and SIGTERM (:class:`Terminated`), installed once a command runs."""
    import signal

    _stopped.append(signum)
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated


STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")  #: the signals the command line ends cleanly on


def install_stop_handlers(handler) -> dict[int, object]:
    """Install ``handler`` for the stop signals (main thread only); returns what to restore.

    SIGINT is taken only where it has Python's default handler or one of
    robotom's (not where a parent made the process ignore it), SIGHUP only
    where it has the default action; SIGTERM always.
    """
    import signal
    import threading

    restore: dict[int, object] = {}
    if threading.current_thread() is not threading.main_thread():
        return restore
    ours = (note_stop_signal, on_stop_signal)
    for name in STOP_SIGNALS:
        signum = getattr(signal, name, None)
        if signum is None:
            continue
        current = signal.getsignal(signum)
        if name == "SIGINT" and current is not signal.default_int_handler and current not in ours:
            continue
        if name == "SIGHUP" and current is not signal.SIG_DFL and current not in ours:
            continue
        restore[signum] = signal.signal(signum, handler)
    return restore


def restore_handlers(restore: dict[int, object]) -> None:
    import signal

    for signum, handler in restore.items():
        signal.signal(signum, handler)  # type: ignore[arg-type]


def check_terminated() -> None:
    """Raise the stop (KeyboardInterrupt or :class:`Terminated`) if a stop signal has come."""
    import signal

    if _stopped:
        raise KeyboardInterrupt if _stopped[0] == signal.SIGINT else Terminated


def stop_status() -> tuple[str, int]:
    """The word and exit status for the stop that came: ("interrupted", 130) for Ctrl-C,
    ("terminated", 128 + signal) otherwise (143 for SIGTERM, 129 for SIGHUP)."""
    import signal

    signum = stopped_by()
    if signum is None or signum == signal.SIGINT:
        return "interrupted", 130
    return "terminated", 128 + int(signum)


def one_line(text: str, limit: int = 200) -> str:
    """``text`` on one line (whitespace runs become one space, other control characters escaped),
    at most ``limit`` characters."""
    text = " ".join(text.split())
    if not text.isprintable():
        text = "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def stopped_by() -> int | None:
    """The first stop signal that has come (SIGINT or SIGTERM), or None."""
    return _stopped[0] if _stopped else None
