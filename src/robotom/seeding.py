"""Generators keyed by content: the same numbers for the same thing, however it was reached.

A run's randomness flows from one integer seed (:func:`robotom.pipeline.generators`).
Some draws must not depend on the order in which work is done: the noise a
scene's track gets (a resumed run must see what an unbroken one saw,
:func:`robotom.placement.scene_generator`) and the particles that smooth a
trajectory (:mod:`robotom.particles`: the same track, the same poses, in
every phase). Such a draw takes a generator seeded by a digest of what it is
about, spawned from a base entropy, so two keys that differ in one bit get
independent streams.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np


def digest(*arrays: np.ndarray) -> bytes:
    """16 bytes that name ``arrays`` by their float64 values (little-endian, in order; NaN is
    mapped to 1e300 so that a missing value is a value)."""
    parts = [np.nan_to_num(np.asarray(a, dtype=np.float64), nan=1e300).ravel() for a in arrays]
    key = np.concatenate(parts).astype("<f8").tobytes() if parts else b""
    return hashlib.blake2b(key, digest_size=16).digest()


def keyed_generator(entropy: int | Sequence[int], key: bytes) -> np.random.Generator:
    """A generator for ``key`` (a :func:`digest`) spawned from ``entropy``: its own stream."""
    words = np.frombuffer(key, dtype="<u4")
    return np.random.default_rng(np.random.SeedSequence(entropy=entropy, spawn_key=tuple(int(w) for w in words)))
