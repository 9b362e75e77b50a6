"""Numba kernels of the calibration's likelihood (:mod:`model.uq.calibrate`).

The MCMC evaluates the likelihood hundreds of thousands of times in batches of 6-24 points,
where numpy's per-call overhead (the prefix tree's levels, a 3-operand einsum, batched
Cholesky factors of 5 x 5 matrices) costs more than the arithmetic. These kernels do the same
arithmetic in one pass per point. They take arrays and scalars only and write into ``out``.
The polynomial tables and the prefix products are the same floating-point operations in the
same order as the numpy forms (equal to the last bit); the Gaussian's sums run in an order of
the compiler's (:data:`SUMS`; equal to rounding).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def orthonormal_tables(s, a, sb, out):
    """Three-term recurrence of orthonormal polynomials at mapped inputs ``s`` (k, d):
    ``out[:, n, i] = p_n(s_i)``, ``p_{n+1} = ((s - a_n) p_n - sb_n p_{n-1}) / sb_{n+1}``;
    ``a`` (degree + 1, d), ``sb`` (degree + 2, d), ``out`` (k, degree + 1, d)."""
    k, d = s.shape
    deg = out.shape[1] - 1
    for p in range(k):
        for i in range(d):
            out[p, 0, i] = 1.0
            if deg >= 1:
                out[p, 1, i] = (s[p, i] - a[0, i]) / sb[1, i]
            for n in range(1, deg):
                out[p, n + 1, i] = ((s[p, i] - a[n, i]) * out[p, n, i]
                                    - sb[n, i] * out[p, n - 1, i]) / sb[n + 1, i]


@njit(cache=True)
def prefix_products(table, parents, cols, starts, out):
    """The leaves of a tree of prefix products, per point: level ``l`` holds
    ``q_l[j] = q_{l-1}[parents[j]] * table[cols[j]]`` for ``j`` in ``starts[l]:starts[l+1]``
    (indices within the level; ``q_{-1} = [1]``); ``out`` (k, leaves of the last level)."""
    k = table.shape[0]
    nlev = starts.shape[0] - 1
    width = 1
    for lev in range(nlev):
        width = max(width, starts[lev + 1] - starts[lev])
    prev = np.empty(width)
    cur = np.empty(width)
    for p in range(k):
        prev[0] = 1.0
        for lev in range(nlev):
            a = starts[lev]
            for j in range(starts[lev + 1] - a):
                cur[j] = prev[parents[a + j]] * table[p, cols[a + j]]
            prev, cur = cur, prev
        for j in range(out.shape[1]):
            out[p, j] = prev[j]


#: Points per block of :func:`prefix_products_t` (its two level buffers, widest level x
#: block, stay in the core's cache: 1451 x 16 doubles each for the shipped basis).
PREFIX_BLOCK = 16


@njit(cache=True)
def prefix_products_t(table_t, parents, cols, starts, out_t):
    """:func:`prefix_products` with points last: ``table_t`` (table columns, k), ``out_t``
    (leaves, k). Each product runs over a block of points at once instead of gathering
    point by point (twice as fast from a few tens of points on, slower for a few): the same
    products in the same order, so the same values, bit for bit."""
    k = table_t.shape[1]
    nlev = starts.shape[0] - 1
    width = 1
    for lev in range(nlev):
        width = max(width, starts[lev + 1] - starts[lev])
    prev = np.empty((width, PREFIX_BLOCK))
    cur = np.empty((width, PREFIX_BLOCK))
    for p0 in range(0, k, PREFIX_BLOCK):
        b = min(PREFIX_BLOCK, k - p0)
        for i in range(b):
            prev[0, i] = 1.0
        for lev in range(nlev):
            a = starts[lev]
            for j in range(starts[lev + 1] - a):
                pj = parents[a + j]
                cj = cols[a + j]
                for i in range(b):
                    cur[j, i] = prev[pj, i] * table_t[cj, p0 + i]
            prev, cur = cur, prev
        for j in range(out_t.shape[0]):
            for i in range(b):
                out_t[j, p0 + i] = prev[j, i]


#: Reassociation lets the Gaussian's sums over the data points vectorise (their order, and
#: so their last bits, are the compiler's); no NaN or inf assumptions.
SUMS = {"reassoc", "contract"}


@njit(cache=True, inline="always")
def _cholesky_solve(cap, y, m):
    """In place: ``cap`` (m, m, lower triangle filled) <- its lower Cholesky factor ``L``,
    ``y <- L^-1 y``. Returns ``(|L^-1 y|^2, log det cap)``."""
    logdet = 0.0
    for j in range(m):
        acc = cap[j, j]
        for q in range(j):
            acc -= cap[j, q] * cap[j, q]
        ljj = math.sqrt(acc)
        cap[j, j] = ljj
        logdet += 2.0 * math.log(ljj)
        for i in range(j + 1, m):
            acc = cap[i, j]
            for q in range(j):
                acc -= cap[i, q] * cap[j, q]
            cap[i, j] = acc / ljj
    yy = 0.0
    for j in range(m):
        acc = y[j]
        for q in range(j):
            acc -= cap[j, q] * y[q]
        y[j] = acc / cap[j, j]
        yy += y[j] * y[j]
    return yy, logdet


@njit(cache=True, fastmath=SUMS)
def gaussian_low_rank(r, e2, s2, f, out):
    """``out[p] += log N(r_p; 0, C_p)`` with ``C = s2 I + F^T F + diag(max(e2 - diag F^T F,
    0))`` per point: residuals ``r`` (k, n), the surrogate's error variance ``e2`` (k, n),
    the noise variance ``s2`` (k,), correlated factors ``f`` (k, m, n); by Woodbury in the m
    factors (a Cholesky factor of the m x m capacitance matrix)."""
    k, n = r.shape
    m = f.shape[1]
    di = np.empty(n)
    cap = np.empty((m, m))
    y = np.empty(m)
    log2pi = math.log(2.0 * math.pi)
    for p in range(k):
        quad = 0.0
        logdet = 0.0
        for t in range(n):
            ff = 0.0
            for j in range(m):
                ff += f[p, j, t] * f[p, j, t]
            dv = s2[p] + max(e2[p, t] - ff, 0.0)
            di[t] = 1.0 / dv
            quad += r[p, t] * r[p, t] * di[t]
            logdet += math.log(dv)
        for j in range(m):
            acc = 0.0
            for t in range(n):
                acc += f[p, j, t] * r[p, t] * di[t]
            y[j] = acc
            for i in range(j + 1):
                acc = 0.0
                for t in range(n):
                    acc += f[p, j, t] * f[p, i, t] * di[t]
                cap[j, i] = acc
            cap[j, j] += 1.0
        # the capacitance matrix's Cholesky factor, then the forward solve L z = F^T D^-1 r
        yy, ld = _cholesky_solve(cap, y, m)
        out[p] += -0.5 * (quad - yy + logdet + ld + n * log2pi)


@njit(cache=True, fastmath=SUMS)
def gaussian_low_rank_separable(r, e2, s2, scale, slope, modal, independent, out):
    """:func:`gaussian_low_rank` with factors ``f[p, j, t] = scale[p] slope[p, t]
    modal[j, t]`` (a waveform's correlated error), formed on the fly: ``scale`` (k,),
    ``slope`` (k, n), ``modal`` (m, n). With ``independent``, ``e2`` is the independent
    part of the error's variance itself (``C = s2 I + F^T F + diag(e2)``)."""
    k, n = r.shape
    m = modal.shape[0]
    g = np.empty((m, n))
    amp = np.empty(n)
    ff = np.empty(n)
    rw = np.empty(n)
    cap = np.empty((m, m))
    y = np.empty(m)
    log2pi = math.log(2.0 * math.pi)
    for p in range(k):
        for t in range(n):
            amp[t] = scale[p] * slope[p, t]
            ff[t] = 0.0
        for j in range(m):
            for t in range(n):
                v = amp[t] * modal[j, t]
                g[j, t] = v
                ff[t] += v * v
        quad = 0.0
        logdet = 0.0
        for t in range(n):
            dv = s2[p] + (e2[p, t] if independent else max(e2[p, t] - ff[t], 0.0))
            sq = 1.0 / math.sqrt(dv)
            amp[t] = sq  # reused: D^-1/2
            rw[t] = r[p, t] * sq
            quad += rw[t] * rw[t]
            logdet += math.log(dv)
        # g <- F D^-1/2: the capacitance matrix is g g^T + I, the projection g r_w
        for j in range(m):
            acc = 0.0
            for t in range(n):
                g[j, t] *= amp[t]
                acc += g[j, t] * rw[t]
            y[j] = acc
        for j in range(m):
            for i in range(j + 1):
                acc = 0.0
                for t in range(n):
                    acc += g[j, t] * g[i, t]
                cap[j, i] = acc
            cap[j, j] += 1.0
        # the capacitance matrix's Cholesky factor, then the forward solve L z = F^T D^-1 r
        yy, ld = _cholesky_solve(cap, y, m)
        out[p] += -0.5 * (quad - yy + logdet + ld + n * log2pi)


#: Consecutive variances multiplied before one logarithm in :func:`gaussian_weights`: a
#: product of 4 stays finite and normal for variances in [1e-75, 1e75] (the check in the
#: kernel takes the logarithms one by one outside that).
LOG_BLOCK = 4


@njit(cache=True, fastmath=SUMS, inline="always")
def _weights_at(obs, ex, p, t, sbp, is_log, sc, rest, s2p, wgt, z):
    """One datum of :func:`gaussian_weights`; returns ``(r^2 / dv, dv)``."""
    if is_log:
        a = sc * ex[p, t]
        r = obs[t] - (ex[p, t] - sbp)
    else:
        a = sc
        r = obs[t] - ex[p, t]
    a2 = a * a
    dv = s2p + a2 * rest[t]
    inv = 1.0 / dv
    wgt[p, t] = a2 * inv
    z[p, t] = a * r * inv
    return r * r * inv, dv


@njit(cache=True, fastmath=SUMS)
def gaussian_weights(obs, ex, sb, is_log, scale, rest, s2, wgt, z, quad, logdet):
    """The per-datum part of :func:`gaussian_low_rank_separable` (with ``independent``) for
    a waveform predicted in the transformed space, for capacitance matrices made by a matrix
    product over all points at once. The prediction is ``y = ex - sb[p]`` with the slope
    ``ex`` where ``is_log`` (``ex = exp(t)``, ``sb = shift - base``), else ``y = ex`` with
    slope 1. With ``a = scale[p] slope``, the residual ``r = obs - y`` and the variance
    ``dv = s2[p] + a^2 rest[t]``, writes ``wgt = a^2 / dv`` and ``z = a r / dv`` (k, n),
    ``quad[p] = sum r^2 / dv`` and ``logdet[p] = sum log dv``."""
    k, n = ex.shape
    nb = n - n % LOG_BLOCK
    for p in range(k):
        q = 0.0
        ld = 0.0
        sbp, sc, s2p = sb[p], scale[p], s2[p]
        for t0 in range(0, nb, LOG_BLOCK):
            prod = 1.0
            for t in range(t0, t0 + LOG_BLOCK):
                qt, dv = _weights_at(obs, ex, p, t, sbp, is_log, sc, rest, s2p, wgt, z)
                q += qt
                prod *= dv
            if 1e-300 < prod < 1e300:
                ld += math.log(prod)
            else:  # over- or underflow of the block's product: one by one
                for t in range(t0, t0 + LOG_BLOCK):
                    a = sc * (ex[p, t] if is_log else 1.0)
                    ld += math.log(s2p + a * a * rest[t])
        for t in range(nb, n):
            qt, dv = _weights_at(obs, ex, p, t, sbp, is_log, sc, rest, s2p, wgt, z)
            q += qt
            ld += math.log(dv)
        quad[p] = q
        logdet[p] = ld


@njit(cache=True)
def gaussian_capacitance(gram, y, m, quad, logdet, n, out):
    """The rest of :func:`gaussian_low_rank_separable`: ``gram`` (k, m (m + 1) / 2) holds
    the capacitance matrices' lower triangles less the identity, row by row, ``y`` (k, m)
    the projections ``F D^-1 r``; ``out[p] += log N``."""
    k = gram.shape[0]
    cap = np.empty((m, m))
    v = np.empty(m)
    log2pi = math.log(2.0 * math.pi)
    for p in range(k):
        c = 0
        for j in range(m):
            for i in range(j + 1):
                cap[j, i] = gram[p, c]
                c += 1
            cap[j, j] += 1.0
            v[j] = y[p, j]
        yy, ld = _cholesky_solve(cap, v, m)
        out[p] += -0.5 * (quad[p] - yy + logdet[p] + ld + n * log2pi)


def modal_pairs(modal):
    """(n, m (m + 1) / 2): the products ``modal[j, t] modal[i, t]`` for ``i <= j``, row by
    row (the layout :func:`gaussian_capacitance` reads)."""
    m = modal.shape[0]
    rows, cols = np.tril_indices(m)
    return np.ascontiguousarray((modal[rows] * modal[cols]).T)


#: exp by range reduction to ``r = x - k ln 2``, ``|r| <= ln 2 / 2``, and a Taylor polynomial
#: of degree 13 there (truncation below 5e-18 relative), scaled by ``2^k`` built in the
#: exponent bits: plain arithmetic that the compiler vectorises, where numba's and this
#: numpy's exp call the scalar libm function (5 ns per value on a core without AVX-512).
_LOG2E = 1.4426950408889634
_LN2_HI = 0.693145751953125  # ln 2 in 16 bits: k * _LN2_HI is exact for |k| < 2^37
_LN2_LO = 1.4286068203094173e-06  # ln 2 - _LN2_HI
_ROUND = 6755399441055744.0  # 1.5 * 2^52: x + _ROUND rounds x to an integer in its low bits
_ROUND_BITS = int(np.array(_ROUND).view(np.int64))
_TAYLOR = tuple(1.0 / math.factorial(i) for i in range(14))
#: Arguments beyond this take numpy's exp (2^k must stay a normal number).
FAST_EXP_LIMIT = 700.0


@njit(cache=True, fastmath={"contract"})
def _exp_parts(x, poly, kbits):
    """exp(x) = poly * 2^k per element: ``poly`` the polynomial at the reduced argument,
    ``kbits`` the float ``k + _ROUND`` (its bits carry the integer k)."""
    c = _TAYLOR
    for i in range(x.shape[0]):
        kf = x[i] * _LOG2E + _ROUND
        k = kf - _ROUND
        r = (x[i] - k * _LN2_HI) - k * _LN2_LO
        q = c[13]
        for j in range(12, -1, -1):  # Horner; a fixed trip count, unrolled
            q = q * r + c[j]
        poly[i] = q
        kbits[i] = kf


@njit(cache=True)
def _pow2_bits(kbits, offset):
    """In place: the int64 view of ``k + _ROUND`` -> the bits of the double 2^k."""
    for i in range(kbits.shape[0]):
        kbits[i] = (kbits[i] - offset + 1023) << 52


def fast_exp(x):
    """exp of a float64 array, to about 1 ulp (tested against numpy's), several times
    faster than ``np.exp`` where that is scalar; arguments beyond +-FAST_EXP_LIMIT (or not
    finite) take ``np.exp``."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    flat = x.reshape(-1)
    if flat.size == 0 or not (np.max(np.abs(flat)) < FAST_EXP_LIMIT):
        return np.exp(x)
    poly = np.empty_like(flat)
    kbits = np.empty_like(flat)
    _exp_parts(flat, poly, kbits)
    ints = kbits.view(np.int64)
    _pow2_bits(ints, _ROUND_BITS)
    poly *= kbits  # the buffer now holds 2^k
    return poly.reshape(x.shape)


def gaussian_low_rank_transformed(obs, t, sb, is_log, scale, rest, s2, modal, pairs, out):
    """``out[p] += log N(obs; y_p, C_p)`` as :func:`gaussian_low_rank_separable` with its
    independent part, for a waveform predicted in the transformed space: ``t`` (k, n) the
    prediction there at the data's times, ``y = exp(t) - sb[p]`` with slope ``exp(t)``
    where ``is_log``, else ``y = t``; the error ``C = s2 I + F^T F + diag(a^2 rest)`` with
    ``F[p, j, t] = a modal[j, t]``, ``a = scale[p] slope``. The capacitance matrices and
    projections of all k points are two matrix products (BLAS) instead of per-point loops;
    ``pairs`` is :func:`modal_pairs` of ``modal`` (m, n)."""
    k, n = t.shape
    ex = fast_exp(t) if is_log else np.ascontiguousarray(t)
    wgt = np.empty((k, n))
    z = np.empty((k, n))
    quad = np.empty(k)
    logdet = np.empty(k)
    gaussian_weights(obs, ex, sb, is_log, scale, rest, s2, wgt, z, quad, logdet)
    gaussian_capacitance(wgt @ pairs, z @ modal.T, modal.shape[0], quad, logdet, n, out)
