"""Loading robotom's cached kernels without Numba's registry refresh.

Numba's first cache load in a process refreshes its whole target context
(``numba.core.caching.Cache.load_overload`` calls ``refresh``): it imports
and installs every typing and lowering registry Numba has (its NumPy,
random, typed containers, linear algebra...) before it unpickles one
function, and its linear algebra module imports SciPy's BLAS where SciPy is
installed. That is what compiling needs, not what loading machine code that
was compiled already needs. Measured on this project's machine, the first
call of a cached kernel took 0.13 s in the core install and 0.29-0.32 s
where SciPy is installed (0.18 s of it ``scipy.linalg``), of a quick car
run's 1.3-1.5 s; loaded this way it takes 0.03 s (README, "Speed").

:func:`install` gives every cached dispatcher in a namespace (the kernel
modules call it on their own globals) a load that initialises only Numba's
runtime (``rtsys.initialize``: the memory-management symbols the kernels'
object code links against) and then loads the cached overload as Numba
does. Every other symbol robotom's object code needs is in the process
already: the Python C API, the C library's ``atan``, ``sincos`` and
``fmod``, Numba's helpers (registered when ``numba.core.base`` is
imported) and its parallel scheduler (registered by the loaded kernel's own
start-up, as ever). The machine code is the same, so no number changes.

What it does not change: a cache miss compiles through Numba's compiler,
which refreshes the contexts itself; other dispatchers in the process (a
user's own) keep Numba's load; and where Numba's private layout differs
from the one this was written against, or ``ROBOTOM_LIGHT_CACHE=0`` is set,
:func:`install` leaves everything as Numba made it.
``tests/test_kernelcache.py`` runs the kernels from a warm cache in a fresh
process, both ways, and checks that they agree and that the light load
skipped the registries.
"""

from __future__ import annotations

import os
from typing import Any, Mapping


def enabled() -> bool:
    """Whether cached kernels load without the registry refresh (``ROBOTOM_LIGHT_CACHE`` not ``0``)."""
    return os.environ.get("ROBOTOM_LIGHT_CACHE", "1") != "0"


def light(dispatcher: Any) -> bool:
    """Give ``dispatcher``'s cache the light load; whether it did (False: no cache, or a Numba
    whose cache lacks the private methods used here)."""
    cache = getattr(dispatcher, "_cache", None)
    load = getattr(cache, "_load_overload", None)
    guard = getattr(cache, "_guard_against_spurious_io_errors", None)
    if load is None or guard is None or not callable(getattr(cache, "load_overload", None)):
        return False  # a NullCache (cache=False), or another layout
    try:
        from numba.core.runtime import rtsys
    except ImportError:  # pragma: no cover - another Numba layout
        return False

    def load_overload(sig: Any, target_context: Any) -> Any:
        rtsys.initialize(target_context)  # NRT's symbols; idempotent
        with guard():
            return load(sig, target_context)
        return None  # the guard swallowed a spurious I/O error: compile, as Numba would

    cache.load_overload = load_overload
    return True


def install(namespace: Mapping[str, Any]) -> list[str]:
    """:func:`light` on every cached Numba dispatcher in ``namespace`` (a module's globals); the
    names it applied to (none where :func:`enabled` is false)."""
    if not enabled():
        return []
    try:
        from numba.core.dispatcher import Dispatcher
    except ImportError:  # pragma: no cover - another Numba layout
        return []
    return [name for name, value in list(namespace.items()) if isinstance(value, Dispatcher) and light(value)]
