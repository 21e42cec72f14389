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


def on_stop_signal(signum: int, frame: object) -> None:
    """Handler for SIGINT (KeyboardInterrupt) and SIGTERM (:class:`Terminated`), installed by the command line."""
    import signal

    _stopped.append(signum)
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated


def check_terminated() -> None:
    """Raise the stop (KeyboardInterrupt or :class:`Terminated`) if a stop signal has come."""
    import signal

    if _stopped:
        raise KeyboardInterrupt if _stopped[0] == signal.SIGINT else Terminated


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
