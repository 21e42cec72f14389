"""Actors given as MODULE:NAME in the tests."""

import numpy as np


def seeker(sensors):
    """Drive forward and steer towards the brighter side (car or e-puck)."""
    diff = sensors[0] - sensors[1]
    return [0.6, float(np.tanh(8 * diff))]


def wheels(sensors):
    """A crossed Braitenberg vehicle for the e-puck."""
    return [0.3 + sensors[1], 0.3 + sensors[0]]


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
