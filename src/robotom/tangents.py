"""Forward-mode derivatives of the kernels: Jacobians of rollouts and one-step residuals.

The observers fit by Levenberg-Marquardt (:mod:`robotom.lm`), which needs
the Jacobian of the residuals with respect to a model's ``N`` parameters.
Forward differences take ``N + 1`` rollouts per model and iteration (23 for
the car's 2-4-2 network, 31 for the trap car's 4-4-2), each bound by
transcendental functions (:mod:`robotom.kernels`). These kernels run each
rollout once and carry beside every state variable its tangent, the
derivative with respect to all ``N`` parameters (forward mode): the
transcendental functions are evaluated once per step, and the tangents cost
a few multiply-adds per parameter.

The chain rule, step by step (the kernels' own order of operations, so that
the poses these kernels return are the rollout kernel's bit for bit):

- sensor reading ``s = (1 + cos phi) / 2 / (1 + d^2 / r^2)`` of a source at
  distance ``d`` and angle ``phi`` off the sensor's axis; its partials with
  respect to the pose ``(x, y, h)`` are written out in :func:`_sensor_d`;
- network layers ``z_j = b_j + sum_i W_ji a_i``, ``a'_j = (2/pi) atan z_j``
  (Section 3): ``dz_j = sum_i W_ji da_i + a_i dW_ji + db_j``,
  ``da'_j = (2/pi) dz_j / (1 + z_j^2)``; a clipped network's outputs
  ``clip(z_j, -1, 1)``: ``dz_j`` inside the limits, 0 beyond them;
- the motor lag ``m <- a m + (1 - a) o`` (lagged networks): ``dm <- a dm +
  (1 - a) do + (m - o) da``, with ``da = +-1`` for the lag's own parameter
  (the triangle fold of :func:`robotom.kernels._lag`);
- the sensor delay (delayed networks) ``u = (1 - f) s_a + f s_b`` of two
  past readings (:func:`robotom.kernels.delayed_sensed`): ``du = (1 - f)
  ds_a + f ds_b + (s_b - s_a) dd``, each reading's tangent kept from its
  own step, with ``dd = +-1`` for the delay's parameter (its fold);
- the body, :func:`robotom.kernels._body_step`: car ``v = v_max o_0``,
  ``turn = |v| steer_max o_1 dt^2`` (Section 4); e-puck ``v = v_max (o_0 +
  o_1) / 2``, ``turn = v_max (o_1 - o_0) dt / axle``;
- the Euler step ``x += v dt cos h``, ``y += v dt sin h``, ``h += turn``.

Where the dynamics are not differentiable (``|v|`` at 0, the fold's
corners) the kernels take one side's derivative. The NumPy twin of each
kernel is central differences of the reference implementation
(:func:`rollout_jacobian_reference`, :func:`onestep_jacobian_reference`);
``tests/test_tangents.py`` checks that they agree.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from numba import njit, prange

from . import precompile
from .controller import clips, state_offsets
from .fastmath import atan, sincos
from .kernels import (CAR_BODY, DELAY_MAX, DELAY_SLOTS, EPUCK_BODY, LAG_MAX, TWO_OVER_PI, _body_step, _clip1,
                      _constants, _delay_parts, _lag, _residual, _unpack, _width, delayed_sensed, observed_inputs)
from .rollout import HEADING_SCALE, _kernel_spec, onestep_residuals_reference, rollout_reference
from .worlds.base import Scene, World


@njit(cache=True, error_model="numpy")
def _sensor_d(x, y, ux, uy, sx, sy, radius, reference, part, i):
    """One sensor's reading (as :func:`robotom.kernels._sensor`) and, into ``part[i]``, its
    partials with respect to ``(x, y, h)``.

    With ``v`` the vector from the sensor to the source, ``c = u.v / d`` and
    ``g = 1 / (1 + d^2 / r^2)``: ``ds = g (dc - (1 + c) g (v.dv) 2 / r^2) / 2``,
    ``dc = d(u.v) / d - c (v.dv) / d^2``. Moving the body by ``dx`` moves ``v``
    by ``-dx``; turning it turns the axis ``u`` by 90 degrees (``du = (-u_y,
    u_x)``) and moves the sensor by ``radius du``.
    """
    vx = sx - (x + radius * ux)
    vy = sy - (y + radius * uy)
    d2 = vx * vx + vy * vy
    d = math.sqrt(d2)
    den = 1.0 + d2 / (reference * reference)
    g = 1.0 / den
    q = 2.0 / (reference * reference)
    # v.dv for x, y, h
    vdx = -vx
    vdy = -vy
    cross = ux * vy - uy * vx  # du.v, the only change of u.v when turning (u.du = 0)
    vdh = -radius * cross
    if d > 1e-12:
        uv = ux * vx + uy * vy
        cos_phi = uv / d
        inv_d2 = 1.0 / d2
        dcx = -ux / d - cos_phi * vdx * inv_d2
        dcy = -uy / d - cos_phi * vdy * inv_d2
        dch = cross / d - cos_phi * vdh * inv_d2
    else:
        cos_phi = 1.0
        dcx = 0.0
        dcy = 0.0
        dch = 0.0
    s = 0.5 * (1.0 + cos_phi) / den
    k = (1.0 + cos_phi) * g * q
    part[i, 0] = 0.5 * g * (dcx - k * vdx)
    part[i, 1] = 0.5 * g * (dcy - k * vdy)
    part[i, 2] = 0.5 * g * (dch - k * vdh)
    return s


@njit(cache=True, error_model="numpy")
def _sense_d(x, y, ch, sh, ca, sa, lx, ly, tx, ty, radius, lref, tref, n_trap, buf, part):
    """:func:`robotom.kernels._sense`, with every reading's partials in ``part`` (n_in, 3)."""
    lux = ch * ca - sh * sa
    luy = sh * ca + ch * sa
    rux = ch * ca + sh * sa
    ruy = sh * ca - ch * sa
    buf[0] = _sensor_d(x, y, lux, luy, lx, ly, radius, lref, part, 0)
    buf[1] = _sensor_d(x, y, rux, ruy, lx, ly, radius, lref, part, 1)
    if n_trap > 0:
        buf[2] = _sensor_d(x, y, lux, luy, tx, ty, radius, tref, part, 2)
        buf[3] = _sensor_d(x, y, rux, ruy, tx, ty, radius, tref, part, 3)


@njit(cache=True, error_model="numpy")
def _transfer_d(s, clipped):
    """A neuron's transfer at its weighted sum ``s`` and the transfer's slope there: ``(2/pi)
    arctan`` (Section 3), or a clipped network's output neuron (slope 1 within the limits, 0 beyond)."""
    if clipped:
        return _clip1(s), (1.0 if -1.0 < s < 1.0 else 0.0)
    return TWO_OVER_PI * atan(s), TWO_OVER_PI / (1.0 + s * s)


@njit(cache=True, error_model="numpy")
def _forward_d(params, layers, buf_a, buf_b, tan_a, tan_b, part, state_tan, n_tan, given, clip_out):
    """The network (:func:`robotom.controller.forward`) with tangents; returns ``(outputs, their tangents)``.
    With ``clip_out`` the output neurons are a clipped network's (linear, clipped at [-1, 1]).

    The inputs' tangents are ``part[i] . (dx, dy, dh)`` (``state_tan`` rows 0-2): a free
    run's inputs depend on the parameters through the pose; with ``given``, they are
    ``tan_a`` (a delayed network's, :func:`_delayed_d`).
    """
    off = 0
    cur = buf_a
    nxt = buf_b
    tcur = tan_a
    tnxt = tan_b
    for l in range(layers.shape[0] - 1):
        n_in = layers[l]
        n_out = layers[l + 1]
        boff = off + n_in * n_out
        for j in range(n_out):
            s = params[boff + j]
            row = off + j * n_in
            for i in range(n_in):
                s += params[row + i] * cur[i]
            if l == 0 and not given:
                cx = 0.0
                cy = 0.0
                chh = 0.0
                for i in range(n_in):
                    cx += params[row + i] * part[i, 0]
                    cy += params[row + i] * part[i, 1]
                    chh += params[row + i] * part[i, 2]
                for n in range(n_tan):
                    tnxt[j, n] = cx * state_tan[0, n] + cy * state_tan[1, n] + chh * state_tan[2, n]
            else:
                for n in range(n_tan):
                    tnxt[j, n] = 0.0
                for i in range(n_in):
                    wji = params[row + i]
                    for n in range(n_tan):
                        tnxt[j, n] += wji * tcur[i, n]
            for i in range(n_in):
                tnxt[j, row + i] += cur[i]
            tnxt[j, boff + j] += 1.0
            nxt[j], f = _transfer_d(s, clip_out and l == layers.shape[0] - 2)
            for n in range(n_tan):
                tnxt[j, n] *= f
        off = boff + n_out
        tmp = cur
        cur = nxt
        nxt = tmp
        tmp2 = tcur
        tcur = tnxt
        tnxt = tmp2
    return cur, tcur


@njit(cache=True, error_model="numpy")
def _lag_slope(w, lag_off, j):
    """The derivative of :func:`robotom.kernels._lag` with respect to its parameter (+-1)."""
    return _fold_slope(w[lag_off + j], LAG_MAX)


@njit(cache=True, error_model="numpy")
def _fold_slope(p, top):
    """The derivative of a parameter folded into [0, top] (a triangle wave) with respect to it (+-1)."""
    a = abs(p) % (2.0 * top)
    sign = 1.0 if p >= 0.0 else -1.0
    return -sign if a > top else sign


@njit(cache=True, error_model="numpy")
def _delayed_d(t, whole, frac, slope, delay_off, buf, tan, part, state_tan, hist, thist, n_in, n_tan):
    """A delayed network's inputs at step ``t`` and their tangents, into ``buf`` and ``tan``:
    the step's readings ``buf`` (with partials ``part``) are kept in ``hist`` and ``thist``
    (tangents ``part . (dx, dy, dh)``), and the readings ``whole + frac`` steps before are read
    back, as in :func:`robotom.kernels._rollout_block`."""
    slot = t % DELAY_SLOTS
    for q in range(n_in):
        hist[slot, q] = buf[q]
        for n in range(n_tan):
            thist[slot, q, n] = part[q, 0] * state_tan[0, n] + part[q, 1] * state_tan[1, n] + part[q, 2] * state_tan[2, n]
    ja = max(t - whole, 0)
    sa = ja % DELAY_SLOTS
    sb = max(ja - 1, 0) % DELAY_SLOTS
    for q in range(n_in):
        buf[q] = (1.0 - frac) * hist[sa, q] + frac * hist[sb, q]
        for n in range(n_tan):
            tan[q, n] = (1.0 - frac) * thist[sa, q, n] + frac * thist[sb, q, n]
        tan[q, delay_off] += (hist[sb, q] - hist[sa, q]) * slope


@njit(cache=True, error_model="numpy")
def _lagged_d(w, lag_off, o, to, m0, m1, state_tan, n_tan):
    """The motor lag ``m <- a m + (1 - a) o`` with the motor states' tangents (``state_tan`` rows 3, 4)
    updated in place; returns the new ``(m0, m1)``."""
    a0 = _lag(w, lag_off, 0)
    a1 = _lag(w, lag_off, 1)
    for n in range(n_tan):
        state_tan[3, n] = a0 * state_tan[3, n] + (1.0 - a0) * to[0, n]
        state_tan[4, n] = a1 * state_tan[4, n] + (1.0 - a1) * to[1, n]
    state_tan[3, lag_off] += (m0 - o[0]) * _lag_slope(w, lag_off, 0)
    state_tan[4, lag_off + 1] += (m1 - o[1]) * _lag_slope(w, lag_off, 1)
    return a0 * m0 + (1.0 - a0) * o[0], a1 * m1 + (1.0 - a1) * o[1]


@njit(cache=True, error_model="numpy")
def _body_d(body, dt, vmax, third, o0, o1):
    """Partials of :func:`robotom.kernels._body_step`'s ``(v, turn)`` with respect to ``(o0, o1)``."""
    if body == CAR_BODY:
        v = vmax * o0
        sign = 1.0 if v >= 0.0 else -1.0
        return vmax, 0.0, sign * vmax * third * o1 * dt * dt, abs(v) * third * dt * dt
    if body == EPUCK_BODY:
        return 0.5 * vmax, 0.5 * vmax, -vmax / third * dt, vmax / third * dt
    return math.nan, math.nan, math.nan, math.nan


@njit(cache=True, error_model="numpy")
def _scratch(layers, n_pairs, n_tan):
    """Per-pair tangent buffers: the network's two layer buffers, the pose and motor states',
    the sensor partials (the kernels' scalar scratch comes from :func:`robotom.kernels._unpack`)."""
    width = _width(layers)
    return np.empty((n_pairs, 2, width, n_tan)), np.zeros((n_pairs, 5, n_tan)), np.empty((n_pairs, width, 3))


@njit(cache=True, parallel=True, error_model="numpy")
def rollout_jacobian_kernel(params, layers, lights, traps, starts, body, body_p, sensor_p, n_trap, steps,
                            out, jac, lag_off=-1, delay_off=-1, clip_out=0):
    """:func:`robotom.kernels.rollout_kernel` (``out`` the same poses, bit for bit) and
    ``jac[p, k, t, c, n]``, the derivative of position ``c`` (x, y) at step ``t`` with respect
    to parameter ``n`` of model ``p``; jac (P, K, steps + 1, 2, N), written in place."""
    n_pairs = params.shape[0] * lights.shape[0]
    scratch = _unpack(layers, n_pairs, body_p, sensor_p)[0]
    tans, states, parts = _scratch(layers, n_pairs, params.shape[1])
    for idx in prange(n_pairs):
        _rollout_jacobian_pair(np.int64(idx), params, layers, lights, traps, starts, body, body_p, sensor_p, n_trap,
                               steps, out, jac, lag_off, delay_off, clip_out, scratch, tans, states, parts)


@njit(cache=True, error_model="numpy")
def _rollout_jacobian_pair(idx, params, layers, lights, traps, starts, body, body_p, sensor_p, n_trap, steps, out, jac,
                           lag_off, delay_off, clip_out, scratch, tans, states, parts):
    """Pair ``idx`` (model ``idx // K``, scene ``idx % K``) of :func:`rollout_jacobian_kernel`."""
    n_k = lights.shape[0]
    n_tan = params.shape[1]
    dt, vmax, third, radius, lref, tref, ca, sa = _constants(body_p, sensor_p)
    p = idx // n_k
    k = idx - p * n_k
    w = params[p]
    buf_a = scratch[idx, 0]
    buf_b = scratch[idx, 1]
    st = states[idx]
    part = parts[idx]
    lx = lights[k, 0]
    ly = lights[k, 1]
    tx = traps[k, 0]
    ty = traps[k, 1]
    x = starts[k, 0]
    y = starts[k, 1]
    h = starts[k, 2]
    out[p, k, 0, 0] = x
    out[p, k, 0, 1] = y
    out[p, k, 0, 2] = h
    for n in range(n_tan):
        jac[p, k, 0, 0, n] = 0.0
        jac[p, k, 0, 1, n] = 0.0
    m0 = 0.0
    m1 = 0.0
    n_in = layers[0]
    delayed = delay_off >= 0
    whole, frac = _delay_parts(w[delay_off]) if delayed else (0, 0.0)
    slope = _fold_slope(w[delay_off], DELAY_MAX) if delayed else 0.0
    hist = np.empty((DELAY_SLOTS if delayed else 0, n_in))  # a delayed network's readings so far
    thist = np.empty((DELAY_SLOTS if delayed else 0, n_in, n_tan))  # and their tangents
    for t in range(steps):
        sh, ch = sincos(h)
        _sense_d(x, y, ch, sh, ca, sa, lx, ly, tx, ty, radius, lref, tref, n_trap, buf_a, part)
        if delayed:
            _delayed_d(t, whole, frac, slope, delay_off, buf_a, tans[idx, 0], part, st, hist, thist, n_in, n_tan)
        o, to = _forward_d(w, layers, buf_a, buf_b, tans[idx, 0], tans[idx, 1], part, st, n_tan, delayed, clip_out)
        if lag_off >= 0:
            m0, m1 = _lagged_d(w, lag_off, o, to, m0, m1, st, n_tan)
            v, turn = _body_step(body, dt, vmax, third, m0, m1)
            cv0, cv1, ct0, ct1 = _body_d(body, dt, vmax, third, m0, m1)
            t0 = st[3]
            t1 = st[4]
        else:
            v, turn = _body_step(body, dt, vmax, third, o[0], o[1])
            cv0, cv1, ct0, ct1 = _body_d(body, dt, vmax, third, o[0], o[1])
            t0 = to[0]
            t1 = to[1]
        vdt = v * dt
        for n in range(n_tan):
            dv = cv0 * t0[n] + cv1 * t1[n]
            dh = st[2, n]
            st[0, n] += dt * dv * ch - vdt * sh * dh
            st[1, n] += dt * dv * sh + vdt * ch * dh
            st[2, n] = dh + ct0 * t0[n] + ct1 * t1[n]
            jac[p, k, t + 1, 0, n] = st[0, n]
            jac[p, k, t + 1, 1, n] = st[1, n]
        x += v * dt * ch
        y += v * dt * sh
        h += turn
        out[p, k, t + 1, 0] = x
        out[p, k, t + 1, 1] = y
        out[p, k, t + 1, 2] = h


@njit(cache=True, parallel=True, error_model="numpy")
def onestep_jacobian_kernel(params, layers, poses, lights, traps, body, body_p, sensor_p, n_trap, heading_scale,
                            out, jac, lag_off=-1, delay_off=-1, clip_out=0):
    """:func:`robotom.kernels.onestep_kernel` (``out`` the same residuals, bit for bit) and
    ``jac[p, k, t, c, n]``, the derivative of residual component ``c`` (dx, dy, scaled
    dheading) at step ``t`` with respect to parameter ``n``; jac (P, K, T, 3, N), in place.

    The model's inputs are the observed poses, constants: only its outputs
    (and a lagged network's motor state, carried along) depend on the
    parameters, and a delayed network's inputs on its delay. As in the one-step kernel, the inputs are sensed once per
    scene and step for all models, and every model runs on all steps at
    once (the steps are the SIMD lanes); each tangent is computed with the
    operations of :func:`_forward_d` in its order.
    """
    sensed = observed_inputs(layers, poses, lights, traps, sensor_p, n_trap)  # inputs, cos h, sin h
    for idx in prange(params.shape[0] * poses.shape[0]):
        _onestep_jacobian_pair(np.int64(idx), params, layers, poses, sensed, body, body_p, heading_scale, out, jac,
                               lag_off, delay_off, clip_out)


@njit(cache=True, error_model="numpy")
def _onestep_jacobian_pair(idx, params, layers, poses, sensed, body, body_p, heading_scale, out, jac, lag_off,
                           delay_off, clip_out):
    """Pair ``idx`` (model ``idx // K``, scene ``idx % K``) of :func:`onestep_jacobian_kernel`."""
    n_k = poses.shape[0]
    n_t = poses.shape[1] - 1
    n_tan = params.shape[1]
    n_in = layers[0]
    n_layers = layers.shape[0]
    width = _width(layers)
    dt, vmax, third = body_p[0], body_p[1], body_p[2]
    p = idx // n_k
    k = idx - p * n_k
    w = params[p]
    act = np.empty((2, width, n_t))  # a layer's inputs and outputs, over the steps
    tan = np.empty((2, width, n_tan, n_t))  # and their tangents
    inputs = sensed[k]
    dinputs = sensed[k]  # a delayed network's: their derivatives with respect to the delay
    delay_slope = 0.0
    if delay_off >= 0:
        whole, frac = _delay_parts(w[delay_off])
        inputs, dinputs = delayed_sensed(sensed[k], n_in, whole, frac)
        delay_slope = _fold_slope(w[delay_off], DELAY_MAX)
    off = 0
    cur = 0
    for l in range(n_layers - 1):
        n_a = layers[l]
        n_out = layers[l + 1]
        boff = off + n_a * n_out
        a = inputs if l == 0 else act[cur]
        z = act[0] if l == 0 else act[1 - cur]
        ta = tan[cur]
        tz = tan[0] if l == 0 else tan[1 - cur]
        for j in range(n_out):
            row = off + j * n_a
            for t in range(n_t):
                z[j, t] = w[boff + j]
            for q in range(n_a):
                wq = w[row + q]
                for t in range(n_t):
                    z[j, t] += wq * a[q, t]
            for n in range(n_tan):
                for t in range(n_t):
                    tz[j, n, t] = 0.0
            if l == 0 and delay_off >= 0:
                for q in range(n_a):
                    wq = w[row + q] * delay_slope
                    for t in range(n_t):
                        tz[j, delay_off, t] += wq * dinputs[q, t]
            if l > 0:
                for q in range(n_a):
                    wq = w[row + q]
                    for n in range(n_tan):
                        for t in range(n_t):
                            tz[j, n, t] += wq * ta[q, n, t]
            for q in range(n_a):
                for t in range(n_t):
                    tz[j, row + q, t] += a[q, t]
            for t in range(n_t):
                tz[j, boff + j, t] += 1.0
            clipped = clip_out and l == n_layers - 2  # a clipped network's output neurons
            for t in range(n_t):
                z[j, t], f = _transfer_d(z[j, t], clipped)
                for n in range(n_tan):
                    tz[j, n, t] *= f
        off = boff + n_out
        cur = 0 if l == 0 else 1 - cur
    o = act[cur]
    to = tan[cur]
    if lag_off >= 0:  # the motor state and its tangents, carried along the steps (:func:`_lagged_d`)
        a0 = _lag(w, lag_off, 0)
        a1 = _lag(w, lag_off, 1)
        s0 = _lag_slope(w, lag_off, 0)
        s1 = _lag_slope(w, lag_off, 1)
        st = np.zeros((2, n_tan))
        m0 = 0.0
        m1 = 0.0
        for t in range(n_t):
            for n in range(n_tan):
                st[0, n] = a0 * st[0, n] + (1.0 - a0) * to[0, n, t]
                st[1, n] = a1 * st[1, n] + (1.0 - a1) * to[1, n, t]
            st[0, lag_off] += (m0 - o[0, t]) * s0
            st[1, lag_off + 1] += (m1 - o[1, t]) * s1
            m0 = a0 * m0 + (1.0 - a0) * o[0, t]
            m1 = a1 * m1 + (1.0 - a1) * o[1, t]
            o[0, t] = m0
            o[1, t] = m1
            for n in range(n_tan):
                to[0, n, t] = st[0, n]
                to[1, n, t] = st[1, n]
    for t in range(n_t):
        v, turn = _body_step(body, dt, vmax, third, o[0, t], o[1, t])
        cv0, cv1, ct0, ct1 = _body_d(body, dt, vmax, third, o[0, t], o[1, t])
        ch = sensed[k, n_in, t]
        sh = sensed[k, n_in + 1, t]
        for n in range(n_tan):
            dv = cv0 * to[0, n, t] + cv1 * to[1, n, t]
            jac[p, k, t, 0, n] = dt * dv * ch
            jac[p, k, t, 1, n] = dt * dv * sh
            jac[p, k, t, 2, n] = heading_scale * (ct0 * to[0, n, t] + ct1 * to[1, n, t])
        _residual(out, p, k, t, poses, v, turn, dt, ch, sh, heading_scale)


def _args(world: World, params: np.ndarray, layers: Sequence[int]):
    spec = _kernel_spec(world)
    if spec is None:
        return None
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=np.float64)
    lag_off, delay_off = state_offsets(params.shape[1], layers)
    return params, np.asarray(layers, dtype=np.int64), lag_off, delay_off, int(clips(layers)), spec


def rollout_jacobian(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, steps: int | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Poses ``(P, K, T + 1, 3)`` as :func:`robotom.rollout.rollout`, and the Jacobian of their
    positions ``(P, K, T + 1, 2, N)``; ``None`` for a world without a kernel (then differences)."""
    args = _args(world, params, layers)
    if args is None:
        return None
    params, lay, lag_off, delay_off, clip_out, (body, body_p, sensor_p, n_trap) = args
    steps = world.steps if steps is None else int(steps)
    out = np.empty((params.shape[0], len(scene), steps + 1, 3))
    jac = np.empty((params.shape[0], len(scene), steps + 1, 2, params.shape[1]))
    precompile.wait("rollout_jacobian")
    rollout_jacobian_kernel(params, lay, np.ascontiguousarray(scene.lights), np.ascontiguousarray(scene.traps),
                            np.ascontiguousarray(scene.starts), body, body_p, sensor_p, n_trap, steps, out, jac,
                            lag_off, delay_off, clip_out)
    return out, jac


def onestep_jacobian(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, traj: np.ndarray,
    heading_scale: float = HEADING_SCALE,
) -> tuple[np.ndarray, np.ndarray] | None:
    """One-step residuals ``(P, K, T, 3)`` as :func:`robotom.rollout.onestep_residuals`, and their
    Jacobian ``(P, K, T, 3, N)``; ``None`` for a world without a kernel."""
    args = _args(world, params, layers)
    if args is None:
        return None
    params, lay, lag_off, delay_off, clip_out, (body, body_p, sensor_p, n_trap) = args
    n_t = traj.shape[1] - 1
    out = np.empty((params.shape[0], len(scene), n_t, 3))
    jac = np.empty((params.shape[0], len(scene), n_t, 3, params.shape[1]))
    precompile.wait("onestep_jacobian")
    onestep_jacobian_kernel(params, lay, np.ascontiguousarray(traj, dtype=np.float64),
                            np.ascontiguousarray(scene.lights), np.ascontiguousarray(scene.traps), body, body_p,
                            sensor_p, n_trap, float(heading_scale), out, jac, lag_off, delay_off, clip_out)
    return out, jac


def _central(f, params: np.ndarray, step: float) -> np.ndarray:
    """Central differences of ``f`` (a function of one parameter row) at every row, last axis N."""
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    cols = []
    for n in range(params.shape[1]):
        h = step * (1.0 + np.abs(params[:, n]))
        up, down = params.copy(), params.copy()
        up[:, n] += h
        down[:, n] -= h
        fu, fd = f(up), f(down)
        cols.append((fu - fd) / (2.0 * h).reshape((-1,) + (1,) * (fu.ndim - 1)))
    return np.stack(cols, axis=-1)


def rollout_jacobian_reference(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, steps: int | None = None,
    step: float = 1e-6,
) -> np.ndarray:
    """The NumPy twin of :func:`rollout_jacobian`'s Jacobian: central differences of
    :func:`robotom.rollout.rollout_reference`'s positions, ``(P, K, T + 1, 2, N)``."""
    return _central(lambda p: rollout_reference(world, p, layers, scene, steps)[..., :2], params, step)


def onestep_jacobian_reference(
    world: World, params: np.ndarray, layers: Sequence[int], scene: Scene, traj: np.ndarray,
    heading_scale: float = HEADING_SCALE, step: float = 1e-6,
) -> np.ndarray:
    """The NumPy twin of :func:`onestep_jacobian`'s Jacobian: central differences of
    :func:`robotom.rollout.onestep_residuals_reference`, ``(P, K, T, 3, N)``."""
    return _central(lambda p: onestep_residuals_reference(world, p, layers, scene, traj, heading_scale),
                    params, step)


from . import kernelcache as _kernelcache  # noqa: E402 - after the kernels it applies to

_kernelcache.install(globals())  # cached kernels load without Numba's registry refresh
