"""Branch-free arctangent, sine and cosine that the compiler can vectorise.

The kernels spend most of their time in transcendental functions: per
step a sine and a cosine of the heading and one arctangent per neuron
(Section 3: the transfer function is arctan). Numba calls the C library's
scalar ``atan``, ``sin`` and ``cos`` for ``math.*`` (there is no vector
math library in this build), and a loop with a call in it is not
vectorised. These functions are plain arithmetic with selects instead of
branches, so a loop over candidates that uses them runs on SIMD lanes
(compiled with ``error_model="numpy"``: under Python's error model a
division checks for zero and raises, a branch that stops vectorisation).

Accuracy, stated and tested (``tests/test_fastmath.py``, against NumPy's
functions in extended precision over dense grids, and at special values):

- :func:`atan`: relative error at most 6e-16 (measured 5.1e-16, just
  above tan(pi/8), where pi/4 + atan(z) cancels; under three units in the
  last place) everywhere, 0 at 0 (the sign of a zero is
  not kept), +-pi/2 at +-inf, NaN for NaN. Reduction:
  ``|x| > tan(3 pi/8)``: ``atan x = pi/2 + atan(-1/|x|)``; ``|x| >
  tan(pi/8)``: ``pi/4 + atan((|x| - 1)/(|x| + 1))`` (one division either
  way), leaving ``|z| <= tan(pi/8)``, where ``atan z = z + z u P(u)``,
  ``u = z^2``, with ``P`` of degree 11: a least-squares fit, weighted by
  ``u``, to ``(atan z - z) / (z u)`` computed in extended precision at 40000
  Chebyshev nodes (its error is below that of the double-precision
  evaluation).
- :func:`sincos`: absolute error at most 2e-16 (measured 1.8e-16) for ``|x| <= 1e5`` (a
  heading wraps a few hundred times at most in a rollout). Reduction by
  ``k = round(2 x / pi)`` with pi/2 split into three parts (Cody and
  Waite; ``k * PIO2_HI`` is exact for ``|k| < 2^20``), then the Taylor
  series of sine to ``r^15`` and cosine to ``r^16`` on ``|r| <= pi/4``
  (truncation below 1e-16), and the quadrant ``k mod 4`` by selects.

Different last bits from the C library mean different paths where a
free run is chaotic (see ``tests/test_kernels.py`` on that): results
computed before these functions moved in the last bits.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import simd  # noqa: F401 - before any kernel compiles: 512-bit vectors where the CPU has them
from . import threads  # noqa: F401 - before any kernel runs: its threads wait without spinning

#: P(u) of atan z = z + z u P(u) on |z| <= tan(pi/8), lowest degree first
ATAN_P = (
    -0.3333333333333332, 0.19999999999998722, -0.14285714285525364, 0.11111111096591576,
    -0.0909090844055882, 0.07692289285470029, -0.06666320710779326, 0.05877919234820616,
    -0.05224046289823933, 0.045259885876519496, -0.03398630426255002, 0.015705400386490657,
)
TAN_PI_8 = 0.41421356237309503
TAN_3PI_8 = 2.414213562373095
PI_2 = 1.5707963267948966
PI_4 = 0.7853981633974483
TWO_OVER_PI = 0.6366197723675814
#: pi/2 = PIO2_HI + PIO2_MID + PIO2_LO, the first two with 33 significant bits
PIO2_HI = 1.5707963267341256
PIO2_MID = 6.077100506303966e-11
PIO2_LO = 2.0222662487959506e-21

_A0, _A1, _A2, _A3, _A4, _A5, _A6, _A7, _A8, _A9, _A10, _A11 = ATAN_P


@njit(cache=True, error_model="numpy")
def atan(x):
    """arctan(x), branch-free (see the module docstring for its error)."""
    a = abs(x)
    mid = a > TAN_PI_8
    big = a > TAN_3PI_8
    # one select per value and condition (nested conditional expressions keep the
    # compiler from vectorising the loop around)
    num = a - 1.0 if mid else a
    num = -1.0 if big else num
    den = a + 1.0 if mid else 1.0
    den = a if big else den
    base = PI_4 if mid else 0.0
    base = PI_2 if big else base
    z = num / den
    u = z * z
    p = _A11
    p = p * u + _A10
    p = p * u + _A9
    p = p * u + _A8
    p = p * u + _A7
    p = p * u + _A6
    p = p * u + _A5
    p = p * u + _A4
    p = p * u + _A3
    p = p * u + _A2
    p = p * u + _A1
    p = p * u + _A0
    r = base + (z + z * u * p)
    return -r if x < 0.0 else r


# Taylor coefficients (-1)^n / (2n+1)! and (-1)^n / (2n)!
_S1, _S2, _S3, _S4, _S5, _S6, _S7 = (-1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800, 1 / 6227020800,
                                      -1 / 1307674368000)
_C1, _C2, _C3, _C4, _C5, _C6, _C7, _C8 = (-1 / 2, 1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600,
                                          -1 / 87178291200, 1 / 20922789888000)


@njit(cache=True, error_model="numpy")
def sincos(x):
    """``(sin x, cos x)``, branch-free (see the module docstring for its error)."""
    k = np.floor(x * TWO_OVER_PI + 0.5)  # a float (math.floor would give an integer)
    r = ((x - k * PIO2_HI) - k * PIO2_MID) - k * PIO2_LO
    u = r * r
    s = _S7
    s = s * u + _S6
    s = s * u + _S5
    s = s * u + _S4
    s = s * u + _S3
    s = s * u + _S2
    s = s * u + _S1
    s = r + r * u * s
    c = _C8
    c = c * u + _C7
    c = c * u + _C6
    c = c * u + _C5
    c = c * u + _C4
    c = c * u + _C3
    c = c * u + _C2
    c = c * u + _C1
    c = 1.0 + u * c
    q = k - 4.0 * np.floor(k * 0.25)  # the quadrant, 0..3
    odd = q == 1.0 or q == 3.0
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if q >= 2.0 else sn
    cs = -cs if (q == 1.0 or q == 2.0) else cs
    return sn, cs


from . import kernelcache as _kernelcache  # noqa: E402 - after the kernels it applies to

_kernelcache.install(globals())  # cached kernels load without Numba's registry refresh
