"""Calling an actor: untrusted code, contained.

An actor given as ``MODULE:NAME`` is a user's code, run once per step.
Whatever it returns, raises or does ends in a one-line
:class:`~robotom.errors.ActorError` that names it:

* its output is checked strictly (:func:`check_outputs`): exactly
  ``n_outputs`` real numbers, finite and within float range; not None, not
  complex, not booleans, not strings, not nested sequences;
* an exception it raises, ``sys.exit()`` included, becomes an ActorError
  (``KeyboardInterrupt`` stays an interruption: a real Ctrl-C is not the
  actor's fault);
* one call that takes longer than the actor's ``timeout`` (seconds) is
  stopped (with ``SIGALRM``, so only in the main thread and where the
  platform has it; code stuck inside one long C call is stopped when that
  call returns);
* what it prints goes to standard error, so a command's standard output
  (``robotom simulate``'s CSV) stays clean.

:class:`GuardedCalls` is the one protected call: the probe in
:func:`robotom.actors.load_actor` and every step of
:meth:`robotom.worlds.World.observe` go through it (an engine-backed world
that overrides ``observe`` should too). It installs its ``SIGALRM`` handler
once per loop, not once per call; each call then costs two ``setitimer``
system calls and a swap of ``sys.stdout`` (about 1 us in all).
"""

from __future__ import annotations

import math
import numbers
import signal
import sys
import threading
from typing import Any, Callable

import numpy as np

from .errors import ActorError, one_line

#: seconds one call of a ``MODULE:NAME`` actor may take, unless told otherwise
DEFAULT_ACTOR_TIMEOUT = 10.0

_MAX_TIMER = 1e8  # s; setitimer overflows the platform's time_t well above this
_HAS_TIMER = hasattr(signal, "setitimer") and hasattr(signal, "SIGALRM")


_FROM_POLICY: Any = object()


class _Timeout(BaseException):
    """Raised in the actor's code by our SIGALRM handler (private)."""


class _BadOutput(Exception):
    """An output that is not ``n_outputs`` finite numbers (private)."""


def describe_exception(exc: BaseException) -> str:
    """``Type: message`` of an exception from user code, on one line, never raising."""
    try:
        msg = one_line(str(exc))
    except Exception:
        msg = "(its message cannot be shown)"
    name = type(exc).__name__
    return f"{name}: {msg}" if msg else name


def exit_call(exc: SystemExit) -> str:
    """``sys.exit(...)`` as the actor called it, short."""
    code = exc.code
    if code is None:
        return "sys.exit()"
    if isinstance(code, int) and not isinstance(code, bool):
        return f"sys.exit({code})"
    try:
        text = repr(code)
    except Exception:
        text = type(code).__name__
    return f"sys.exit({one_line(text, 80)})"


def check_timeout(timeout: Any) -> float | None:
    """``timeout`` as seconds (a finite number > 0) or None for no limit."""
    if timeout is None:
        return None
    if isinstance(timeout, bool) or not isinstance(timeout, numbers.Real):
        raise ValueError(f"actor timeout must be a number of seconds, not {type(timeout).__name__}")
    t = float(timeout)
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"actor timeout must be a finite number of seconds > 0, not {t!r}")
    return t


# -- the output ---------------------------------------------------------------
def _number(x: Any, i: int, n: int) -> float:
    """One motor value as a float; raises _BadOutput with what is wrong."""
    if isinstance(x, float):  # float and np.float64: the usual case, first
        return float(x)
    t = type(x)
    if t is int:
        try:
            return float(x)
        except OverflowError:
            raise _BadOutput(f"returned an integer out of float range (value {i})") from None
    if isinstance(x, (bool, np.bool_)):
        raise _BadOutput(f"returned a boolean (value {i}), expected {n} numbers")
    if isinstance(x, (complex, np.complexfloating)):
        raise _BadOutput(f"returned a complex number (value {i})")
    if isinstance(x, (str, bytes, bytearray)):
        raise _BadOutput(f"returned a {t.__name__} (value {i}), expected {n} numbers")
    if isinstance(x, (list, tuple, dict, set, frozenset)) or (isinstance(x, np.ndarray) and x.ndim > 0):
        raise _BadOutput(f"returned a nested sequence (value {i} is a {t.__name__}), expected {n} numbers")
    if isinstance(x, (numbers.Real, np.ndarray)) or hasattr(t, "__float__") or hasattr(t, "__index__"):
        try:
            return float(x)
        except OverflowError:
            raise _BadOutput(f"returned a number out of float range (value {i})") from None
        except Exception as exc:  # the object's own __float__: user code
            raise _BadOutput(f"returned a {t.__name__} whose float() raised {describe_exception(exc)}") from None
    raise _BadOutput(f"returned a {t.__name__} (value {i}), expected {n} numbers")


def _convert(out: Any, n: int) -> np.ndarray:
    """``out`` as ``n`` finite floats clipped to [-1, 1]; raises _BadOutput."""
    if out is None:
        raise _BadOutput(f"returned None, expected {n} numbers")
    if isinstance(out, (list, tuple)):
        if len(out) != n:
            raise _BadOutput(f"returned {len(out)} values, expected {n}")
        arr = np.array([_number(x, i, n) for i, x in enumerate(out)], dtype=np.float64)
    else:
        if isinstance(out, (bool, np.bool_)):
            raise _BadOutput(f"returned a boolean, expected {n} numbers")
        if isinstance(out, (complex, np.complexfloating)):
            raise _BadOutput("returned a complex number")
        if isinstance(out, (str, bytes, bytearray, dict, set, frozenset, numbers.Number)):
            raise _BadOutput(f"returned a single {type(out).__name__}, expected {n} numbers")
        try:
            arr = np.asarray(out)  # arrays, and array-likes (tensors) through __array__
        except Exception as exc:
            raise _BadOutput(
                f"returned a {type(out).__name__} that is not an array of numbers ({describe_exception(exc)})"
            ) from None
        if arr.ndim == 0:
            raise _BadOutput(f"returned a single {type(out).__name__}, expected {n} numbers")
        if arr.ndim > 1:
            raise _BadOutput(f"returned an array of shape {tuple(arr.shape)}, expected {n} numbers")
        if arr.shape[0] != n:
            raise _BadOutput(f"returned {arr.shape[0]} values, expected {n}")
        kind = arr.dtype.kind
        if kind == "c":
            raise _BadOutput("returned a complex number")
        if kind == "b":
            raise _BadOutput(f"returned booleans, expected {n} numbers")
        if kind == "O":
            arr = np.array([_number(x, i, n) for i, x in enumerate(arr)], dtype=np.float64)
        elif kind in "fiu":
            with np.errstate(over="ignore"):  # a float128 beyond float64 becomes inf: non-finite below
                arr = arr.astype(np.float64)
        else:
            raise _BadOutput(f"returned values of type {arr.dtype}, expected {n} numbers")
    if not np.all(np.isfinite(arr)):
        raise _BadOutput(f"returned a non-finite output {arr.tolist()}")
    return np.clip(arr, -1.0, 1.0)


def check_outputs(out: Any, n_outputs: int, name: str) -> np.ndarray:
    """Validate an actor's motor output and clip it to [-1, 1] (ActorError naming ``name`` if bad)."""
    try:
        return _convert(out, n_outputs)
    except _BadOutput as exc:
        raise ActorError(f"actor {name} {exc}") from None


def actor_name(policy: Any) -> str:
    name = getattr(policy, "name", None)
    if isinstance(name, str):
        return one_line(name)
    try:
        return one_line(repr(policy), 80)
    except Exception:
        return type(policy).__name__


# -- the call -----------------------------------------------------------------
class GuardedCalls:
    """Calls of one actor, each protected; enter once around a loop of calls::

        with GuardedCalls(policy, world.n_outputs) as call:
            for ...:
                outputs = call(sensors)   # n_outputs floats in [-1, 1], or ActorError

    ``timeout`` (seconds, None for none) defaults to ``policy.timeout`` if
    the policy has one (a :class:`robotom.actors.CallableActor`), else none.
    """

    def __init__(self, policy: Callable[[np.ndarray], Any], n_outputs: int, name: str | None = None,
                 timeout: Any = _FROM_POLICY) -> None:
        self.policy = policy
        self.n_outputs = int(n_outputs)
        self.name = actor_name(policy) if name is None else name
        self.timeout = check_timeout(getattr(policy, "timeout", None) if timeout is _FROM_POLICY else timeout)
        self._timer = False
        self._armed = False
        self._old_handler: Any = None

    def _on_alarm(self, signum: int, frame: Any) -> None:
        if self._armed:  # once per call, and never after the call ended
            self._armed = False
            raise _Timeout

    def __enter__(self) -> "GuardedCalls":
        self._timer = (
            self.timeout is not None
            and _HAS_TIMER
            and threading.current_thread() is threading.main_thread()
            and signal.getitimer(signal.ITIMER_REAL)[0] == 0  # nobody else is timing
        )
        if self._timer:
            self._old_handler = signal.signal(signal.SIGALRM, self._on_alarm)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._timer:
            self._timer = False
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old_handler)

    def __call__(self, sensors: np.ndarray) -> np.ndarray:
        saved = sys.stdout
        sys.stdout = sys.stderr  # what the actor prints must not mix with our output
        try:
            try:
                if self._timer:
                    self._armed = True
                    signal.setitimer(signal.ITIMER_REAL, min(self.timeout, _MAX_TIMER))  # type: ignore[type-var]
                return _convert(self.policy(sensors), self.n_outputs)  # both may run user code
            except _BadOutput as exc:
                raise ActorError(f"actor {self.name} {exc}") from None
            except (_Timeout, KeyboardInterrupt):
                raise
            except SystemExit as exc:
                raise ActorError(f"actor {self.name} called {exit_call(exc)}") from None
            except BaseException as exc:  # the actor is user code: name it
                raise ActorError(f"actor {self.name} raised {describe_exception(exc)}") from None
            finally:
                # From here on the handler raises nothing; before here (also while
                # a message above is made) the alarm lands in `except _Timeout`.
                self._armed = False
        except _Timeout:
            raise ActorError(f"actor {self.name} did not return within {self.timeout:g} s") from None
        finally:
            if self._timer:
                signal.setitimer(signal.ITIMER_REAL, 0)
            sys.stdout = saved


def call_actor(policy: Callable[[np.ndarray], Any], sensors: np.ndarray, n_outputs: int) -> np.ndarray:
    """One protected call of ``policy`` (see :class:`GuardedCalls`)."""
    with GuardedCalls(policy, n_outputs) as call:
        return call(sensors)
