"""Calling untrusted actor code: outputs checked strictly, exits, timeouts, prints."""

import signal
import sys

import numpy as np
import pytest

from robotom.actors import CallableActor
from robotom.errors import ActorError
from robotom.guard import GuardedCalls, call_actor, check_outputs, check_timeout

NEEDS_ALARM = pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="the actor timeout needs SIGALRM")


@pytest.mark.parametrize(
    "out, message",
    [
        (None, "returned None, expected 2 numbers"),
        (0.5, "returned a single float, expected 2 numbers"),
        (np.float64(0.5), "returned a single float64"),
        ("ab", "returned a single str"),
        (1j, "returned a complex number"),
        (np.array([0.5, 1j]), "returned a complex number"),
        (np.array([[0.5, 0.1]]), r"returned an array of shape \(1, 2\), expected 2 numbers"),
        (np.array(["a", "b"]), "returned values of type <U1"),
        (np.array([True, False]), "returned booleans"),
        (np.zeros(3), "returned 3 values, expected 2"),
        ([0.5], "returned 1 values, expected 2"),
        ((0.5, [0.1]), r"nested sequence \(value 1 is a list\)"),
        ([0.5, np.array([0.1])], "nested sequence"),
        ([0.5, 10**400], r"integer out of float range \(value 1\)"),
        ([0.5, float("inf")], r"non-finite output \[0.5, inf\]"),
        (np.array([0.5, np.nan]), "non-finite"),
        (iter([0.5, 0.1]), "returned a single list_iterator"),
        ({"a": 1, "b": 2}, "returned a single dict"),
    ],
)
def test_outputs_that_are_not_n_numbers_are_refused(out, message):
    with pytest.raises(ActorError, match=message):
        check_outputs(out, 2, "m:f")


def test_numbers_of_any_real_kind_are_taken_and_clipped():
    from fractions import Fraction

    for out in ([0.5, 2], (np.float32(0.5), np.int64(2)), np.array([0.5, 2.0], dtype=np.float32), [Fraction(1, 2), 2.0]):
        np.testing.assert_array_equal(check_outputs(out, 2, "m:f"), [0.5, 1.0])


@NEEDS_ALARM
def test_a_call_past_its_timeout_is_stopped_and_the_handler_restored():
    handler = signal.getsignal(signal.SIGALRM)

    def spins(sensors):
        while True:
            pass

    with pytest.raises(ActorError, match=r"^actor m:f did not return within 0.05 s$"):
        call_actor(CallableActor(spins, "m:f", timeout=0.05), np.zeros(2), 2)
    assert signal.getsignal(signal.SIGALRM) is handler
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    # A callable without a timeout is not timed; GuardedCalls may give one.
    with GuardedCalls(lambda s: [0.1, 0.2], 2, name="fast", timeout=1.0) as call:
        assert call(np.zeros(2)).tolist() == [0.1, 0.2]
        assert signal.getsignal(signal.SIGALRM) is not handler  # installed once for the loop
    assert signal.getsignal(signal.SIGALRM) is handler


@pytest.mark.parametrize(
    "exc, message",
    [
        (SystemExit(), r"called sys.exit\(\)$"),
        (SystemExit("bye\nnow"), r"called sys.exit\('bye\\nnow'\)$"),
        (GeneratorExit("odd"), "raised GeneratorExit: odd"),
        (RuntimeError(), "raised RuntimeError$"),
    ],
)
def test_what_an_actor_raises_becomes_one_line(exc, message):
    def actor(sensors):
        raise exc

    with pytest.raises(ActorError, match=message) as info:
        call_actor(CallableActor(actor, "m:f"), np.zeros(2), 2)
    assert str(info.value).startswith("actor m:f ") and "\n" not in str(info.value)


def test_an_exception_whose_message_cannot_be_made_is_still_named():
    class Weird(Exception):
        def __str__(self):
            raise ValueError("no")

    def actor(sensors):
        raise Weird

    with pytest.raises(ActorError, match=r"raised Weird: \(its message cannot be shown\)"):
        call_actor(CallableActor(actor, "m:f"), np.zeros(2), 2)


def test_stdout_is_restored_even_if_the_actor_replaces_it(capsys):
    def actor(sensors):
        sys.stdout = None
        return [0.0, 0.0]

    saved = sys.stdout
    call_actor(CallableActor(actor, "m:f"), np.zeros(2), 2)
    assert sys.stdout is saved


@pytest.mark.parametrize("timeout", [0, -1, float("nan"), float("inf"), "10", True])
def test_the_timeout_must_be_a_positive_finite_number(timeout):
    with pytest.raises(ValueError, match="actor timeout"):
        check_timeout(timeout)
    with pytest.raises(ValueError, match="actor timeout"):
        CallableActor(print, "m:f", timeout)
    assert check_timeout(None) is None and check_timeout(2) == 2.0
