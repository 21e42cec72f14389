"""The SIMD width robotom's kernels are compiled for: 512-bit vectors where the CPU has them.

LLVM compiles for the host CPU, but on Intel CPUs with AVX-512 (Skylake-SP
to Sapphire Rapids) it is tuned to prefer 256-bit vectors, so the kernels'
loops over lanes (:mod:`robotom.kernels`, :mod:`robotom.tangents`) run four
doubles at a time where the CPU can run eight. :func:`configure` asks for
512-bit vectors by adding ``-prefer-256-bit`` to the CPU features Numba
compiles with (``numba.core.config.CPU_FEATURES``, the value of
``NUMBA_CPU_FEATURES``). It changes no number: the kernels' loops are
element by element (no reductions across lanes, no fused multiply-adds, no
reassociation), so every lane computes the same operations in the same
order at either width; ``tests/test_simd.py`` checks it on every kernel's
outputs. Measured: the rollout kernel about 5 % faster in blocks of 40
lanes, 10-15 % in blocks of 80 (:data:`robotom.kernels.BLOCK`); the other
kernels gain nothing (README, "Speed").

It acts only where nothing else has decided:

- ``ROBOTOM_WIDE_VECTORS=0`` leaves Numba's choice alone;
- so does a ``NUMBA_CPU_FEATURES`` or ``NUMBA_CPU_NAME`` set by the user;
- so does a CPU without AVX-512, where the vectors are 256 bits anyway;
- and a process that compiled something with Numba before it imported
  robotom keeps the features it compiled with (Numba fixes them then).

Numba's cache is keyed by the features, so code cached with one width is
never loaded with the other.
"""

from __future__ import annotations

import os

#: the LLVM tuning flag that this module turns off
PREFER_256 = "prefer-256-bit"

_configured: str | None = None


def wide_features(host: str) -> str | None:
    """The feature string that asks for 512-bit vectors on a host with ``host`` features
    (LLVM's comma-separated ``+name``/``-name`` list), or None where there is nothing to ask:
    no AVX-512, or the host's string already says how to tune."""
    names = host.split(",") if host else []
    if "+avx512f" not in names or any(n.lstrip("+-") == PREFER_256 for n in names):
        return None
    return ",".join([*names, "-" + PREFER_256])


def configure() -> str | None:
    """Ask Numba for 512-bit vectors where :func:`wide_features` allows and nothing else has decided
    (see the module docstring); the features set, or None. Idempotent."""
    global _configured
    if _configured is not None:
        return _configured
    if os.environ.get("ROBOTOM_WIDE_VECTORS", "1") == "0":
        return None
    if os.environ.get("NUMBA_CPU_FEATURES") or os.environ.get("NUMBA_CPU_NAME"):
        return None
    try:
        from numba.core import codegen, config, registry

        if "_toplevel_target_context" in vars(registry.cpu_target):
            return None  # Numba has compiled already: its features are fixed
        features = wide_features(codegen.get_host_cpu_features())
    except Exception:  # noqa: BLE001 - Numba's private layout changed: keep its own choice
        return None
    if features is None:
        return None
    # both: Numba re-reads its NUMBA_* variables whenever one of them changes, and child
    # processes (workers, the precompiling child) then compile as this process does
    os.environ["NUMBA_CPU_FEATURES"] = features
    config.CPU_FEATURES = features
    _configured = features
    return features


configure()
