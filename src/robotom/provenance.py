"""What made a result: robotom's version and a digest of the source that ran.

A study keeps each finished row so that the same command resumes
(:func:`robotom.study.study`); a row made by other code is not the same
result, even with the same configuration and seed. The version alone does
not tell (it moves with releases, not with every change), so the rows'
fingerprint carries :func:`code_digest`, a digest of every Python source
file of the installed package: any change to robotom's code runs the rows
again instead of mixing old rows into a new table.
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
