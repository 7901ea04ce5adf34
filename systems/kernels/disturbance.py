"""Algorithm 1's random disturbance, compiled (drawn inside the laws' update): the draw `vp_apf` has always made,
`np.random.default_rng((seed, step, arm)).normal(size=3)`, written out so that the update draws it
inside numba instead of building a NumPy generator (21 µs hot, per stalled arm and update).

The draw is NumPy's, bit for bit (tests/test_kernels_random.py compares them): SeedSequence's
entropy mixing of (seed, step, arm) into PCG64's 128-bit state and increment, PCG64's step and
XSL-RR output, and NumPy's ziggurat for the standard normal, with the ziggurat tables numba ships
for its own NumPy-compatible generators (`numba.np.random._constants`, numba's one module this
project reads that numba does not document: imported here alone, and the bit-for-bit test fails
loudly if numba changes it). All arithmetic is on
uint64 words that never overflow (32-bit products, 64-bit sums through `_add64`), so that
`NUMBA_DISABLE_JIT=1` runs it as plain Python with NumPy's scalars and gets the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
from numba.np.random._constants import fi_double, ki_double, wi_double, ziggurat_nor_inv_r, ziggurat_nor_r

from systems.kernels import jit
from systems.kernels.layout import MODE_DISTURBED, TEL_MODE

_U = np.uint64
_M32, _M64 = _U(0xFFFFFFFF), _U(0xFFFFFFFFFFFFFFFF)
_S1, _S8, _S11, _S16, _S32, _S58, _S63, _S64 = (_U(s) for s in (1, 8, 11, 16, 32, 58, 63, 64))
# SeedSequence's hash constants (numpy/random/bit_generator.pyx)
_INIT_A, _MULT_A, _INIT_B, _MULT_B = _U(0x43b0d7e5), _U(0x931e8875), _U(0x8b51f9dd), _U(0x58f38ded)
_MIX_L, _MIX_R = _U(0xca01f9dd), _U(0x4973f715)
_POOL = 4
# PCG64's multiplier (numpy/random/src/pcg64/pcg64.h), high and low words
_PCG_HI, _PCG_LO = _U(0x2360ED051FC65DA4), _U(0x4385DF649FCCF645)


# -- word arithmetic ---------------------------------------------------------------------------------
@jit
def _mul32(a, b):
    """(a b) mod 2**32 of two 32-bit words (their product fits 64 bits)."""
    return (a * b) & _M32


@jit
def _add64(a, b):
    """(a + b) mod 2**64."""
    return a - (_M64 - b) - _S1 if a > _M64 - b else a + b


@jit
def _mul64(a, b):
    """The 128-bit product of two 64-bit words, as (high, low)."""
    a0, a1, b0, b1 = a & _M32, a >> _S32, b & _M32, b >> _S32
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> _S32) + (p01 & _M32) + (p10 & _M32)
    return p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32), ((mid & _M32) << _S32) | (p00 & _M32)


# -- SeedSequence --------------------------------------------------------------------------------------
@jit
def _hashmix(value, h):
    value ^= h[0]
    h[0] = _mul32(h[0], _MULT_A)
    value = _mul32(value, h[0])
    return value ^ (value >> _S16)


@jit
def _mix(x, y):
    r = (_mul32(_MIX_L, x) + _M32 + _S1 - _mul32(_MIX_R, y)) & _M32
    return r ^ (r >> _S16)


@jit
def _words_into(n, out, i):
    """n ≥ 0 as little-endian 32-bit words (one word for 0) from out[i]; returns the next index."""
    out[i] = _U(n & 0xFFFFFFFF)
    i += 1
    n >>= 32
    while n > 0:
        out[i] = _U(n & 0xFFFFFFFF)
        i += 1
        n >>= 32
    return i


@jit
def _seed_sequence_words(seed, step, arm):
    """`SeedSequence((seed, step, arm)).generate_state(4, np.uint64)` as eight 32-bit words."""
    entropy = np.zeros(6, np.uint64)
    n = _words_into(arm, entropy, _words_into(step, entropy, _words_into(seed, entropy, 0)))
    pool = np.zeros(_POOL, np.uint64)
    h = np.array([_INIT_A])
    for i in range(_POOL):
        pool[i] = _hashmix(entropy[i] if i < n else _U(0), h)
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                pool[dst] = _mix(pool[dst], _hashmix(pool[src], h))
    for src in range(_POOL, n):
        for dst in range(_POOL):
            pool[dst] = _mix(pool[dst], _hashmix(entropy[src], h))
    words = np.zeros(8, np.uint64)
    hc = _INIT_B
    for i in range(8):
        v = pool[i % _POOL] ^ hc
        hc = _mul32(hc, _MULT_B)
        v = _mul32(v, hc)
        words[i] = v ^ (v >> _S16)
    return words


# -- PCG64 -----------------------------------------------------------------------------------------------
@jit
def _pcg_step(st):
    """state ← state × multiplier + increment (mod 2**128); st = (state hi, lo, increment hi, lo)."""
    hi, lo = _mul64(st[1], _PCG_LO)
    hi = _add64(_add64(hi, _mul64(st[0], _PCG_LO)[1]), _mul64(st[1], _PCG_HI)[1])
    new_lo = _add64(lo, st[3])
    st[0] = _add64(_add64(hi, st[2]), _S1 if new_lo < lo else _U(0))
    st[1] = new_lo


@jit
def pcg64(seed, step, arm):
    """`np.random.PCG64(SeedSequence((seed, step, arm)))`'s state (pcg_setseq_128_srandom_r)."""
    w = _seed_sequence_words(seed, step, arm)
    seed_hi, seed_lo = w[0] | (w[1] << _S32), w[2] | (w[3] << _S32)
    inc_hi, inc_lo = w[4] | (w[5] << _S32), w[6] | (w[7] << _S32)
    st = np.zeros(4, np.uint64)
    st[2] = (inc_hi << _S1) | (inc_lo >> _S63)
    st[3] = (inc_lo << _S1) | _S1
    _pcg_step(st)
    lo = _add64(st[1], seed_lo)
    st[0] = _add64(_add64(st[0], seed_hi), _S1 if lo < st[1] else _U(0))
    st[1] = lo
    _pcg_step(st)
    return st


@jit
def _next_uint64(st):
    _pcg_step(st)
    x, rot = st[0] ^ st[1], st[0] >> _S58
    return (x >> rot) | (x << ((_S64 - rot) & _S63))


@jit
def _next_double(st):
    return float(_next_uint64(st) >> _S11) * (1.0 / 9007199254740992.0)


@jit
def standard_normal(st):
    """NumPy's `random_standard_normal` (the ziggurat, numpy/random/src/distributions)."""
    while True:
        r = _next_uint64(st)
        idx = int(r & _U(0xFF))
        r >>= _S8
        rabs = (r >> _S1) & _U(0x000FFFFFFFFFFFFF)
        x = float(rabs) * wi_double[idx]
        if r & _S1:
            x = -x
        if rabs < ki_double[idx]:
            return x
        if idx == 0:  # the tail
            while True:
                xx = -ziggurat_nor_inv_r * math.log1p(-_next_double(st))
                yy = -math.log1p(-_next_double(st))
                if yy + yy > xx * xx:
                    return -(ziggurat_nor_r + xx) if (rabs >> _S8) & _S1 else ziggurat_nor_r + xx
        elif (fi_double[idx - 1] - fi_double[idx]) * _next_double(st) + fi_double[idx] < math.exp(-0.5 * x * x):
            return x


@jit
def seeded_normal3(seed, step, arm):
    """`np.random.default_rng((seed, step, arm)).normal(size=3)`."""
    st = pcg64(seed, step, arm)
    w = np.empty(3)
    for i in range(3):
        w[i] = standard_normal(st)
    return w


# -- Algorithm 1 -------------------------------------------------------------------------------------------
@jit
def disturbance(seed, step, stalled, joints, nv, speed):
    """Algorithm 1, step 6: joint speeds u (nv,) of size `speed` in a random direction on the joints
    joints[k] (joints 1–3 of arm k) of each stalled arm k (bit k of `stalled`), the direction drawn
    from (seed, step, k)."""
    u = np.zeros(nv)
    for k in range(2):
        if stalled >> k & 1:
            w = seeded_normal3(seed, step, k)
            norm = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
            for i in range(3):
                u[joints[k, i]] = speed * w[i] / norm
    return u


@jit
def disturb(qd, tel, stalled, seed, step, joints, speed):
    """Algorithm 1, step 6, on the law's command: q̇ += `disturbance(...)` for the stalled arms
    (bit k: arm k), whose mode becomes `disturbed` in the telemetry."""
    u = disturbance(seed, step, stalled, joints, len(qd), speed)
    for j in range(len(qd)):
        qd[j] += u[j]
    mark_disturbed(tel, stalled)


@jit
def mark_disturbed(tel, stalled):
    """The stalled arms' (bit k: arm k) mode is `disturbed`."""
    for k in range(2):
        if stalled >> k & 1:
            tel[TEL_MODE + k] = MODE_DISTURBED
