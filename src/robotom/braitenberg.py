"""Hand-written actors that are not networks: Braitenberg-style vehicles.

Each is a plain function from a sensor vector ``[left light, right light,
...]`` (values in [0, 1]) to motor outputs in [-1, 1], usable anywhere an
actor is taken, e.g. ``robotom observe --env car --actor
robotom.braitenberg:car_curving``. The observer models them with its
networks, so they test identification of a controller it cannot represent
exactly.

* ``car_seeker``: steers towards the brighter side (with a slight left
  bias, so a light straight behind is not a dead end), slows down as the
  light gets brighter (a crossed, excitatory vehicle);
* ``car_curving``: the same with a steering bias that depends on the
  brightness, so it sweeps wide to the left before closing in: a curve no
  straight line can guess;
* ``epuck_seeker``: crossed excitatory wiring, each sensor drives the
  opposite wheel (the right wheel slightly faster, to break the tie);
* ``epuck_curving``: crossed wiring with unequal gains, so it spirals in.

Actors with state, given as factories (``MODULE:NAME()``: a fresh actor for
every trajectory), which no memoryless network the observer fits can
represent exactly:

* ``car_seeker_lag()``, ``epuck_seeker_lag()``: the seekers with motor lag
  0.8 (each output moves a fifth of the way to its command per step,
  :class:`MotorLag`);
* ``car_seeker_delay()``, ``epuck_seeker_delay()``: the seekers acting on
  the sensor reading of two steps before (:class:`SensorDelay`);
* ``car_seeker_slow()``: the car seeker with slow sensors, each reading a
  first-order filter of the light it senses (:class:`SensorLag`, 0.8): a
  state none of the observer's classes holds (the lagged network lags its
  outputs, the delayed one reads old values unfiltered), so it measures
  what the observer makes of an actor outside its classes (README,
  "Choosing the class from the data").
"""

from __future__ import annotations

import math

import numpy as np


def _bright(s: np.ndarray) -> float:
    return float(s[0] + s[1]) / 2.0


def car_seeker(s: np.ndarray) -> list[float]:
    turn = math.tanh(12.0 * (s[0] - s[1]) + 0.1)  # a slight left bias breaks the tie behind it
    return [0.8 - 0.6 * _bright(s), 0.6 * turn]


def car_curving(s: np.ndarray) -> list[float]:
    b = _bright(s)
    turn = math.tanh(10.0 * (s[0] - s[1]) + 0.6 - 1.2 * b)
    return [0.7 - 0.4 * b, 0.5 * turn]


def epuck_seeker(s: np.ndarray) -> list[float]:
    return [min(1.0, 0.2 + 2.0 * s[1]), min(1.0, 0.25 + 2.0 * s[0])]


def epuck_curving(s: np.ndarray) -> list[float]:
    return [min(1.0, 0.45 + 1.2 * s[1]), min(1.0, 0.15 + 2.4 * s[0])]


class MotorLag:
    """``actor`` whose outputs lag: ``out = lag * out + (1 - lag) * command`` each step, from 0."""

    def __init__(self, actor, lag: float = 0.8) -> None:
        if not 0.0 <= lag < 1.0:
            raise ValueError("lag must be in [0, 1)")
        self.actor, self.lag, self.out = actor, float(lag), None

    def __call__(self, s: np.ndarray) -> list[float]:
        command = np.asarray(self.actor(s), dtype=np.float64)
        self.out = (1.0 - self.lag) * command if self.out is None else self.lag * self.out + (1.0 - self.lag) * command
        return [float(v) for v in self.out]


class SensorDelay:
    """``actor`` acting on the sensor reading of ``steps`` steps before (the first reading until then)."""

    def __init__(self, actor, steps: int = 2) -> None:
        if steps < 0:
            raise ValueError("steps must be at least 0")
        self.actor, self.steps, self.past = actor, int(steps), []

    def __call__(self, s: np.ndarray) -> list[float]:
        self.past.append(np.array(s, dtype=np.float64))
        if len(self.past) > self.steps + 1:
            self.past.pop(0)
        return self.actor(self.past[0])


class SensorLag:
    """``actor`` whose sensors are slow: it acts on ``f = lag * f + (1 - lag) * reading`` each
    step, ``f`` starting at the first reading."""

    def __init__(self, actor, lag: float = 0.8) -> None:
        if not 0.0 <= lag < 1.0:
            raise ValueError("lag must be in [0, 1)")
        self.actor, self.lag, self.f = actor, float(lag), None

    def __call__(self, s: np.ndarray) -> list[float]:
        s = np.array(s, dtype=np.float64)
        self.f = s if self.f is None else self.lag * self.f + (1.0 - self.lag) * s
        return self.actor(self.f)


def car_seeker_lag() -> MotorLag:
    return MotorLag(car_seeker, 0.8)


def epuck_seeker_lag() -> MotorLag:
    return MotorLag(epuck_seeker, 0.8)


def car_seeker_delay() -> SensorDelay:
    return SensorDelay(car_seeker, 2)


def epuck_seeker_delay() -> SensorDelay:
    return SensorDelay(epuck_seeker, 2)


def car_seeker_slow() -> SensorLag:
    return SensorLag(car_seeker, 0.8)


#: name -> world, for the study and the tests
ACTORS = {
    "car_seeker": "car",
    "car_curving": "car",
    "epuck_seeker": "epuck",
    "epuck_curving": "epuck",
}
