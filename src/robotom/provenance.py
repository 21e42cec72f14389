"""What made a result: robotom's version and a digest of the source that ran.

A study keeps each finished row so that the same command resumes
(:func:`robotom.study.study`), ``reproduce`` its finished runs, and a run
its EEA checkpoint; a row, run or checkpoint made by other code is not the
same result, even with the same configuration and seed. The version alone
does not tell (it moves with releases, not with every change), so each
carries :func:`code_digest`, a digest of every Python source file of the
installed package (a study row's fingerprint, ``report.json``'s ``code``, a
checkpoint's context): after any change to robotom's code a study runs its
rows again, and ``reproduce`` and ``run`` refuse what the other code left,
instead of mixing old work into a new table or run.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from . import __version__

PACKAGE = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """A hex digest of robotom's version and of every ``.py`` file in the package (path and bytes,
    in sorted order): the same for the same code, another for any change to it."""
    h = hashlib.blake2b(__version__.encode(), digest_size=16)
    for path in sorted(PACKAGE.rglob("*.py")):
        h.update(path.relative_to(PACKAGE).as_posix().encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()
