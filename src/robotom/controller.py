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

**Lagged networks**, a model class with state (for actors whose motors lag):
the same network, and each of its two outputs ``o`` drives the body
through a first-order lag, ``m <- a m + (1 - a) o`` per step from ``m = 0``,
with its own ``a`` in ``[0, 0.99]``: its parameter folded into that
range (a triangle wave: the identity on it, and no flat region where a fit
would be stuck). The two lag parameters follow the network's in the flat
vector (N_w + 2 numbers, :func:`model_size`) and a controller file gives
the lags as ``"motor_lag": [a0, a1]``. A lag of 0 is the plain network.

**Delayed networks**, a model class with state (for actors that act on a
late sensor reading): the same network, fed at step ``t`` the readings of
``d`` steps before, ``d`` in ``[0, DELAY_MAX]`` and not necessarily whole
(between whole steps the readings are interpolated linearly: ``(1 - f)
s[t - i] + f s[t - i - 1]`` with ``i`` the whole part of ``d`` and ``f``
the rest), and the first reading until then. Its one parameter, folded into
that range as a lag's is, follows the network's (N_w + 1 numbers); a
controller file gives it as ``"sensor_delay": d``. A delay of 0 is the
plain network. A network may have both (``"lag+delay"``: the two lags, then
the delay, N_w + 3 numbers), which holds the other three classes.

**Clipped networks** (``"clip"``), a model class for actors whose commands
are clipped rather than squashed: the same hidden layers, and output
neurons that are linear and then clipped at the motors' limits, ``y =
clip(b + sum_i w_i x_i, -1, 1)``, as every body in robotom clips its motor
commands. A hand-written vehicle such as
:func:`robotom.braitenberg.epuck_seeker` (``min(1, ...)``) is held by this
class without a saturated neuron, where the arctan class can imitate the
clip only with weights far beyond a search's starts (README, "Clipped
outputs"). It is a
departure from the paper's transfer, so it is never the default: the
output transfer is part of the architecture (:class:`Layers`), it has as
many numbers as the plain network, and a controller file says
``"transfer": "2/pi*arctan, outputs clip(z, -1, 1)"``.
"""

from __future__ import annotations

import codecs
import json
import math
import numbers
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .errors import RobotomError, one_line
from .io import atomic_write_text

FORMAT = "robotom-controller"
VERSION = 1
TRANSFER = "2/pi*arctan"
#: the transfer a clipped network's file gives (:class:`Layers`, ``output="clip"``)
TRANSFER_CLIP = "2/pi*arctan, outputs clip(z, -1, 1)"
#: the output neurons' transfers: the paper's arctan, or linear and clipped at the motors' limits
OUTPUTS = ("arctan", "clip")
DEFAULT_HIDDEN: tuple[int, ...] = (4,)

#: a controller file larger than this is refused (a 2-4-2 network takes 1 KiB;
#: 4 MiB hold more than 100,000 weights as ``save`` writes them)
MAX_FILE_BYTES = 4 * 1024 * 1024
#: nesting depth of JSON arrays and objects (a controller file has 4)
MAX_DEPTH = 32
#: neurons in one layer of a controller file
MAX_LAYER_SIZE = 100_000


class Layers(tuple):
    """A network's architecture: its layer sizes, inputs first (a tuple of ints, as everywhere), and
    the transfer of its output neurons, ``output``: ``"arctan"`` (the paper's, every neuron) or
    ``"clip"`` (the clipped networks of the module docstring).

    It equals the plain tuple of its sizes only where its outputs are arctan, so an architecture
    whose outputs are clipped is never mistaken for the paper's; it survives pickling (Ray). A
    slice is a plain tuple of sizes."""

    output: str

    def __new__(cls, sizes: Sequence[int], output: str | None = None) -> "Layers":
        out = tuple.__new__(cls, (int(n) for n in sizes))
        output = output_of(sizes) if output is None else output
        if output not in OUTPUTS:
            raise RobotomError(f"unknown output transfer {output!r} (known: {', '.join(OUTPUTS)})")
        out.__dict__["output"] = output
        return out

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Layers is immutable")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, tuple) and tuple.__eq__(self, other) and output_of(other) == self.output

    def __ne__(self, other: object) -> bool:
        return not self == other

    def __hash__(self) -> int:
        return tuple.__hash__(self) if self.output == "arctan" else hash((tuple(self), self.output))

    def __repr__(self) -> str:
        return tuple.__repr__(self) if self.output == "arctan" else f"Layers({tuple(self)!r}, output={self.output!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (Layers, (tuple(self), self.output))


def output_of(layers: Sequence[int]) -> str:
    """The output neurons' transfer of an architecture (``"arctan"`` for a plain tuple of sizes)."""
    return getattr(layers, "output", "arctan")


def clips(layers: Sequence[int]) -> bool:
    """Whether an architecture's output neurons are linear and clipped (:class:`Layers`)."""
    return output_of(layers) == "clip"


def layer_sizes(n_inputs: int, hidden: Sequence[int], n_outputs: int, output: str = "arctan") -> Layers:
    """The architecture of a network with these inputs, hidden layers and outputs."""
    return Layers((int(n_inputs), *(int(h) for h in hidden), int(n_outputs)), output)


def n_params(layers: Sequence[int]) -> int:
    """N_w of Section 3.1: every weight and bias."""
    return sum(a * b + b for a, b in zip(layers[:-1], layers[1:]))


#: the largest motor lag of a lagged network (a lag of 1 would never move)
LAG_MAX = 0.99


#: the longest sensor delay of a delayed network, in steps
DELAY_MAX = 4.0
#: the model classes (``--model``): the plain network, the lagged, the delayed network, both, and
#: the clipped network (linear outputs clipped at the motors' limits), lagged or delayed too
MODEL_CLASSES = ("network", "lag", "delay", "lag+delay", "clip", "clip+lag", "clip+delay", "clip+lag+delay")
#: the classes a flat vector's size tells apart (a clipped network's architecture says it clips)
_STATE_CLASSES = ("network", "lag", "delay", "lag+delay")


def model_output(model: str) -> str:
    """The output transfer of model class ``model`` (:data:`OUTPUTS`)."""
    return "clip" if "clip" in model.split("+") else "arctan"


def model_size(layers: Sequence[int], model: str) -> int:
    """Numbers in a model's flat vector: N_w, and the two lags of a lagged network (``"lag"``),
    the delay of a delayed one (``"delay"``), or both (``"lag+delay"``); a clipped network has N_w."""
    parts = model.split("+")
    return n_params(layers) + (int(layers[-1]) if "lag" in parts else 0) + (1 if "delay" in parts else 0)


def model_class(size: int, layers: Sequence[int]) -> str:
    """Which of :data:`MODEL_CLASSES` a flat vector of ``size`` numbers is, for networks of ``layers``
    (a lag is one per motor: only for networks with two outputs; an architecture that clips its
    outputs, :class:`Layers`, is a clipped network, ``"clip"``, ``"clip+lag"``, ...)."""
    for kind in _STATE_CLASSES:
        if size == model_size(layers, kind) and ("lag" not in kind or layers[-1] == 2):
            if clips(layers):
                return "clip" if kind == "network" else f"clip+{kind}"
            return kind
    raise RobotomError(f"a model of {size} numbers fits neither layers {list(layers)} ({n_params(layers)}) "
                       f"nor their lagged ({model_size(layers, 'lag')}), delayed ({model_size(layers, 'delay')}) "
                       f"or lagged and delayed network ({model_size(layers, 'lag+delay')})")


def is_lagged(size: int, layers: Sequence[int]) -> bool:
    """Whether a flat vector of ``size`` numbers is a network of ``layers`` with motor lags."""
    return "lag" in model_class(size, layers).split("+")


def is_delayed(size: int, layers: Sequence[int]) -> bool:
    """Whether a flat vector of ``size`` numbers is a network of ``layers`` with a sensor delay."""
    return "delay" in model_class(size, layers).split("+")


def state_offsets(size: int, layers: Sequence[int]) -> tuple[int, int]:
    """Where in a model's flat vector its lags and its delay are (-1: none), as the kernels take
    them: the lags right after the weights, the delay last."""
    return (n_params(layers) if is_lagged(size, layers) else -1), (size - 1 if is_delayed(size, layers) else -1)


def fold_delay(value: np.ndarray) -> np.ndarray:
    """A delay parameter folded into [0, DELAY_MAX] (a triangle wave, as :func:`lags`)."""
    a = np.abs(value) % (2.0 * DELAY_MAX)
    return np.where(a > DELAY_MAX, 2.0 * DELAY_MAX - a, a)


def delays(params: np.ndarray, layers: Sequence[int]) -> np.ndarray:
    """The delays ``(...,)`` in steps of delayed networks (their last parameter)."""
    return fold_delay(params[..., -1])


def delayed_inputs(history: np.ndarray, d: np.ndarray) -> np.ndarray:
    """What a delayed network reads at the last step of ``history`` ``(..., t + 1, n_in)``
    (every reading so far): the readings ``d`` steps before (``d`` broadcasting against
    ``history``'s leading dimensions), interpolated between whole steps, the first reading
    before the first step."""
    t = history.shape[-2] - 1
    d = np.asarray(d, dtype=np.float64)
    i = np.floor(d)
    f = (d - i)[..., None]
    a = np.maximum(t - i.astype(np.int64), 0)
    b = np.maximum(a - 1, 0)

    def at(j: np.ndarray) -> np.ndarray:
        return np.take_along_axis(history, j[..., None, None], axis=-2)[..., 0, :]

    return (1.0 - f) * at(a) + f * at(b)


def lags(params: np.ndarray, layers: Sequence[int]) -> np.ndarray:
    """The lags ``(..., 2)`` of lagged networks: the parameters folded into [0, LAG_MAX] (a
    triangle wave, the identity on [0, LAG_MAX]), so that no value leaves a fit stuck."""
    n = n_params(layers)
    a = np.abs(params[..., n : n + 2]) % (2.0 * LAG_MAX)
    return np.where(a > LAG_MAX, 2.0 * LAG_MAX - a, a)


def forward(params: np.ndarray, layers: Sequence[int], x: np.ndarray) -> np.ndarray:
    """Outputs of networks ``params`` (``(..., N_w)``) on inputs ``x`` (``(..., n_in)``).

    Reference implementation; leading dimensions broadcast. The output layer of an architecture
    that clips (:class:`Layers`) is linear, clipped at [-1, 1].
    """
    off = 0
    h = np.asarray(x, dtype=np.float64)
    lead = params.shape[:-1]
    last = len(layers) - 2
    for l, (n_in, n_out) in enumerate(zip(layers[:-1], layers[1:])):
        w = params[..., off : off + n_in * n_out].reshape(lead + (n_out, n_in))
        off += n_in * n_out
        b = params[..., off : off + n_out]
        off += n_out
        z = b + np.einsum("...oi,...i->...o", w, h)
        h = np.clip(z, -1.0, 1.0) if l == last and clips(layers) else (2.0 / math.pi) * np.arctan(z)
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
        object.__setattr__(self, "layers", Layers(self.layers))
        try:
            model_class(p.size, self.layers)
        except RobotomError:
            raise RobotomError(
                f"controller has {p.size} parameters, layers {list(self.layers)} need "
                f"{n_params(self.layers)}"
            ) from None
        if not np.all(np.isfinite(p)):
            raise RobotomError("controller has non-finite parameters")

    @property
    def model(self) -> str:
        """The model class, one of :data:`MODEL_CLASSES` (see the module docstring)."""
        return model_class(self.params.size, self.layers)

    @property
    def lagged(self) -> bool:
        """A lagged network (motor lags after the weights; see the module docstring)."""
        return is_lagged(self.params.size, self.layers)

    @property
    def delayed(self) -> bool:
        """A delayed network (a sensor delay after the weights; see the module docstring)."""
        return is_delayed(self.params.size, self.layers)

    def __call__(self, sensors: np.ndarray) -> np.ndarray:
        """The network's command (a lagged network's lag and a delayed one's past readings are
        state: :meth:`fresh`)."""
        return forward(self.params[: n_params(self.layers)], self.layers, sensors)

    def fresh(self) -> Callable[[np.ndarray], np.ndarray]:
        """What runs one trajectory: the network itself, or for a lagged network a callable
        that carries the motor state from 0, for a delayed one a callable that keeps the
        readings so far (:meth:`robotom.worlds.base.World.observe`)."""
        if not (self.lagged or self.delayed):
            return self
        a = lags(self.params, self.layers) if self.lagged else None
        d = delays(self.params, self.layers) if self.delayed else None
        state = np.zeros(2)
        past: list[np.ndarray] = []

        def step(sensors: np.ndarray) -> np.ndarray:
            if d is not None:  # the readings of d steps before
                past.append(np.array(sensors, dtype=np.float64))
                del past[: max(0, len(past) - int(DELAY_MAX) - 2)]
                sensors = delayed_inputs(np.stack(past), d)
            if a is None:
                return self(sensors)
            state[:] = a * state + (1.0 - a) * self(sensors)
            return state.copy()

        return step

    @property
    def name(self) -> str:
        lag = {(True, False): " with motor lag", (False, True): " with sensor delay",
               (True, True): " with motor lag and sensor delay"}.get((self.lagged, self.delayed), "")
        clip = " with clipped outputs" if clips(self.layers) else ""
        return f"network {'-'.join(map(str, self.layers))}{clip}{lag} for {self.world}"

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
        out = {
            "format": FORMAT,
            "version": VERSION,
            "world": self.world,
            "layers": list(self.layers),
            "transfer": TRANSFER_CLIP if clips(self.layers) else TRANSFER,
            "weights": [w.tolist() for w in weights],
            "biases": [b.tolist() for b in biases],
        }
        if self.lagged:
            out["motor_lag"] = lags(self.params, self.layers).tolist()
        if self.delayed:
            out["sensor_delay"] = float(delays(self.params, self.layers))
        return out

    def save(self, path: str | Path) -> None:
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @staticmethod
    def from_dict(data: Any, source: str = "controller") -> "Controller":
        """The controller a file's JSON describes, every field checked (RobotomError naming ``source``)."""

        def bad(msg: str) -> RobotomError:
            return RobotomError(f"{source}: {msg}")

        if not isinstance(data, dict):
            raise bad(f"expected a JSON object, not {_json_kind(data)}")
        if data.get("format") != FORMAT:
            raise bad(f"not a robotom controller (format should be {FORMAT!r})")
        version = data.get("version")
        if not _is_int(version):
            raise bad(f"'version' must be the integer {VERSION}, not {_json_kind(version)}")
        if version != VERSION:
            raise bad(f"unsupported version {_short(version)} (expected {VERSION})")
        transfer = data.get("transfer", TRANSFER)
        if transfer not in (TRANSFER, TRANSFER_CLIP):
            raise bad(f"unsupported transfer function {_short(data['transfer'])} "
                      f"(expected {TRANSFER!r} or {TRANSFER_CLIP!r})")
        world = data.get("world")
        if not isinstance(world, str):
            raise bad("missing 'world'" if world is None else f"'world' must be a string, not {_json_kind(world)}")
        layers = data.get("layers")
        if (
            not isinstance(layers, list)
            or len(layers) < 2
            or not all(_is_int(n) and 0 < n <= MAX_LAYER_SIZE for n in layers)
        ):
            raise bad(f"'layers' must be a list of at least two positive integers (at most {MAX_LAYER_SIZE})")
        weights, biases = data.get("weights"), data.get("biases")
        for key, value in (("weights", weights), ("biases", biases)):
            if value is None:
                raise bad(f"missing {key!r}")
            if not isinstance(value, list):
                raise bad(f"{key!r} must be a list (one per layer), not {_json_kind(value)}")
        if len(weights) != len(layers) - 1 or len(biases) != len(layers) - 1:
            raise bad(f"layers {_short(layers)} need {len(layers) - 1} weight matrices and bias vectors")
        flat = []
        for i, (n_in, n_out) in enumerate(zip(layers[:-1], layers[1:])):
            # Shapes first, by lengths alone (quick, whatever their size), then the numbers.
            w, b = weights[i], biases[i]
            if not isinstance(w, list):
                raise bad(f"layer {i}: weights must be a list of {n_out} rows, not {_json_kind(w)}")
            for r, row in enumerate(w):
                if not isinstance(row, list):
                    raise bad(f"layer {i}, row {r}: weights must be a list of {n_in} numbers, not {_json_kind(row)}")
            lengths = {len(row) for row in w}
            if len(lengths) > 1 and len(w) == n_out:
                r = next(r for r, row in enumerate(w) if len(row) != n_in)
                k = len(w[r])
                raise bad(f"layer {i}, row {r} has {k} number{'s' if k != 1 else ''}, expected {n_in}")
            if len(lengths) > 1:
                raise bad(f"layer {i}: weights have {len(w)} rows of unequal lengths, expected {n_out} rows of {n_in}")
            shape = [len(w), *lengths] if w else [0]
            if shape != [n_out, n_in]:
                raise bad(f"layer {i}: weights have shape {shape}, expected [{n_out}, {n_in}]")
            if not isinstance(b, list):
                raise bad(f"layer {i}: biases must be a list of {n_out} numbers, not {_json_kind(b)}")
            if len(b) != n_out:
                raise bad(f"layer {i}: biases have shape [{len(b)}], expected [{n_out}]")
            for r, row in enumerate(w):
                _check_numbers(row, lambda c: f"layer {i}, row {r}, column {c}: weights", bad)
            _check_numbers(b, lambda c: f"layer {i}, bias {c}: biases", bad)
            wa = np.array(w, dtype=np.float64).reshape(n_out, n_in)
            ba = np.array(b, dtype=np.float64).reshape(n_out)
            if not (np.all(np.isfinite(wa)) and np.all(np.isfinite(ba))):
                raise bad(f"layer {i}: non-finite weight or bias")
            flat += [wa.reshape(-1), ba]
        lag = data.get("motor_lag")
        if lag is not None:
            if not isinstance(lag, list) or len(lag) != 2 or layers[-1] != 2:
                raise bad("'motor_lag' must be a list of two numbers (one per output of a network with two)")
            _check_numbers(lag, lambda c: f"motor_lag {c}", bad)
            a = np.array(lag, dtype=np.float64)
            if not np.all((a >= 0) & (a <= LAG_MAX)):
                raise bad(f"'motor_lag' values must lie in [0, {LAG_MAX}]")
            flat.append(a)
        delay = data.get("sensor_delay")
        if delay is not None:
            _check_numbers([delay], lambda c: "sensor_delay", bad)
            if not 0 <= delay <= DELAY_MAX:
                raise bad(f"'sensor_delay' must lie in [0, {DELAY_MAX:g}] (steps)")
            flat.append(np.array([delay], dtype=np.float64))
        output = "clip" if transfer == TRANSFER_CLIP else "arctan"
        return Controller(world=world, layers=Layers(layers, output), params=np.concatenate(flat))

    @staticmethod
    def load(path: str | Path, world: Any | None = None) -> "Controller":
        """Read a controller file; with ``world``, check it fits that world.

        Any bytes give either a controller or a one-line RobotomError naming
        the file: too large, not UTF-8, not JSON (with the line), nested too
        deep, numbers beyond float range, or fields that do not fit.
        """
        path = Path(path)
        source = one_line(str(path), 1000)
        try:
            # O_NONBLOCK: a FIFO or device named like a file is refused below, not waited on
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
            with os.fdopen(fd, "rb") as f:
                if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                    raise RobotomError(f"{source}: not a regular file (a controller file is JSON on disk)")
                raw = f.read(MAX_FILE_BYTES + 1)
        except OSError as exc:
            raise RobotomError(f"cannot read controller {source}: {exc.strerror or exc}") from None
        ctrl = Controller.from_dict(parse_json(raw, source), source=source)
        if world is not None:
            ctrl.check_world(world, source=source)
        return ctrl

    def check_world(self, world: Any, source: str = "controller") -> None:
        if self.world != world.name:
            raise RobotomError(f"{source}: made for world {_short(self.world)}, not {world.name!r}")
        if self.layers[0] != world.n_inputs or self.layers[-1] != world.n_outputs:
            raise RobotomError(
                f"{source}: layers {list(self.layers)} do not fit {world.name!r} "
                f"({world.n_inputs} inputs, {world.n_outputs} outputs)"
            )


# -- reading untrusted bytes ---------------------------------------------------
class _BadJSON(Exception):
    """A parse hook's complaint (private): the message says what is wrong."""


# A JSON string, or an unterminated one up to the end of its line: so the
# depth scan below never counts brackets inside strings and runs in linear time.
_STRING = re.compile(r'"[^"\\\n]*(?:\\.[^"\\\n]*)*"?')


def _too_deep(text: str, limit: int) -> int | None:
    """The line where ``[`` and ``{`` (outside strings) first nest deeper than ``limit``, or None."""
    if text.count("[") + text.count("{") <= limit:
        return None
    bare = _STRING.sub("", text)
    codes = np.frombuffer(bare.encode("ascii", "replace"), dtype=np.uint8)
    step = np.isin(codes, (0x5B, 0x7B)).astype(np.int64) - np.isin(codes, (0x5D, 0x7D))
    deeper = np.flatnonzero(np.cumsum(step) > limit)
    if deeper.size == 0:
        return None
    return bare.count("\n", 0, int(deeper[0])) + 1


def _parse_int(s: str) -> int:
    digits = len(s.lstrip("-"))
    if digits > 330:  # beyond 1.8e308 (309 digits), and far from int()'s 4300-digit limit
        raise _BadJSON(f"integer {s[:12]}... ({digits} digits) is out of float range")
    return int(s)


def _parse_float(s: str) -> float:
    v = float(s)
    if not math.isfinite(v):
        raise _BadJSON(f"number {one_line(s, 40)} is out of float range")
    return v


def _parse_constant(s: str) -> Any:
    raise _BadJSON(f"non-finite number {s} (weights and biases must be finite JSON numbers)")


def _object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    d: dict[str, Any] = {}
    for k, v in pairs:
        if k in d:  # json.loads would keep the last one silently
            raise _BadJSON(f"duplicate key {_short(k)}")
        d[k] = v
    return d


def parse_json(raw: bytes, source: str) -> Any:
    """The JSON value in ``raw`` (a controller file's bytes), or a one-line RobotomError naming ``source``."""

    def bad(msg: str) -> RobotomError:
        return RobotomError(f"{source}: {msg}")

    if len(raw) > MAX_FILE_BYTES:
        raise bad(f"too large for a controller file (over {MAX_FILE_BYTES // (1024 * 1024)} MiB)")
    if raw.startswith((codecs.BOM_UTF32_LE, codecs.BOM_UTF32_BE)):
        raise bad("not UTF-8 text (UTF-32, by its byte order mark); save it as UTF-8")
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise bad("not UTF-8 text (UTF-16, by its byte order mark); save it as UTF-8")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise bad(f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})") from None
    text = text.removeprefix("\ufeff")  # a UTF-8 byte order mark, as some editors write
    line = _too_deep(text, MAX_DEPTH)
    if line is not None:
        raise bad(f"JSON nested too deep (more than {MAX_DEPTH} levels, line {line})")
    try:
        return json.loads(
            text, parse_int=_parse_int, parse_float=_parse_float, parse_constant=_parse_constant,
            object_pairs_hook=_object,
        )
    except json.JSONDecodeError as exc:
        raise bad(f"not valid JSON ({exc.msg}, line {exc.lineno})") from None
    except _BadJSON as exc:
        raise bad(str(exc)) from None
    except RecursionError:  # not reached after the depth check; kept as a guard
        raise bad(f"JSON nested too deep (more than {MAX_DEPTH} levels)") from None


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _json_kind(x: Any) -> str:
    """What a JSON value is, in JSON's words."""
    if x is None:
        return "null"
    if isinstance(x, bool):
        return f"a boolean ({'true' if x else 'false'})"
    if isinstance(x, str):
        return "a string"
    if isinstance(x, list):
        return "a list"
    if isinstance(x, dict):
        return "an object"
    if isinstance(x, (int, float)):
        return f"the number {_short(x)}"
    return f"a {type(x).__name__}"


def _short(x: Any) -> str:
    """``repr(x)`` for a message: one line, short."""
    try:
        return one_line(repr(x), 60)
    except ValueError:  # an int beyond int()'s 4300 digits (only from Python, not from a file)
        return f"an {type(x).__name__} too large to show"


def _check_numbers(values: list[Any], where: Callable[[int], str], bad: Callable[[str], RobotomError]) -> None:
    """Every value a real number (not a string, boolean or null) within float range."""
    for c, x in enumerate(values):
        t = type(x)
        if t is float:
            continue
        if t is int or (isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))):
            try:
                float(x)
            except OverflowError:
                what = _short(x)
                if _is_int(x):
                    try:
                        what = f"a {len(str(abs(x)))}-digit integer"
                    except ValueError:  # beyond int()'s 4300 digits (only from Python, not from a file)
                        what = "an integer of more than 4300 digits"
                raise bad(f"{where(c)} must be within float range, not {what}") from None
            continue
        raise bad(f"{where(c)} must be numbers, not {_json_kind(x)}")
