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


def one_line(text: str, limit: int = 200) -> str:
    """``text`` on one line (whitespace runs become one space), at most ``limit`` characters."""
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."
