"""robotom.fastmath: the kernels' arctangent, sine and cosine, within their stated errors."""

import math

import numpy as np
from numba import njit

from robotom.fastmath import atan, sincos

ATAN_REL = 6e-16  # stated in robotom.fastmath
SINCOS_ABS = 2e-16
L = np.longdouble  # extended precision (64-bit significand here): the exact values to compare with


@njit(error_model="numpy")
def atans(x):
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = atan(x[i])
    return out


@njit(error_model="numpy")
def sincoses(x):
    s, c = np.empty_like(x), np.empty_like(x)
    for i in range(x.shape[0]):
        s[i], c[i] = sincos(x[i])
    return s, c


def test_longdouble_is_more_precise_than_double():
    assert np.finfo(L).eps < 1e-18  # else the comparisons below would measure nothing


def test_atan_is_within_its_stated_error_everywhere():
    rng = np.random.default_rng(0)
    x = np.concatenate([
        np.linspace(-10, 10, 400001),  # the network's usual range
        np.tan(np.pi / 8) + np.linspace(-1e-9, 1e-9, 2001),  # the reduction's switch points
        np.tan(3 * np.pi / 8) + np.linspace(-1e-9, 1e-9, 2001),
        rng.standard_normal(200000) * 1e3,
        np.geomspace(1e-300, 1e300, 20000), -np.geomspace(1e-300, 1e300, 20000),
    ])
    x = x[x != 0]
    exact = np.arctan(x.astype(L))
    err = np.abs((atans(x) - exact) / exact).max()
    assert err <= ATAN_REL
    assert err > 0  # it is an approximation: the check can fail


def test_atan_special_values():
    got = atans(np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -1.0]))
    assert got[0] == 0 and got[1] == 0
    assert got[2] == math.pi / 2 and got[3] == -math.pi / 2
    assert np.isnan(got[4])
    np.testing.assert_allclose(got[5:], [math.pi / 4, -math.pi / 4], rtol=ATAN_REL)
    # odd, and monotone across the reduction's switch points
    x = np.linspace(0, 5, 100001)
    assert np.array_equal(atans(-x), -atans(x))
    assert np.all(np.diff(atans(x)) >= 0)


def test_sincos_is_within_its_stated_error_for_headings_of_a_rollout():
    rng = np.random.default_rng(1)
    x = np.concatenate([
        np.linspace(-20, 20, 400001),
        np.arange(-64, 65) * (np.pi / 4),  # quadrant boundaries and octants
        rng.uniform(-1e5, 1e5, 200000),
    ])
    s, c = sincoses(x)
    assert np.abs(s - np.sin(x.astype(L))).max() <= SINCOS_ABS
    assert np.abs(c - np.cos(x.astype(L))).max() <= SINCOS_ABS
    assert np.abs(s * s + c * c - 1).max() < 1e-15


def test_sincos_special_values():
    s, c = sincoses(np.array([0.0, math.pi / 2, math.pi, -math.pi / 2, np.nan, np.inf]))
    assert s[0] == 0 and c[0] == 1
    np.testing.assert_allclose([s[1], c[2], s[3]], [1, -1, -1], rtol=0, atol=SINCOS_ABS)
    assert np.isnan(s[4]) and np.isnan(c[4]) and np.isnan(s[5]) and np.isnan(c[5])
