"""How the kernels' threads wait: passively, so that robotom processes side by side do not starve.

The kernels' ``prange`` loops (:mod:`robotom.kernels`, :mod:`robotom.tangents`)
run on Numba's threading layer, which is GNU OpenMP where TBB is not
installed. libgomp's idle threads spin for a while before they sleep (its
default wait policy), which costs nothing on an idle machine and a great
deal on a busy one: with two robotom processes on two cores, each
process's spinning threads take the core the other's work needs at every
one of the thousands of short parallel launches of a run. Measured on 2
cores (README, "Speed"): two quick car runs side by side took 151-178 s
each with libgomp's default spinning and 23-32 s with passive waiting,
against 29 s for one run alone either way (and 23-30 s with one Numba
thread each); the numbers they compute are the same.

:func:`configure` sets ``OMP_WAIT_POLICY=PASSIVE`` where the user has set
neither it nor ``GOMP_SPINCOUNT`` (set at all, even empty;
``GOMP_SPINCOUNT=300000``, libgomp's own default, brings the spinning
back). libgomp reads the variable once, when it is loaded, at Numba's
first parallel launch: this module is imported before any kernel runs
(:mod:`robotom.fastmath`), and a process that launched a parallel Numba
kernel before it imported robotom keeps the policy it started with. The
variable is the process's: any other OpenMP library it loads later, and
every child process (workers, the precompiling child), waits passively
too.
"""

from __future__ import annotations

import os

#: the wait policy asked for, and the variables that say the user has chosen one
POLICY = "PASSIVE"
USER_VARIABLES = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")

_configured: str | None = None


def configure() -> str | None:
    """``OMP_WAIT_POLICY`` set to :data:`POLICY` where none of :data:`USER_VARIABLES` is set; the
    policy set, or None where the user's choice stands. Calling it again changes nothing and
    returns the same while the environment is as it was."""
    global _configured
    if _configured is None and not any(name in os.environ for name in USER_VARIABLES):
        os.environ["OMP_WAIT_POLICY"] = POLICY
        _configured = POLICY
    return _configured


configure()
