"""Actors given as MODULE:NAME in the tests."""

import sys
import time

import numpy as np


def seeker(sensors):
    """Drive forward and steer towards the brighter side (car or e-puck)."""
    diff = sensors[0] - sensors[1]
    return [0.6, float(np.tanh(8 * diff))]


def wheels(sensors):
    """A crossed Braitenberg vehicle for the e-puck."""
    return [0.3 + sensors[1], 0.3 + sensors[0]]


def clipping_car(sensors):
    """A car that clips its commands (never used to set anything in robotom): speed falling with
    the light's brightness, steering proportional to the sensors' difference, both clipped."""
    bright = sensors[0] + sensors[1]
    return [min(1.0, max(-1.0, 1.3 - 1.1 * bright)), min(1.0, max(-1.0, 9.0 * (sensors[0] - sensors[1]) + 0.2))]


def raises(sensors):
    raise RuntimeError("motor driver failure")


def wrong_shape(sensors):
    return [0.1, 0.2, 0.3]


def returns_nan(sensors):
    return [float("nan"), 0.0]


def late_nan(sensors):
    # Fine for the probe (all sensors 0.5), NaN once a sensor drops below 0.4.
    return [0.5, float("nan") if sensors.min() < 0.4 else 0.0]


not_callable = 3


# -- untrusted code: each of these must end in a one-line ActorError ----------
def returns_none(sensors):
    return None


def returns_complex(sensors):
    return [0.5, 0.1 + 0.2j]


def returns_complex_array(sensors):
    return np.array([0.5, 0.1 + 0.2j])


def returns_huge_int(sensors):
    return [10**400, 0]


def returns_nested(sensors):
    return [[0.5], [0.1]]


def returns_strings(sensors):
    return ["1.5", "0.1"]  # np.asarray would read these as numbers


def returns_bools(sensors):
    return [True, False]


class _BadFloat:
    def __float__(self):
        raise ArithmeticError("no float for you")


def bad_float(sensors):
    return [_BadFloat(), 0.0]


def _is_probe(sensors):
    return bool(np.all(sensors == 0.5))


_calls = {"n": 0}


def exits_zero(sensors):
    """Passes load_actor's probe, then calls sys.exit(0) on the third step of a run."""
    _calls["n"] = 0 if _is_probe(sensors) else _calls["n"] + 1
    if _calls["n"] >= 3:
        sys.exit(0)
    return [0.5, 0.0]


def exits_five(sensors):
    sys.exit(5)


def raises_multiline(sensors):
    raise ValueError("first line\nsecond line\n" + "x" * 1000)


def sleeps_forever(sensors):
    """Fine for the probe, then never returns."""
    if not _is_probe(sensors):
        while True:
            time.sleep(3600)
    return [0.5, 0.0]


def prints(sensors):
    print("actor says hello")  # must go to standard error, not into simulate's CSV
    return [0.6, 0.0]


def fd_writer(sensors):
    """Writes to file descriptor 1 itself, and from a thread, as C code or a logger might."""
    import os
    import threading

    os.write(1, b"junk on fd 1\n")
    t = threading.Thread(target=lambda: print("thread spam"))
    t.start()
    t.join()
    return [0.5, 0.0]


_WRITES = [0]


def fd_writer_seeker(sensors):
    """A light seeker that writes to file descriptor 1 itself on its first calls (C code, a logger)."""
    import os

    if _WRITES[0] < 3:
        _WRITES[0] += 1
        os.write(1, b"junk on fd 1\n")
    return [0.5, float(sensors[1] - sensors[0])]


def control_chars(sensors):
    raise RuntimeError("bad\x00byte \x1b[31mred\x1b[0m")


# -- factories (MODULE:NAME()): a fresh actor for every trajectory ------------
class Counter:
    """Steers by how many steps it has taken: its path depends on its state being fresh."""

    def __init__(self):
        self.steps = 0

    def __call__(self, sensors):
        self.steps += 1
        return [0.5, 0.9 if self.steps > 10 else -0.9]


def counter():
    return Counter()


def shared_counter(sensors, _state=Counter()):
    """The same actor without a factory: its state carries over between trajectories."""
    return _state(sensors)


def factory_raises():
    raise RuntimeError("no actor today")


def factory_not_callable():
    return 3
