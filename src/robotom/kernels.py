"""The hot loops: Numba kernels for P controllers x K scenes x T steps.

:func:`rollout_kernel` simulates every pair (controller p, scene k) for T
steps, in blocks of pairs side by side on SIMD lanes, the blocks in
parallel (``prange``); :func:`onestep_kernel`
puts every controller at every observed pose for one step (teacher-forced
residuals). Both repeat, inline, the reference physics of
:mod:`robotom.worlds`: the sensor model of
:class:`~robotom.worlds.base.SensorConfig` (:func:`_sensor`), the network of
:func:`robotom.controller.forward` (Section 3: weighted sums, one bias per
neuron, arctan) and the body's step
(:func:`_body_step`, written once for both kernels, so that a controller's
one-step prediction from a pose of its own rollout is that rollout's next
pose bit for bit). Scratch buffers are allocated once per call, never inside
the step loop. The arctangent, sine and cosine are :mod:`robotom.fastmath`'s
(vectorisable, within three units in the last place of the C library's).
``tests/test_kernels.py`` checks the kernels against the NumPy reference
for every registered world.

A model may carry a motor lag (:mod:`robotom.controller`, "lagged
networks"): then ``lag_off`` is the index in each parameter row where its
two lag parameters start (``-1``: none), and each output moves
``1 - a`` of the way from its last value to the network's command per
step, from 0, with ``a`` the parameter folded into ``[0, LAG_MAX]``
(:func:`_fold`). A model may instead carry a sensor delay (a delayed
network): ``delay_off`` is the index of its delay parameter (``-1``:
none), folded into ``[0, DELAY_MAX]`` steps (:func:`_fold_delay`), and the
network reads at step ``t`` the readings ``(1 - f) s[t - i] + f s[t - i -
1]`` (``i`` the delay's whole part, ``f`` the rest, the first reading
before step 0; :func:`robotom.controller.delayed_inputs`). The lag and the
delay are the models' only state. A clipped network's (``clip_out`` 1, a
:class:`robotom.controller.Layers` whose ``output`` is ``"clip"``) output
neurons are linear and clipped at [-1, 1] (:func:`_clip1`) instead of
arctan.

Bodies are named by integer codes, :data:`CAR_BODY` = 0 and
:data:`EPUCK_BODY` = 1 (:data:`BODIES` maps every known code to its name;
the worlds take their ``kernel_body`` from here). An unknown code makes the
kernels write NaN; :mod:`robotom.rollout` refuses such a world before the
kernel runs. Body parameters come in a flat array: car
``[dt, max_speed, max_steering]``, e-puck ``[dt, max_wheel_speed, axle]``
(s, cm/s, rad or cm). Sensor parameters are
``[body_radius, angle, light_reference, trap_reference]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .controller import DELAY_MAX
from .fastmath import atan, sincos

TWO_OVER_PI = 2.0 / math.pi
#: the most pairs (controller, scene) that the rollout kernel steps side by side, one per
#: SIMD lane (ten 512-bit vectors, :mod:`robotom.simd`; :func:`_lanes` picks the block's width;
#: README "Speed" has the widths measured)
BLOCK = 80

#: body code of the paper's three-wheeled car (:mod:`robotom.worlds.car`)
CAR_BODY = 0
#: body code of the differential-drive e-puck (:mod:`robotom.worlds.epuck`)
EPUCK_BODY = 1
#: every body code the kernels know, and its name
BODIES = {CAR_BODY: "car", EPUCK_BODY: "e-puck"}


@njit(cache=True, error_model="numpy")
def _sensor(x, y, ux, uy, sx, sy, radius, reference):
    """One directional sensor's reading of a point source (cardioid x 1/(1+d^2/r^2)).

    ``(ux, uy)`` is the sensor's unit axis; the sensor sits at ``radius``
    along it from the body's centre ``(x, y)``.
    """
    vx = sx - (x + radius * ux)
    vy = sy - (y + radius * uy)
    d2 = vx * vx + vy * vy
    d = math.sqrt(d2)
    if d > 1e-12:
        cos_phi = (ux * vx + uy * vy) / d
    else:
        cos_phi = 1.0
    return 0.5 * (1.0 + cos_phi) / (1.0 + d2 / (reference * reference))


@njit(cache=True, error_model="numpy")
def _sense(x, y, ch, sh, ca, sa, lx, ly, tx, ty, radius, lref, tref, n_trap, buf):
    """All sensor readings at pose ``(x, y)``, heading ``(cos, sin) = (ch, sh)``, into ``buf``.

    The sensor axes are the heading rotated by +-angle (``ca``, ``sa`` its
    cosine and sine): one cos and sin of the heading per step serve both
    sensors and the Euler step.
    """
    lux = ch * ca - sh * sa  # left axis, heading + angle
    luy = sh * ca + ch * sa
    rux = ch * ca + sh * sa  # right axis, heading - angle
    ruy = sh * ca - ch * sa
    buf[0] = _sensor(x, y, lux, luy, lx, ly, radius, lref)  # left light
    buf[1] = _sensor(x, y, rux, ruy, lx, ly, radius, lref)  # right light
    if n_trap > 0:
        buf[2] = _sensor(x, y, lux, luy, tx, ty, radius, tref)
        buf[3] = _sensor(x, y, rux, ruy, tx, ty, radius, tref)


#: the largest motor lag a lagged network can have (a lag of 1 would never move)
LAG_MAX = 0.99


@njit(cache=True, error_model="numpy")
def _fold(value):
    """A lag parameter folded into [0, LAG_MAX] (a triangle wave, the identity on
    [0, LAG_MAX]: no flat region, where a fit could not move it)."""
    a = abs(value) % (2.0 * LAG_MAX)
    return 2.0 * LAG_MAX - a if a > LAG_MAX else a


#: readings a delayed network keeps: the step's own and DELAY_MAX + 1 before it
DELAY_SLOTS = int(DELAY_MAX) + 2


@njit(cache=True, error_model="numpy")
def _fold_delay(value):
    """A delay parameter folded into [0, DELAY_MAX] (as :func:`_fold` a lag)."""
    a = abs(value) % (2.0 * DELAY_MAX)
    return 2.0 * DELAY_MAX - a if a > DELAY_MAX else a


@njit(cache=True, error_model="numpy")
def _delay_parts(value):
    """The folded delay's whole steps ``i`` and fraction ``f`` (:func:`_fold_delay`)."""
    d = _fold_delay(value)
    i = int(math.floor(d))
    return i, d - i


@njit(cache=True, error_model="numpy")
def _clip1(z):
    """A clipped network's output neuron, ``clip(z, -1, 1)`` (NaN stays NaN)."""
    return -1.0 if z < -1.0 else (1.0 if z > 1.0 else z)


@njit(cache=True, error_model="numpy")
def _transfer(z, j, n, clipped):
    """Neuron ``j``'s transfer on its weighted sums ``z[j, :n]`` (the lanes or the steps), in place:
    ``(2/pi) arctan`` (Section 3), or for a clipped network's output neuron :func:`_clip1`."""
    if clipped:
        for i in range(n):
            z[j, i] = _clip1(z[j, i])
    else:
        for i in range(n):
            z[j, i] = TWO_OVER_PI * atan(z[j, i])


@njit(cache=True, error_model="numpy")
def _lag(w, lag_off, j):
    """Lag ``j`` of the parameter row ``w`` (:func:`_fold`)."""
    return _fold(w[lag_off + j])


@njit(cache=True, error_model="numpy")
def _body_step(body, dt, vmax, third, o0, o1):
    """One step of the body under network outputs ``(o0, o1)`` in [-1, 1].

    Returns ``(v, turn)``: the forward speed in cm/s, along the old heading,
    and the change of heading in this step (rad). The caller moves the pose
    by ``v dt (cos h, sin h)`` and adds ``turn`` to ``h``, as
    :func:`robotom.worlds.base.advance` does. ``third`` is the body's third
    parameter (car: max steering, rad; e-puck: axle, cm). An unknown
    ``body`` gives NaN.
    """
    if body == CAR_BODY:
        # Section 4 heuristic, d_alpha = 100 |speed[m/s]| steer dt^2
        # = |v[cm/s]| steer dt^2 (robotom.worlds.car). The order of the
        # products is the one the committed results were computed with.
        v = vmax * o0
        steer = third * o1
        return v, abs(v) * steer * dt * dt
    if body == EPUCK_BODY:
        # unicycle model (robotom.worlds.epuck): v = (v_l + v_r) / 2,
        # omega = (v_r - v_l) / axle, turn = omega dt
        vl = vmax * o0
        vr = vmax * o1
        return 0.5 * (vl + vr), (vr - vl) / third * dt
    return math.nan, math.nan


@njit(cache=True, error_model="numpy")
def _width(layers):
    """The widest layer of a network (its buffers' size)."""
    width = 0
    for l in range(layers.shape[0]):
        width = max(width, layers[l])
    return width


@njit(cache=True, error_model="numpy")
def _constants(body_p, sensor_p):
    """What every kernel reads before its loop: dt, max speed, third (car: max steering,
    rad; e-puck: axle, cm), sensor radius, light and trap references, and the cosine and
    sine of the sensor angle."""
    sa, ca = sincos(sensor_p[1])
    return body_p[0], body_p[1], body_p[2], sensor_p[0], sensor_p[2], sensor_p[3], ca, sa


@njit(cache=True, error_model="numpy")
def _unpack(layers, n_pairs, body_p, sensor_p):
    """Per-pair scratch buffers for the network, and :func:`_constants`."""
    scratch = np.empty((n_pairs, 2, _width(layers)))
    dt, vmax, third, radius, lref, tref, ca, sa = _constants(body_p, sensor_p)
    return scratch, dt, vmax, third, radius, lref, tref, ca, sa


@njit(cache=True, error_model="numpy")
def observed_inputs(layers, poses, lights, traps, sensor_p, n_trap):
    """``(K, n_in + 2, T)``: what a model senses at every observed pose but the last, and the
    heading's cosine and sine there. It does not depend on the model, so the one-step kernels
    compute it once for all of them."""
    n_k = poses.shape[0]
    n_t = poses.shape[1] - 1
    n_in = layers[0]
    radius, lref, tref = sensor_p[0], sensor_p[2], sensor_p[3]
    sa, ca = sincos(sensor_p[1])
    sensed = np.empty((n_k, n_in + 2, n_t))
    buf = np.empty(4)
    for k in range(n_k):
        for t in range(n_t):
            sh, ch = sincos(poses[k, t, 2])
            _sense(poses[k, t, 0], poses[k, t, 1], ch, sh, ca, sa, lights[k, 0], lights[k, 1], traps[k, 0],
                   traps[k, 1], radius, lref, tref, n_trap, buf)
            for i in range(n_in):
                sensed[k, i, t] = buf[i]
            sensed[k, n_in, t] = ch
            sensed[k, n_in + 1, t] = sh
    return sensed


@njit(cache=True, error_model="numpy")
def _residual(out, p, k, t, poses, v, turn, dt, ch, sh, heading_scale):
    """``out[p, k, t]``: the model's next pose from observed pose ``t`` minus the observed one,
    ``(dx, dy, heading_scale * dheading)``, the heading's difference wrapped to [-pi, pi)."""
    two_pi = 2.0 * math.pi
    out[p, k, t, 0] = poses[k, t, 0] + v * dt * ch - poses[k, t + 1, 0]
    out[p, k, t, 1] = poses[k, t, 1] + v * dt * sh - poses[k, t + 1, 1]
    dh = poses[k, t, 2] + turn - poses[k, t + 1, 2]
    dh -= two_pi * math.floor(dh / two_pi + 0.5)
    out[p, k, t, 2] = heading_scale * dh


@njit(cache=True, error_model="numpy")
def _pair(q, n_k):
    """Controller and scene of pair ``q`` (scenes vary fastest)."""
    p = q // n_k
    return p, q - p * n_k


@njit(cache=True, error_model="numpy")
def _advance_lanes(body, st, o, dt, vmax, third):
    """The Euler step of every lane of a block: pose ``st[0:3]`` by :func:`_body_step` under
    outputs ``o``, along the heading's cosine and sine ``st[3:5]``."""
    for i in range(st.shape[1]):
        v, turn = _body_step(body, dt, vmax, third, o[0, i], o[1, i])
        st[0, i] += v * dt * st[3, i]
        st[1, i] += v * dt * st[4, i]
        st[2, i] += turn


@njit(cache=True, error_model="numpy")
def _lanes(n_pairs, n_threads):
    """Pairs per block of :func:`rollout_kernel`: at most :data:`BLOCK`, a multiple of 8 lanes
    (whole vectors), and as many blocks as a multiple of the threads where that rounding allows,
    so that no thread waits for a last block (40 candidates with two threads: on 4, 12 or 20
    lights blocks of 80, two lights each; on 2 lights 2 of 40; on one light, 2 of 24; on an odd
    number from 5 on, the rounding leaves one block over: lanes that are not whole vectors were
    measured slower)."""
    n_blocks = (n_pairs + BLOCK - 1) // BLOCK
    n_blocks = ((n_blocks + n_threads - 1) // n_threads) * n_threads
    per = (n_pairs + n_blocks - 1) // n_blocks
    return max(8, ((per + 7) // 8) * 8)


@njit(cache=True, parallel=True, error_model="numpy")
def rollout_kernel(params, layers, lights, traps, starts, body, body_p, sensor_p, n_trap, steps, out, lag_off=-1,
                   n_threads=1, delay_off=-1, clip_out=0):
    """Fill ``out[p, k, t] = (x, y, heading)`` for every controller, scene and step.

    params (P, N_w) float64 (``N_w + 2`` for lagged networks, ``lag_off`` =
    ``N_w``; one more column for a delay, ``delay_off`` its index: the last;
    :func:`robotom.controller.state_offsets`); clip_out 1 for a clipped network's linear, clipped
    outputs; layers (L,) int64; lights,
    traps (K, 2); starts (K, 3); body a code of :data:`BODIES`; out (P, K,
    steps + 1, 3), written in place.

    The P*K pairs go in blocks of at most :data:`BLOCK` (:func:`_lanes`;
    ``prange`` over blocks, ``n_threads`` the threads that share them); a
    block's state, inputs and weights are stored lane by lane, and every
    stage of a step is a loop over the lanes with no call and no branch in
    it (:mod:`robotom.fastmath`), so the compiler runs the lanes on SIMD
    registers. The arithmetic per pair is that of :func:`onestep_kernel`
    (the same helpers, in the same order), so a pair's path does not depend
    on its block.
    """
    n_pairs = params.shape[0] * lights.shape[0]
    lanes = _lanes(n_pairs, n_threads)
    for blk in prange((n_pairs + lanes - 1) // lanes):
        _rollout_block(np.int64(blk), lanes, params, layers, lights, traps, starts, body, body_p, sensor_p, n_trap,
                       steps, out, lag_off, delay_off, clip_out)


@njit(cache=True, error_model="numpy")
def _rollout_block(blk, B, params, layers, lights, traps, starts, body, body_p, sensor_p, n_trap, steps, out, lag_off,
                   delay_off, clip_out):
    """Block ``blk`` of ``B`` pairs of :func:`rollout_kernel`."""
    n_k = lights.shape[0]
    n_w = params.shape[1]
    n_pairs = params.shape[0] * n_k
    n_layers = layers.shape[0]
    width = _width(layers)
    dt, vmax, third, radius, lref, tref, ca, sa = _constants(body_p, sensor_p)
    lo = blk * B
    n = min(B, n_pairs - lo)
    w = np.empty((n_w, B))  # weights, lane by lane (a padded lane repeats the last pair)
    st = np.empty((9, B))  # x, y, h, cos h, sin h, light x, y, trap x, y
    m = np.zeros((2, B))  # lagged outputs
    buf = np.empty((2, width, B))
    path = np.empty((steps + 1, 3, B))  # the block's paths, written lane by lane, copied out at the end
    n_sens = layers[0]
    hist = np.empty((DELAY_SLOTS if delay_off >= 0 else 0, n_sens, B))  # a delayed network's readings so far
    whole = np.zeros(B, dtype=np.int64)  # and its delay's whole steps and fraction
    frac = np.zeros(B)
    for i in range(B):
        p, k = _pair(lo + min(i, n - 1), n_k)
        for j in range(n_w):
            w[j, i] = params[p, j]
        st[0, i] = starts[k, 0]
        st[1, i] = starts[k, 1]
        st[2, i] = starts[k, 2]
        st[5, i] = lights[k, 0]
        st[6, i] = lights[k, 1]
        st[7, i] = traps[k, 0]
        st[8, i] = traps[k, 1]
        if delay_off >= 0:
            whole[i], frac[i] = _delay_parts(w[delay_off, i])
    for i in range(B):
        path[0, 0, i] = st[0, i]
        path[0, 1, i] = st[1, i]
        path[0, 2, i] = st[2, i]
    inp = buf[0]
    for t in range(steps):
        for i in range(B):  # sensors (:func:`_sense`)
            sh, ch = sincos(st[2, i])
            st[3, i] = ch
            st[4, i] = sh
            x = st[0, i]
            y = st[1, i]
            lux = ch * ca - sh * sa
            luy = sh * ca + ch * sa
            rux = ch * ca + sh * sa
            ruy = sh * ca - ch * sa
            inp[0, i] = _sensor(x, y, lux, luy, st[5, i], st[6, i], radius, lref)
            inp[1, i] = _sensor(x, y, rux, ruy, st[5, i], st[6, i], radius, lref)
            if n_trap > 0:
                inp[2, i] = _sensor(x, y, lux, luy, st[7, i], st[8, i], radius, tref)
                inp[3, i] = _sensor(x, y, rux, ruy, st[7, i], st[8, i], radius, tref)
        if delay_off >= 0:  # the delayed network reads the readings of whole[i] + frac[i] steps before
            slot = t % DELAY_SLOTS
            for q in range(n_sens):
                for i in range(B):
                    hist[slot, q, i] = inp[q, i]
            for i in range(B):
                ja = max(t - whole[i], 0)
                sa_ = ja % DELAY_SLOTS
                sb_ = max(ja - 1, 0) % DELAY_SLOTS
                for q in range(n_sens):
                    inp[q, i] = (1.0 - frac[i]) * hist[sa_, q, i] + frac[i] * hist[sb_, q, i]
        off = 0
        cur = 0
        for l in range(n_layers - 1):  # the network (robotom.controller.forward), neuron by neuron
            n_in = layers[l]
            n_out = layers[l + 1]
            boff = off + n_in * n_out
            a = buf[cur]
            z = buf[1 - cur]
            for j in range(n_out):  # innermost loops over lanes: those are vectorised
                row = off + j * n_in
                for i in range(B):
                    z[j, i] = w[boff + j, i]
                for q in range(n_in):
                    for i in range(B):
                        z[j, i] += w[row + q, i] * a[q, i]
                _transfer(z, j, B, clip_out and l == n_layers - 2)
            off = boff + n_out
            cur = 1 - cur
        o = buf[cur]
        if lag_off >= 0:
            for i in range(B):
                a0 = _fold(w[lag_off, i])
                a1 = _fold(w[lag_off + 1, i])
                m[0, i] = a0 * m[0, i] + (1.0 - a0) * o[0, i]
                m[1, i] = a1 * m[1, i] + (1.0 - a1) * o[1, i]
            o = m
        # one loop per body code, so that the body's branch is not inside the lanes' loop
        if body == CAR_BODY:
            _advance_lanes(CAR_BODY, st, o, dt, vmax, third)
        elif body == EPUCK_BODY:
            _advance_lanes(EPUCK_BODY, st, o, dt, vmax, third)
        else:  # an unknown body: NaN
            _advance_lanes(body, st, o, dt, vmax, third)
        for c in range(3):
            for i in range(B):
                path[t + 1, c, i] = st[c, i]
    for i in range(n):
        p, k = _pair(lo + i, n_k)
        for t in range(steps + 1):
            out[p, k, t, 0] = path[t, 0, i]
            out[p, k, t, 1] = path[t, 1, i]
            out[p, k, t, 2] = path[t, 2, i]


@njit(cache=True, error_model="numpy")
def distance_kernel(model, actor, metric, out):
    """Trajectory distance of every model (P, K, T+1, 3) to the actor (K, T+1, 3).

    ``metric`` 0 ("delta", Figure 3): sum over scenes and steps of
    |dx_model - dx_actor| + |dy_model - dy_actor|; 1 ("position"): sum of the
    Euclidean distances between positions at equal times; 2 ("blend"): the
    sum of both. ``out`` is (P,). A frame where the actor's x is NaN was not
    reported (:mod:`robotom.observation`) and is skipped; displacements are
    then taken between consecutive reported frames. (A NaN in a model is
    not skipped: it makes its distance NaN.)
    """
    n_p, n_k, n_t = model.shape[0], model.shape[1], model.shape[2]
    for p in range(n_p):
        s = 0.0
        for k in range(n_k):
            prev = 0
            for t in range(1, n_t):
                if actor[k, t, 0] != actor[k, t, 0]:  # not reported
                    continue
                if metric != 1:
                    dxm = model[p, k, t, 0] - model[p, k, prev, 0]
                    dym = model[p, k, t, 1] - model[p, k, prev, 1]
                    dxa = actor[k, t, 0] - actor[k, prev, 0]
                    dya = actor[k, t, 1] - actor[k, prev, 1]
                    s += abs(dxm - dxa) + abs(dym - dya)
                if metric != 0:
                    ex = model[p, k, t, 0] - actor[k, t, 0]
                    ey = model[p, k, t, 1] - actor[k, t, 1]
                    s += math.sqrt(ex * ex + ey * ey)
                prev = t
        out[p] = s


@njit(cache=True, parallel=True, error_model="numpy")
def onestep_kernel(params, layers, poses, lights, traps, body, body_p, sensor_p, n_trap, heading_scale, out, lag_off=-1,
                   delay_off=-1, clip_out=0):
    """One-step (teacher-forced) residuals of every controller on observed poses.

    A lagged network (``lag_off`` >= 0) carries its motor state along the
    observed poses: the state is its own lagged commands, sensed from the
    observed poses before. A delayed network (``delay_off`` >= 0) reads the
    readings at the observed poses its delay before (:func:`delayed_sensed`).

    For controller p, scene k and step t the model is put at the actor's
    observed pose ``poses[k, t]``, senses, acts and takes one step; ``out[p,
    k, t]`` is the predicted minus the observed next pose: ``(dx, dy,
    heading_scale * dheading)`` with the heading difference wrapped to
    [-pi, pi). poses (K, T + 1, 3); body a code of :data:`BODIES`; out
    (P, K, T, 3), written in place. The step is :func:`_body_step`, as in
    :func:`rollout_kernel`.
    """
    n_pairs = params.shape[0] * poses.shape[0]
    sensed = observed_inputs(layers, poses, lights, traps, sensor_p, n_trap)  # once for all P models
    scratch = np.empty((n_pairs, 2, _width(layers), poses.shape[1] - 1))
    for idx in prange(n_pairs):
        _onestep_pair(np.int64(idx), params, layers, poses, sensed, scratch, body, body_p, heading_scale, out, lag_off,
                      delay_off, clip_out)


@njit(cache=True, error_model="numpy")
def delayed_sensed(sensed_k, n_in, whole, frac):
    """A delayed network's inputs ``(n_in, T)`` from one scene's readings at the observed
    poses (``sensed_k``, :func:`observed_inputs`), ``whole + frac`` steps late; and their
    derivatives with respect to the delay, ``s[t - i - 1] - s[t - i]``."""
    n_t = sensed_k.shape[1]
    din = np.empty((n_in, n_t))
    slope = np.empty((n_in, n_t))
    for t in range(n_t):
        ja = max(t - whole, 0)
        jb = max(ja - 1, 0)
        for q in range(n_in):
            din[q, t] = (1.0 - frac) * sensed_k[q, ja] + frac * sensed_k[q, jb]
            slope[q, t] = sensed_k[q, jb] - sensed_k[q, ja]
    return din, slope


@njit(cache=True, error_model="numpy")
def _onestep_pair(idx, params, layers, poses, sensed, scratch, body, body_p, heading_scale, out, lag_off, delay_off,
                  clip_out):
    """Pair ``idx`` (model ``idx // K``, scene ``idx % K``) of :func:`onestep_kernel`."""
    n_k = poses.shape[0]
    n_t = poses.shape[1] - 1
    n_in = layers[0]
    n_layers = layers.shape[0]
    dt, vmax, third = body_p[0], body_p[1], body_p[2]
    p, k = _pair(idx, n_k)
    w = params[p]
    inputs = sensed[k]
    if delay_off >= 0:
        whole, frac = _delay_parts(w[delay_off])
        inputs = delayed_sensed(sensed[k], n_in, whole, frac)[0]
    # the network on every step at once (the steps are the SIMD lanes)
    off = 0
    cur = 0
    for l in range(n_layers - 1):
        n_a = layers[l]
        n_out = layers[l + 1]
        boff = off + n_a * n_out
        a = inputs if l == 0 else scratch[idx, cur]
        z = scratch[idx, 1 - cur] if l > 0 else scratch[idx, 0]
        for j in range(n_out):
            row = off + j * n_a
            b = w[boff + j]
            for t in range(n_t):
                z[j, t] = b
            for q in range(n_a):
                wq = w[row + q]
                for t in range(n_t):
                    z[j, t] += wq * a[q, t]
            _transfer(z, j, n_t, clip_out and l == n_layers - 2)
        off = boff + n_out
        cur = 0 if l == 0 else 1 - cur
    o = scratch[idx, cur]
    if lag_off >= 0:  # the motor state, carried along the observed poses (m <- a m + (1 - a) o)
        a0 = _fold(w[lag_off])
        a1 = _fold(w[lag_off + 1])
        m0 = 0.0
        m1 = 0.0
        for t in range(n_t):
            m0 = a0 * m0 + (1.0 - a0) * o[0, t]
            m1 = a1 * m1 + (1.0 - a1) * o[1, t]
            o[0, t] = m0
            o[1, t] = m1
    for t in range(n_t):
        v, turn = _body_step(body, dt, vmax, third, o[0, t], o[1, t])
        _residual(out, p, k, t, poses, v, turn, dt, sensed[k, n_in, t], sensed[k, n_in + 1, t], heading_scale)


from . import kernelcache as _kernelcache  # noqa: E402 - after the kernels it applies to

_kernelcache.install(globals())  # cached kernels load without Numba's registry refresh
