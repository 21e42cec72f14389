"""Neural controllers: fully connected, one bias per neuron, arctan transfer.

Section 4 of the paper: "Each neuron in the controller had a bias parameter
and arctan function was used as a transfer function." Every neuron computes

    y = (2 / pi) * arctan(b + sum_i w_i x_i)

so hidden and output values lie in (-1, 1), the range a body scales by its
limits. A network is a tuple of layer sizes, inputs first, e.g. ``(2, 4, 2)``.

Parameters are stored flat, layer after layer, each layer as its weight
matrix (``n_out x n_in``, row-major) followed by its ``n_out`` biases. This
flat vector is what the evolution strategy searches (N_w in Section 3.1
counts these numbers, biases included) and what the Numba kernel reads.

**Default architecture.** Figure 6 (the paper's architectures) did not
survive in our copy of the paper. We use one hidden layer of four neurons:
enough for a non-linear, curving approach to the light (a network without a
hidden layer is a Braitenberg vehicle whose paths are easy to guess), and
small enough (22 parameters for the car, 30 with trap sensors) that the
paper's mutation-only ES can identify it from a dozen trajectories.

A controller file is small, human-readable JSON::

    {"format": "robotom-controller", "version": 1, "world": "car",
     "layers": [2, 4, 2], "weights": [[[...], ...], ...], "biases": [[...], ...]}

loaded without pickle and checked on load.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import RobotomError
from .io import atomic_write_text

FORMAT = "robotom-controller"
VERSION = 1
DEFAULT_HIDDEN: tuple[int, ...] = (4,)


def layer_sizes(n_inputs: int, hidden: Sequence[int], n_outputs: int) -> tuple[int, ...]:
    return (int(n_inputs), *(int(h) for h in hidden), int(n_outputs))


def n_params(layers: Sequence[int]) -> int:
    """N_w of Section 3.1: every weight and bias."""
    return sum(a * b + b for a, b in zip(layers[:-1], layers[1:]))


def forward(params: np.ndarray, layers: Sequence[int], x: np.ndarray) -> np.ndarray:
    """Outputs of networks ``params`` (``(..., N_w)``) on inputs ``x`` (``(..., n_in)``).

    Reference implementation; leading dimensions broadcast.
    """
    off = 0
    h = np.asarray(x, dtype=np.float64)
    lead = params.shape[:-1]
    for n_in, n_out in zip(layers[:-1], layers[1:]):
        w = params[..., off : off + n_in * n_out].reshape(lead + (n_out, n_in))
        off += n_in * n_out
        b = params[..., off : off + n_out]
        off += n_out
        h = (2.0 / math.pi) * np.arctan(b + np.einsum("...oi,...i->...o", w, h))
    return h


@dataclass(frozen=True)
class Controller:
    """One network: the world it was made for, its layer sizes, flat parameters."""

    world: str
    layers: tuple[int, ...]
    params: np.ndarray

    def __post_init__(self) -> None:
        p = np.asarray(self.params, dtype=np.float64).reshape(-1)
        object.__setattr__(self, "params", p)
        object.__setattr__(self, "layers", tuple(int(n) for n in self.layers))
        if p.size != n_params(self.layers):
            raise RobotomError(
                f"controller has {p.size} parameters, layers {list(self.layers)} need "
                f"{n_params(self.layers)}"
            )
        if not np.all(np.isfinite(p)):
            raise RobotomError("controller has non-finite parameters")

    def __call__(self, sensors: np.ndarray) -> np.ndarray:
        return forward(self.params, self.layers, sensors)

    @property
    def name(self) -> str:
        return f"network {'-'.join(map(str, self.layers))} for {self.world}"

    # -- nested weight lists, as in the file ---------------------------------
    def unpack(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        weights, biases, off = [], [], 0
        for n_in, n_out in zip(self.layers[:-1], self.layers[1:]):
            weights.append(self.params[off : off + n_in * n_out].reshape(n_out, n_in))
            off += n_in * n_out
            biases.append(self.params[off : off + n_out])
            off += n_out
        return weights, biases

    def to_dict(self) -> dict[str, Any]:
        weights, biases = self.unpack()
        return {
            "format": FORMAT,
            "version": VERSION,
            "world": self.world,
            "layers": list(self.layers),
            "transfer": "2/pi*arctan",
            "weights": [w.tolist() for w in weights],
            "biases": [b.tolist() for b in biases],
        }

    def save(self, path: str | Path) -> None:
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @staticmethod
    def from_dict(data: Any, source: str = "controller") -> "Controller":
        def bad(msg: str) -> RobotomError:
            return RobotomError(f"{source}: {msg}")

        if not isinstance(data, dict):
            raise bad("expected a JSON object")
        if data.get("format") != FORMAT:
            raise bad(f"not a robotom controller (format should be {FORMAT!r})")
        if data.get("version") != VERSION:
            raise bad(f"unsupported version {data.get('version')!r} (expected {VERSION})")
        world = data.get("world")
        if not isinstance(world, str):
            raise bad("missing 'world'")
        layers = data.get("layers")
        if (
            not isinstance(layers, list)
            or len(layers) < 2
            or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in layers)
        ):
            raise bad("'layers' must be a list of at least two positive integers")
        weights, biases = data.get("weights"), data.get("biases")
        if not isinstance(weights, list) or not isinstance(biases, list):
            raise bad("missing 'weights' or 'biases'")
        if len(weights) != len(layers) - 1 or len(biases) != len(layers) - 1:
            raise bad(f"layers {layers} need {len(layers) - 1} weight matrices and bias vectors")
        flat = []
        for i, (n_in, n_out) in enumerate(zip(layers[:-1], layers[1:])):
            try:
                w = np.asarray(weights[i], dtype=np.float64)
                b = np.asarray(biases[i], dtype=np.float64)
            except (TypeError, ValueError):
                raise bad(f"layer {i}: weights and biases must be numbers") from None
            if w.shape != (n_out, n_in):
                raise bad(f"layer {i}: weights have shape {list(w.shape)}, expected [{n_out}, {n_in}]")
            if b.shape != (n_out,):
                raise bad(f"layer {i}: biases have shape {list(b.shape)}, expected [{n_out}]")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise bad(f"layer {i}: non-finite weight or bias")
            flat += [w.reshape(-1), b]
        return Controller(world=world, layers=tuple(layers), params=np.concatenate(flat))

    @staticmethod
    def load(path: str | Path, world: Any | None = None) -> "Controller":
        """Read a controller file; with ``world``, check it fits that world."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise RobotomError(f"cannot read controller {path}: {exc.strerror}") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise RobotomError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
        ctrl = Controller.from_dict(data, source=str(path))
        if world is not None:
            ctrl.check_world(world, source=str(path))
        return ctrl

    def check_world(self, world: Any, source: str = "controller") -> None:
        if self.world != world.name:
            raise RobotomError(f"{source}: made for world {self.world!r}, not {world.name!r}")
        if self.layers[0] != world.n_inputs or self.layers[-1] != world.n_outputs:
            raise RobotomError(
                f"{source}: layers {list(self.layers)} do not fit {world.name!r} "
                f"({world.n_inputs} inputs, {world.n_outputs} outputs)"
            )
