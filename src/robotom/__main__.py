"""``python -m robotom`` and the ``robotom`` console script.

The command line's module is imported here, inside a guard, so that a
Ctrl-C or SIGTERM that comes while Python is still importing ends with one
line and the conventional status (130, 143) like one that comes later, not
with a traceback.
"""

from __future__ import annotations

import signal
import sys


class _Stop(BaseException):
    pass


def _stop(signum: int, frame: object) -> None:
    raise _Stop


def run() -> None:
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        from .cli import main
    except KeyboardInterrupt:
        sys.stderr.write("\nrobotom: interrupted\n")
        raise SystemExit(130) from None
    except _Stop:
        sys.stderr.write("\nrobotom: terminated\n")
        raise SystemExit(143) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    main(prog_name="robotom")


if __name__ == "__main__":  # pragma: no cover
    run()
