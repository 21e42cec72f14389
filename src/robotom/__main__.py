"""``python -m robotom`` and the ``robotom`` console script.

Stop signals (Ctrl-C, SIGTERM, SIGHUP) are only recorded while the command
line's modules are imported and its options parsed: an exception raised in
the middle of an import can be turned into another one by Python or
swallowed. The stop is acted on once the command starts (see
:class:`robotom.cli.Command`), or here if it came during the import, with
one line and the conventional status (130, 143) and no traceback.

A process told to stop ends, after its exit handlers have run, without
Python's finalisation: an interrupted import or compilation (a half
initialised extension module, Numba's compiler threads) can crash that
(seen: SIGSEGV, SIGABRT), and CPython 3.11 turns a Ctrl-C that was raised
inside ``exec`` of a string (``dataclasses`` does that) into death by
SIGINT at the end whatever the status asked for.
"""

from __future__ import annotations

import os
import sys

from .errors import install_stop_handlers, note_stop_signal, restore_handlers, stop_status, stopped_by


def _stop_now() -> None:
    word, status = stop_status()
    sys.stderr.write(f"\nrobotom: {word}\n")
    raise SystemExit(status)


def _exit_now(status: object) -> None:
    """End the process with ``status`` after the exit handlers, skipping interpreter finalisation."""
    import atexit

    code = status if isinstance(status, int) else (0 if status is None else 1)
    try:
        atexit._run_exitfuncs()  # multiprocessing's clean-up among them
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):
                pass
        os._exit(code)


def run() -> None:
    restore = install_stop_handlers(note_stop_signal)
    try:
        try:
            from .cli import main
        except BaseException:
            if stopped_by() is not None:  # whatever the stop turned into while importing
                _stop_now()
            raise
        if stopped_by() is not None:
            _stop_now()
        main(prog_name="robotom")
    except SystemExit as exc:
        if stopped_by() is not None:
            _exit_now(exc.code)
        raise
    finally:
        restore_handlers(restore)


if __name__ == "__main__":  # pragma: no cover
    run()
