"""The e-puck in Enki, the simulator the paper's e-puck experiment used.

Enki (https://github.com/enki-community/enki) is a fast 2D robot simulator
in C++; its Python bindings are Debian's ``python3-enki2`` (module
``pyenki``, built for the system's CPython). It is not on the Python
package index (the package there named ``pyenki`` is unrelated), so
:func:`load_pyenki` imports it from the virtual environment when the set-up
linked it there (``make engines``) and otherwise loads that one module from
the system's ``dist-packages`` without putting the rest of them on
``sys.path``.

What the backend uses of Enki is its e-puck (``pyenki.EPuck``: Enki's
``DifferentialWheeled`` with an axle of 5.1 cm, a top wheel speed of
12.8 cm/s, a cylinder of radius 3.7 cm and 152 g) and its physics step. Each
robot lives in its own ``pyenki.World`` with nothing else in it, so no robot
can touch or see another and a path does not depend on the batch. Light
sensors are robotom's own (:meth:`robotom.worlds.World.sense`): Enki has
none. How Enki moves an e-puck (``DifferentialWheeled::controlStep`` and
``applyForces``, ``World::step``):

* the wheel speeds are clamped to the top speed after a noise factor
  ``1 - n + U[0, 2n)`` with ``n = 0.05`` on each wheel (uniform +-5 %), drawn
  from Enki's one global generator (a linear congruential one);
* ``v = (l + r) / 2``, ``omega = (r - l) / axle``, and the body moves by
  ``v dt`` along the heading *half a step ahead* (``h + omega_prev dt / 2``,
  with the previous step's ``omega``), then turns by ``omega dt``; the
  heading is wrapped to [-pi, pi] (this backend unwraps it);
* ``World::step`` applies the speeds the *previous* control step computed,
  which would delay every command by one step. The backend calls the robot's
  own ``controlStep(0)`` after setting the wheel speeds, so the command of
  step t moves the robot in step t, as in robotom's fast world.

**Noise, seeded, and off when asked.** Before each robot's control step the
backend seeds Enki's generator with that robot's own number for that step
(from its ``seed``), so each robot's noise is its own whatever else is in
the batch, and the same seed gives the same noise. Because the generator is
known (:func:`noise_factors` computes the same two draws), noise can be
turned off without changing Enki: the commanded speeds are divided by the
factors Enki is about to apply, so the speeds it realises are the commands
to the last bit or so (``tests/test_engines.py`` reads them back from the
e-puck's encoders).
"""

from __future__ import annotations

import glob
import importlib
import importlib.machinery
import importlib.util
import os
import sys
from typing import Any

import numpy as np

from ..errors import RobotomError
from ..worlds.base import World

#: Enki's e-puck: noise amount of DifferentialWheeled(5.1, 12.8, 0.05)
ENKI_NOISE = 0.05
#: Enki's FastRandom: randx = randx * A + C, a draw is its low 31 bits
_LCG_A = np.uint64(1103515245)
_LCG_C = np.uint64(12345)
_LOW31 = np.uint64(0x7FFFFFFF)

#: where Debian's python3-enki2 puts the module
SYSTEM_DIRS = ("/usr/lib/python3/dist-packages",)

INSTALL_HINT = (
    "Enki is not installed: on Debian or Ubuntu, `apt-get install python3-enki2` (as root), "
    "then `make engines` links its module into the virtual environment"
)


def load_pyenki() -> Any:
    """The ``pyenki`` module: importable as is, or the system's one file loaded on its own.

    Raises :class:`RobotomError` with the install hint when there is none
    for this Python.
    """
    try:
        return importlib.import_module("pyenki")
    except ImportError:
        pass
    suffixes = importlib.machinery.EXTENSION_SUFFIXES
    for folder in SYSTEM_DIRS:
        for suffix in suffixes:
            path = os.path.join(folder, "pyenki" + suffix)
            if os.path.isfile(path):
                spec = importlib.util.spec_from_file_location("pyenki", path)
                if spec is None or spec.loader is None:
                    continue
                module = importlib.util.module_from_spec(spec)
                try:
                    spec.loader.exec_module(module)
                except ImportError as exc:  # built for another Python, or its libenki missing
                    raise RobotomError(f"Enki's module {path} does not load here ({exc})") from None
                sys.modules["pyenki"] = module
                return module
    found = sorted(p for d in SYSTEM_DIRS for p in glob.glob(os.path.join(d, "pyenki*.so")))
    if found:
        raise RobotomError(
            f"Enki's module is built for another Python ({', '.join(os.path.basename(p) for p in found)}); "
            f"robotom runs on {sys.implementation.cache_tag}"
        )
    raise RobotomError(INSTALL_HINT)


def check_available() -> None:
    """Raise :class:`RobotomError` (one line, how to install) unless Enki loads."""
    load_pyenki()


def noise_factors(seeds: np.ndarray) -> np.ndarray:
    """The factors ``(B, 2)`` Enki multiplies the (left, right) wheel speeds by, after
    ``World.setRandomSeed(seed)``: two draws of its generator, ``1 - n + U[0, 2n)``."""
    x = np.asarray(seeds, dtype=np.uint64)
    out = np.empty(x.shape + (2,))
    with np.errstate(over="ignore"):  # the generator works modulo 2**64, as C++'s unsigned long does
        for wheel in range(2):
            x = x * _LCG_A + _LCG_C
            draw = (x & _LOW31).astype(np.float64)
            out[..., wheel] = (1.0 - ENKI_NOISE) + (draw * (2 * ENKI_NOISE)) / 2147483648.0
    return out


class EnkiEpucks:
    """``B`` e-pucks in Enki, each in its own world (:class:`robotom.engines.base.Bodies`).

    ``world`` is the fast e-puck world whose body Enki's e-puck must be: its
    ``max_wheel_speed`` and ``axle`` must be Enki's (12.8 cm/s, 5.1 cm), since
    Enki fixes them; its ``dt`` is the control step.
    """

    def __init__(self, world: World, starts: np.ndarray, seed: np.ndarray, noise: bool) -> None:
        from . import ENGINES

        enki = load_pyenki()
        for name, value in ENGINES["enki"].fixed:
            if getattr(world, name, None) != value:
                raise RobotomError(
                    f"Enki's e-puck has {name} {value:g}; the world asks for {getattr(world, name, None)!r}"
                )
        self._enki = enki
        self.dt = float(world.dt)
        self.top = float(world.max_wheel_speed)
        self.noise = bool(noise)
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, 3)
        self._worlds, self._robots = [], []
        for x, y, h in starts:
            w = enki.World()  # unbounded, no walls: nothing but this robot
            r = enki.EPuck()
            r.pos = (float(x), float(y))
            r.angle = float(h)
            w.addObject(r)
            self._worlds.append(w)
            self._robots.append(r)
        # The unwrapped heading: Enki wraps its own to [-pi, pi].
        self._heading = starts[:, 2].copy()
        self._last = np.array([r.angle for r in self._robots])
        # Each robot's generator, from which one Enki seed per step is drawn.
        self._streams = [np.random.default_rng(int(s)) for s in np.asarray(seed, dtype=np.uint64).reshape(-1)]
        if len(self._streams) != len(self._robots):
            raise ValueError("one seed per robot")
        self._applied = np.zeros((len(self._robots), 2))

    def poses(self) -> np.ndarray:
        out = np.empty((len(self._robots), 3))
        for i, r in enumerate(self._robots):
            out[i, 0], out[i, 1] = r.pos
        angle = np.array([r.angle for r in self._robots])
        turn = angle - self._last
        self._heading += turn - 2 * np.pi * np.round(turn / (2 * np.pi))
        self._last = angle
        out[:, 2] = self._heading
        return out

    def step(self, outputs: np.ndarray) -> None:
        speeds = np.clip(np.asarray(outputs, dtype=np.float64), -1.0, 1.0) * self.top
        seeds = np.array([int(s.integers(0, 2**63)) for s in self._streams], dtype=np.uint64)
        if not self.noise:  # Enki will multiply by these factors: divide them out first
            speeds = speeds / noise_factors(seeds)
        enki = self._enki
        for i, (w, r) in enumerate(zip(self._worlds, self._robots)):
            w.setRandomSeed(int(seeds[i]))  # one global generator: seeded for this robot, now
            r.leftSpeed = float(speeds[i, 0])
            r.rightSpeed = float(speeds[i, 1])
            enki.EPuck.controlStep(r, 0.0)  # this step's command, not the last one's
            self._applied[i] = r.leftEncoder, r.rightEncoder
            w.step(self.dt)  # (its own control step at the end draws again; the next step overrides it)

    def encoders(self) -> np.ndarray:
        """The wheel speeds ``(B, 2)`` Enki applied in the last step (cm/s; its encoders)."""
        return self._applied.copy()

    def close(self) -> None:
        self._worlds, self._robots = [], []
