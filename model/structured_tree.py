"""Structured-tree admittance of the joined arterial and venous beds (numerics §4).

Each terminal artery of the 1D network feeds an asymmetric binary tree of short elastic
tubes. A node ``(n, m)`` has radius ``alpha^n beta^m r_root`` and holds one arterial and
one venous segment of that radius (the venous tree mirrors the arterial one, Q20). A node
whose radius is below ``r_min`` is terminal: its arterial segment joins its venous segment
directly. Otherwise the arterial segment feeds the two child nodes ``(n + 1, m)`` and
``(n, m + 1)`` in parallel, and their venous outlets join the node's venous segment.

The result is a two-port admittance ``[Q1; Q2] = Y [P1; P2]`` per harmonic, with port 1 the
arterial root and port 2 the venous root, both flows counted positive *into* the tree.

Public functions
----------------
viscosity           radius-dependent apparent viscosity (Pries in-vivo law, numerics §4.3)
womersley_factor    ``sqrt(1 - 2 J1(z)/(z J0(z)))`` or its blended approximation (4.5)
segment_admittance  two-port admittance of one elastic tube (4.6)
tree_nodes          the distinct ``(n, m)`` nodes of a tree, in topological order
tree_frequencies    angular frequencies at which a tree is evaluated (Q1)
grand_admittance    ``Y(omega)`` of a whole tree, physical units
node_admittances    ``Y(omega)`` of every node and its segments (for the distal march)
pathways_and_grand_admittance  both, at two stiffnesses, in one pass
impulse_response    the four nondimensional impulse responses the 1D solver convolves with

Notes
-----
Numerics and speed. A tree of ~200 nodes is evaluated at 4097 harmonics in ~10 ms. The
kernel runs over blocks of 64 harmonics and, inside a block, generation by generation
(children first: unpruned, two generations' node buffers serve in turn), the Womersley
factors of a generation region by region, then node by node with the harmonics innermost,
so that LLVM vectorises the loops: the hot code is branch-free, calls no library function
but sqrt (sin/cos and exp are short polynomials after range reduction, accurate to ~1
ulp), uses no complex division, and indexes so that numba adds no wraparound tests. The
segment admittance is formed from ``E = exp(2 i kappa)`` on the half plane where ``|E| <= 1``,
which cannot overflow for large ``|Im kappa|`` and does not cancel for small ``kappa``;
``det Y_seg = g^2`` exactly. Nodes whose reflections reach the root damped by more than
``exp(-TREE_PRUNE_EXPONENT)`` are skipped for the root's admittance (numerics §4.6: a
rounding-level change; 0-75 % of the work, mean 26 %, at random prior points in the
corrected preset).
The exact Womersley factor (``womersley='bessel'``) comes
from Chebyshev pieces fitted, once per process, to its power series (w < 22) and Hankel
expansion (w >= 22); both and the pieces agree with scipy's Bessel functions to ~2e-14.

References
----------
.. [1] M. S. Olufsen, "Structured tree outflow condition for blood flow in larger systemic
   arteries", Am. J. Physiol. 276 (1999) H257-H268. doi:10.1152/ajpheart.1999.276.1.H257
.. [2] M. J. Colebank, N. C. Chesler, "Efficient uncertainty quantification in a multiscale
   model of pulmonary arterial and venous hemodynamics", Biomech. Model. Mechanobiol.
   (2024). doi:10.1007/s10237-024-01875-x
.. [3] A. R. Pries, T. W. Secomb, T. Gessner, M. B. Sperandio, J. F. Gross, P. Gaehtgens,
   "Resistance to blood flow in microvessels in vivo", Circ. Res. 75 (1994) 904-915.
   doi:10.1161/01.RES.75.5.904
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from .params import MAX_TREE_GENERATIONS, ModelParameters, ParameterError, check_physical
from .settings import Settings, resolve
from .units import PERIOD_S, SAMPLES_PER_PERIOD, SCALES, Blood, Scales
from .workspace import Workspace

#: Largest number of distinct (n, m) nodes a tree may have before it is refused. Within the
#: prior a tree has 10^2 - 10^3 nodes; 10^6 nodes would take minutes per evaluation.
MAX_TREE_NODES: int = 1_000_000

#: Largest nodes x harmonics stored by :func:`node_admittances` (7 complex values each).
MAX_STORED_VALUES: int = 20_000_000

#: Diameter offset of the Pries law (below it the law diverges). [um]
PRIES_DIAMETER_OFFSET_UM: float = 1.1

#: Womersley number above which the exact factor uses Hankel's large-argument expansion of
#: J1/J0 instead of the power series; both are accurate to ~1e-14 there (see the tests).
BESSEL_SWITCH_W: float = 22.0

_METHOD_CODES = {"approx": 0, "bessel": 1}

#: Blood properties used when none are given (rho = 1.055 g/cm^3, mu = 0.032 g/(cm s)).
DEFAULT_BLOOD = Blood()


# --------------------------------------------------------------------------------------
# Viscosity (numerics §4.3)
# --------------------------------------------------------------------------------------


def _pries_constants(precision: str) -> tuple[float, float, float, float, float]:
    """(3.2, 2.44, 0.06, 0.645, 1.1), optionally rounded to float32 (the reference's)."""
    values = (3.2, 2.44, 0.06, 0.645, PRIES_DIAMETER_OFFSET_UM)
    if precision == "float32":
        return tuple(float(np.float32(v)) for v in values)  # type: ignore[return-value]
    if precision == "float64":
        return values
    raise ValueError(f"viscosity_constants = {precision!r} must be 'float32' or 'float64'")


def viscosity(
    radius: ArrayLike,
    *,
    exp_coeff: float = 0.085,
    constants: str = "float64",
    mu0: float = DEFAULT_BLOOD.mu,
) -> NDArray[np.float64]:
    """Apparent blood viscosity in a vessel of the given radius (Pries in-vivo law).

    Parameters
    ----------
    radius : array_like
        Vessel radius. [cm]
    exp_coeff : float
        Coefficient of the first exponential: 0.085 (Pries) or 0.17 (reference, Q7). [1/um]
    constants : {'float64', 'float32'}
        Precision of the constants 3.2, 2.44, 0.06, 0.645 and 1.1; the reference stores
        them in single precision (numerics §4.3).
    mu0 : float
        Viscosity of large vessels. [g/(cm s)]

    Returns
    -------
    ndarray
        Viscosity, same shape as ``radius``. [g/(cm s)]

    Raises
    ------
    ValueError
        If a diameter is not above the 1.1 um offset of the law.

    Notes
    -----
    With the diameter :math:`D = 2 r \\cdot 10^4` in um,

    .. math::

        \\eta^* = 6 e^{-c D} + 3.2 - 2.44 e^{-0.06 D^{0.645}}, \\quad
        \\chi = \\left(\\frac{D}{D - 1.1}\\right)^2, \\quad
        \\mu = \\frac{\\mu_0}{3.2} \\left(1 + (\\eta^* - 1)\\chi\\right)\\chi

    (hematocrit 0.45, so the hematocrit factor is 1; normalised so that large vessels have
    :math:`\\mu_0`).

    Examples
    --------
    >>> round(float(viscosity(0.005, exp_coeff=0.17, constants="float32")), 7)
    0.0253026
    """
    c32, c244, c006, c0645, c11 = _pries_constants(constants)
    r = np.asarray(radius, dtype=float)
    flat = np.ascontiguousarray(r).reshape(-1)
    out = np.empty_like(flat)
    if not _viscosity_kernel(flat, float(exp_coeff), c32, c244, c006, c0645, c11,
                             float(mu0), out):
        raise ValueError(
            f"the viscosity law needs diameters above {PRIES_DIAMETER_OFFSET_UM} um "
            f"(radius above {PRIES_DIAMETER_OFFSET_UM / 2e4:g} cm)")
    return out[0] if r.ndim == 0 else out.reshape(r.shape)


@njit(cache=True, error_model="numpy", nogil=True)
def _viscosity_kernel(r, exp_coeff, c32, c244, c006, c0645, c11, mu0, out):
    # viscosity()'s law radius by radius, its operations in its order, with the C
    # library's exp and pow (one pass instead of a dozen temporaries; the same bits as the
    # array expressions it replaced where NumPy's exp is the C library's, not on hosts where
    # it is AVX-512 SIMD code: there they differ in the last bit at 0.5-1 % of the radii).
    # False, with ``out`` incomplete, for a diameter not above the offset c11 (or NaN).
    for i in range(r.size):
        d = 2.0 * r[i] * 1.0e4
        if not d > c11:
            return False
        eta = 6.0 * np.exp(-exp_coeff * d) + c32 - c244 * np.exp(-c006 * d**c0645)
        chi = (d / (d - c11)) ** 2
        out[i] = mu0 * (1.0 + (eta - 1.0) * chi) * chi / c32
    return True


def settings_viscosity(radius: ArrayLike, settings: Settings, blood: Blood = DEFAULT_BLOOD):
    """:func:`viscosity` with the law chosen by ``settings`` (Q7 and the precision quirk).

    Parameters
    ----------
    radius : array_like
        Vessel radius. [cm]
    settings : Settings
    blood : Blood

    Returns
    -------
    ndarray
        Viscosity. [g/(cm s)]
    """
    return viscosity(radius, exp_coeff=settings.viscosity_exp_coeff,
                     constants=settings.viscosity_constants, mu0=blood.mu)


#: Floating-point freedoms of the hot tree loops: fused multiply-adds, reciprocal
#: multiplication for division and no signed-zero care (no reassociation, no NaN/inf
#: assumptions). They change results in the last bits only (the tests hold to 1e-12
#: relative) and make the admittance ~30 % cheaper.
FAST = {"contract", "arcp", "nsz"}


# --------------------------------------------------------------------------------------
# Womersley factor (numerics §4.5, Q8)
# --------------------------------------------------------------------------------------
#
# The tree kernel evaluates phi for every (node, harmonic) pair, ~10^6 times per tree, so
# everything below is written to let LLVM vectorise loops over harmonics: no branches that
# depend on data inside the hot loops, no library calls but sqrt, no complex division.
# Because w = r sqrt(omega/nu) grows with the harmonic number, a node's harmonics fall into
# a few contiguous runs that share one approximation (approx mode) or one Chebyshev piece
# (bessel mode); each run is one vectorised loop.


@njit(cache=True, error_model="numpy")
def _phi_series(w):
    # 1 - 2 J1(z)/(z J0(z)) with z = i^{3/2} w from the power series. With u = -z^2/4 =
    # i w^2/4: J0 = sum t_k, 2 J1/z = sum t_k/(k+1), t_k = u^k/(k!)^2, so
    # 1 - F = (sum_{k>=1} t_k k/(k+1)) / (sum t_k): no cancellation at small w. The terms
    # peak near k = w/2 at about e^w while |J0| ~ e^{w/sqrt 2}: the relative rounding error
    # grows like e^{0.29 w} eps, 2e-14 at the switch w = 22.
    u = complex(0.0, 0.25 * w * w)
    t = 1.0 + 0j
    s0 = 1.0 + 0j
    d = 0j
    k = 0
    kmin = 0.5 * w + 2.0
    while k < 500:
        k += 1
        t = t * u / (k * k)
        s0 += t
        d += t * (k / (k + 1.0))
        if k > kmin and abs(t) < 1e-17 * abs(s0):
            break
    return np.sqrt(d / s0)


@njit(cache=True, error_model="numpy")
def _phi_asymptotic(w):
    # Hankel's expansion (DLMF 10.17.3): J_nu(z) ~ sqrt(2/(pi z)) (P_nu cos chi_nu -
    # Q_nu sin chi_nu), chi_nu = z - nu pi/2 - pi/4. With chi_1 = chi_0 - pi/2,
    # J1/J0 = (P1 tan chi0 + Q1)/(P0 - Q0 tan chi0); tan chi0 is evaluated through
    # e^{2 i chi0}, which is small because Im z = w/sqrt 2 > 0, so nothing overflows and
    # the exponentially small second Hankel function is kept. Summed up to the smallest
    # term: relative error 1e-13 at w = 20, 6e-15 at the switch w = 22, 1e-16 from w = 25.
    z = w * complex(-math.sqrt(0.5), math.sqrt(0.5))
    inv_z = 1.0 / z
    p0 = 1.0 + 0j
    q0 = 0j
    p1 = 1.0 + 0j
    q1 = 0j
    b0 = 1.0 + 0j
    b1 = 1.0 + 0j
    prev = 1.0e300
    for k in range(1, 200):
        f = (2.0 * k - 1.0) ** 2
        b0 = b0 * ((0.0 - f) / (8.0 * k)) * inv_z
        b1 = b1 * ((4.0 - f) / (8.0 * k)) * inv_z
        size = abs(b0) + abs(b1)
        if size > prev:  # the asymptotic series starts to diverge
            break
        prev = size
        sign = 1.0 if (k // 2) % 2 == 0 else -1.0
        if k % 2 == 0:
            p0 += sign * b0
            p1 += sign * b1
        else:
            q0 += sign * b0
            q1 += sign * b1
        if size < 1e-17:
            break
    e2 = np.exp(2j * (z - 0.25 * math.pi))
    tan_chi = -1j * (e2 - 1.0) / (e2 + 1.0)
    ratio = (p1 * tan_chi + q1) / (p0 - q0 * tan_chi)
    return np.sqrt(1.0 - 2.0 * ratio * inv_z)


@njit(cache=True, error_model="numpy")
def _phi_exact(w):
    """Exact Womersley factor sqrt(1 - 2 J1(z)/(z J0(z))), z = i^{3/2} w (slow, ~1e-14)."""
    if w <= 0.0:
        return 0j
    if w < 22.0:  # BESSEL_SWITCH_W
        return _phi_series(w)
    return _phi_asymptotic(w)


@njit(cache=True, error_model="numpy")
def _phi_exact_array(w, out):
    for i in range(w.size):
        out[i] = _phi_exact(w[i])


#: Chebyshev pieces of the exact factor: psi(w) = phi(w)/w (analytic at w = 0) on the unit
#: intervals [k, k + 1), k < BESSEL_TABLE_W, and phi itself as a function of
#: s = BESSEL_TABLE_W/w in (0, 1] above. Degree 20 reaches ~1e-14 on every piece; the
#: kernel's Clenshaw loop has this degree written in (see _phi_run).
BESSEL_TABLE_W: int = 25
BESSEL_TABLE_DEGREE: int = 20


@functools.lru_cache(maxsize=1)
def _bessel_table() -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev coefficients (real, imaginary), shape (BESSEL_TABLE_W + 1, degree + 1)."""
    n_pts = BESSEL_TABLE_DEGREE + 1
    theta = np.pi * (np.arange(n_pts) + 0.5) / n_pts
    x = np.cos(theta)
    basis = np.cos(np.outer(np.arange(n_pts), theta)) * (2.0 / n_pts)
    basis[0] *= 0.5
    coef = np.empty((BESSEL_TABLE_W + 1, n_pts), dtype=complex)
    vals = np.empty(n_pts, dtype=complex)
    for k in range(BESSEL_TABLE_W):
        w = k + 0.5 * (x + 1.0)
        _phi_exact_array(w, vals)
        coef[k] = basis @ (vals / w)
    w = BESSEL_TABLE_W / (0.5 * (x + 1.0))
    _phi_exact_array(w, vals)
    coef[BESSEL_TABLE_W] = basis @ vals
    return np.ascontiguousarray(coef.real), np.ascontiguousarray(coef.imag)


@njit(cache=True, error_model="numpy", inline="always")
def _csqrt(x, y):
    # Principal square root of x + i y, branch-free (selects only).
    m = math.sqrt(x * x + y * y)
    u = math.sqrt(0.5 * (m + abs(x)))
    v = 0.5 * y / u if u > 0.0 else 0.0
    re = u if x >= 0.0 else abs(v)
    im = v if x >= 0.0 else math.copysign(u, y)
    return re, im


@njit(cache=True, error_model="numpy")
def _phi_region(w, method, top):
    """Piece of the Womersley approximation that covers w > 0.

    approx: 0 (w <= 2), 1 (2 < w <= 3), 2 (w > 3). bessel: the Chebyshev piece, floor(w)
    below ``top`` (= BESSEL_TABLE_W) and ``top`` above.
    """
    if method == 0:
        if w <= 2.0:
            return 0
        if w <= 3.0:
            return 1
        return 2
    if w < top:
        return int(w)
    return top


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _phi_run(w, start, stop, method, region, tab_re, tab_im, out_re, out_im):
    """phi(w[j]) for start <= j < stop, all in one region (see _phi_region)."""
    # The loops run over views from 0: an index that might be negative (start + j, to
    # numba) takes the wraparound test at every access, and LLVM leaves such loops scalar
    # (9x slower for the Chebyshev pieces, measured).
    x_in = w[start:stop]
    re = out_re[start:stop]
    im = out_im[start:stop]
    n_run = x_in.size
    if method == 0:
        # Reference approximations (numerics §4.5): phi_S = sqrt(i w^2/8 + w^4/48) and
        # phi_L = sqrt(1 - (2/(sqrt(i) w)) (1 + 1/(2 w))), blended for 2 < w <= 3.
        h = math.sqrt(0.5)
        if region == 0:
            for j in range(n_run):
                w2 = x_in[j] * x_in[j]
                re[j], im[j] = _csqrt(w2 * w2 / 48.0, w2 / 8.0)
        elif region == 2:
            for j in range(n_run):
                t = (2.0 / x_in[j]) * (1.0 + 1.0 / (2.0 * x_in[j]))
                re[j], im[j] = _csqrt(1.0 - t * h, t * h)
        else:
            for j in range(n_run):
                x = x_in[j]
                w2 = x * x
                sr, si = _csqrt(w2 * w2 / 48.0, w2 / 8.0)
                t = (2.0 / x) * (1.0 + 1.0 / (2.0 * x))
                lr, li = _csqrt(1.0 - t * h, t * h)
                re[j] = (3.0 - x) * sr + (x - 2.0) * lr
                im[j] = (3.0 - x) * si + (x - 2.0) * li
        return
    # Exact factor from the Chebyshev pieces, by Clenshaw's recurrence. The degree is a
    # literal (BESSEL_TABLE_DEGREE) so that LLVM unrolls it and vectorises over j.
    last = region == tab_re.shape[0] - 1
    top = tab_re.shape[0] - 1.0
    for j in range(n_run):
        x = 2.0 * top / x_in[j] - 1.0 if last else 2.0 * (x_in[j] - region) - 1.0
        x2 = 2.0 * x
        b1r = 0.0
        b1i = 0.0
        b2r = 0.0
        b2i = 0.0
        for n in range(20, 0, -1):
            tr = tab_re[region, n] + x2 * b1r - b2r
            ti = tab_im[region, n] + x2 * b1i - b2i
            b2r = b1r
            b2i = b1i
            b1r = tr
            b1i = ti
        scale = 1.0 if last else x_in[j]
        re[j] = scale * (tab_re[region, 0] + x * b1r - b2r)
        im[j] = scale * (tab_im[region, 0] + x * b1i - b2i)


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _phi_block(w, n, method, tab_re, tab_im, out_re, out_im):
    """phi(w[j]) for j < n, run by run of equal region."""
    start = 0
    while start < n:
        top = tab_re.shape[0] - 1
        region = _phi_region(w[start], method, top)
        stop = start + 1
        while stop < n and _phi_region(w[stop], method, top) == region:
            stop += 1
        _phi_run(w, start, stop, method, region, tab_re, tab_im, out_re, out_im)
        start = stop


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _phi_generation(wfac, sq, n, lo, hi, need, method, tab_re, tab_im, bounds, at,
                    flat_w, flat_re, flat_im, out_re, out_im):
    """phi(w) at w = wfac[i] sq[j], j < n, of the nodes lo <= i < hi where ``need[i]``,
    into ``out_*[i - lo, j]``: region by region (see _phi_region) for all these nodes at
    once, gathered into ``flat_*`` (at least (hi - lo) n), so that each region is one long
    loop. Node by node, a node's few harmonics in each of its regions leave much of the
    work to the loops' scalar remainders: 8.6 ns per (node, harmonic) instead of 4.9 for
    the exact factor, 3.3 instead of 1.8 for the approximations, over the prior's largest
    tree (measured). The same values, bit for bit. ``sq`` ascending; ``bounds``
    (hi - lo, regions + 3) and ``at`` (2, regions + 1) are integer scratch."""
    top = tab_re.shape[0] - 1
    regions = 3 if method == 0 else top + 1
    # bounds[p, r]: node p's first harmonic in a region >= r (w ascends with j), and its
    # first and last regions; at[0, r]: where region r starts in flat_*
    for r in range(regions + 1):
        at[0, r] = 0
    for i in range(lo, hi):
        if not need[i]:
            continue
        p = i - lo
        wf = wfac[i]
        cur = _phi_region(wf * sq[0], method, top)
        last = _phi_region(wf * sq[n - 1], method, top)
        bounds[p, regions + 1] = cur
        bounds[p, regions + 2] = last
        for r in range(cur + 1):
            bounds[p, r] = 0
        if last > cur:
            for j in range(1, n):
                reg = _phi_region(wf * sq[j], method, top)
                while cur < reg:
                    cur += 1
                    bounds[p, cur] = j
        for r in range(last + 1, regions + 1):
            bounds[p, r] = n
        for r in range(bounds[p, regions + 1], last + 1):
            at[0, r + 1] += bounds[p, r + 1] - bounds[p, r]
    for r in range(regions):
        at[0, r + 1] += at[0, r]
    # gather node by node, a loop per region, and scatter back in the same order; the
    # copies index with unsigned integers, which numba does not test for wraparound (LLVM
    # vectorises them then: 5x faster, measured)
    one = np.uint64(1)
    for r in range(regions):
        at[1, r] = at[0, r]
    for i in range(lo, hi):
        if need[i]:
            p = i - lo
            wf = wfac[i]
            for r in range(bounds[p, regions + 1], bounds[p, regions + 2] + 1):
                k = np.uint64(at[1, r])
                for j in range(np.uint64(bounds[p, r]), np.uint64(bounds[p, r + 1])):
                    flat_w[k] = wf * sq[j]
                    k += one
                at[1, r] = np.int64(k)
    for r in range(regions):
        if at[1, r] > at[0, r]:
            _phi_run(flat_w, at[0, r], at[1, r], method, r, tab_re, tab_im, flat_re, flat_im)
        at[1, r] = at[0, r]
    for i in range(lo, hi):
        if need[i]:
            p = i - lo
            for r in range(bounds[p, regions + 1], bounds[p, regions + 2] + 1):
                k = np.uint64(at[1, r])
                for j in range(np.uint64(bounds[p, r]), np.uint64(bounds[p, r + 1])):
                    out_re[p, j] = flat_re[k]
                    out_im[p, j] = flat_im[k]
                    k += one
                at[1, r] = np.int64(k)


def _phi_tables(method: str) -> tuple[np.ndarray, np.ndarray]:
    if method == "bessel":
        return _bessel_table()
    return np.zeros((1, 1)), np.zeros((1, 1))


def _method_code(method: str) -> int:
    if method not in _METHOD_CODES:
        raise ValueError(f"womersley = {method!r} must be 'approx' or 'bessel'")
    return _METHOD_CODES[method]


@njit(cache=True, error_model="numpy")
def _phi_values(w, method, tab_re, tab_im, out):
    n = w.size
    re = np.empty(n)
    im = np.empty(n)
    _phi_block(w, n, method, tab_re, tab_im, re, im)
    for j in range(n):
        out[j] = complex(re[j], im[j]) if w[j] > 0.0 else 0j


def womersley_factor(w: ArrayLike, method: str = "bessel") -> NDArray[np.complex128]:
    """Womersley factor ``sqrt(1 - 2 J1(z)/(z J0(z)))`` with ``z = i^{3/2} w``.

    Parameters
    ----------
    w : array_like
        Womersley number ``r sqrt(omega/nu)``, non-negative. [-]
    method : {'bessel', 'approx'}
        ``'bessel'``: the exact function, from Chebyshev pieces fitted to its power series
        (w < 22) and Hankel's expansion (w >= 22); relative error ~1e-14. ``'approx'``: the
        reference's small/large-argument approximations, blended linearly for
        2 < w <= 3 (numerics §4.5, Q8).

    Returns
    -------
    ndarray of complex
        The factor, same shape as ``w``; 0 at w = 0. [-]

    Notes
    -----
    :math:`\\varphi \\to w\\,e^{i\\pi/4}/\\sqrt 8` as :math:`w \\to 0` and
    :math:`\\varphi \\to 1` as :math:`w \\to \\infty`. This is what the tree kernel uses.

    Examples
    --------
    >>> abs(complex(womersley_factor(1000.0)) - 1) < 2e-3
    True
    """
    code = _method_code(method)
    arr = np.asarray(w, dtype=float)
    if np.any(~(arr >= 0)) or np.any(~np.isfinite(arr)):
        raise ValueError("Womersley numbers must be finite and non-negative")
    flat = np.ascontiguousarray(arr.ravel())
    out = np.empty(flat.size, dtype=complex)
    tab_re, tab_im = _phi_tables(method)
    _phi_values(flat, code, tab_re, tab_im, out)
    return out.reshape(arr.shape)


# --------------------------------------------------------------------------------------
# Segment admittance (numerics §4.6)
# --------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", inline="always")
def _cos_sin(a):
    """(cos a, sin a) from one range reduction and two Taylor polynomials, branch-free.

    Cody-Waite reduction by pi/2 split into three parts (the first two with 33 significant
    bits, so n * part is exact for |n| < 2^20; beyond, the reduction error stays below the
    rounding error of a itself), then Taylor polynomials on |r| <= pi/4 whose truncation
    errors (r^19/19!, r^20/20!) are below 1e-19.
    """
    n = np.floor(a * 0.6366197723675814 + 0.5)
    r = ((a - n * 1.5707963267341256) - n * 6.077100506303966e-11) - n * 2.0222662487959506e-21
    # The polynomials in r^2 by Estrin's scheme (shorter dependency chains than Horner's:
    # with the int32 quadrant, a few per cent of the tree kernel's time).
    y = r * r
    y2 = y * y
    y4 = y2 * y2
    ps = ((-1.0 / 6.0 + y * (1.0 / 120.0)) + y2 * (-1.0 / 5040.0 + y * (1.0 / 362880.0))) + y4 * (
        (-1.0 / 39916800.0 + y * (1.0 / 6227020800.0)) + y2 * (
            -1.0 / 1307674368000.0 + y * (1.0 / 355687428096000.0)))
    s = r + r * y * ps
    pc = ((-0.5 + y * (1.0 / 24.0)) + y2 * (-1.0 / 720.0 + y * (1.0 / 40320.0))) + y4 * (
        (-1.0 / 3628800.0 + y * (1.0 / 479001600.0)) + y2 * (
            -1.0 / 87178291200.0 + y * (1.0 / 20922789888000.0))) + (y4 * y4) * (
        -1.0 / 6402373705728000.0)
    c = 1.0 + y * pc
    # Quadrant q = 0..3 gives (c, s), (-s, c), (-c, -s), (s, -c).
    q = np.int32(n) & 3
    odd = (q & 1) == 1
    cos_a = s if odd else c
    sin_a = c if odd else s
    return (1.0 - 2.0 * (((q + 1) >> 1) & 1)) * cos_a, (1.0 - 2.0 * ((q >> 1) & 1)) * sin_a


@njit(cache=True, error_model="numpy", inline="always")
def _exp_neg(b):
    """(e^{-b}, e^{-b} - 1) for b >= 0, branch-free and without table look-ups.

    b = k ln 2 + r with |r| <= ln2/2 (two-part ln 2), expm1(-r) by its Taylor polynomial
    (truncation error r^14/14! < 1e-17) and 2^-k from the bits of k (a table would need
    gathers, which stop the loops vectorising). For k = 0 the expm1 value is returned
    directly, so it does not cancel for small b. b is capped at 700 (e^-700 = 1e-304).
    """
    b = min(b, 700.0)
    k = np.floor(b * 1.4426950408889634 + 0.5)
    r = (b - k * 0.6931471803691238) - k * 1.9082149292705877e-10
    x = -r
    # x (1 + x/2! + ... + x^12/13!) by Estrin's scheme (see _cos_sin).
    x2 = x * x
    x4 = x2 * x2
    x8 = x4 * x4
    q = (((1.0 + x * 0.5) + x2 * (1.0 / 6.0 + x * (1.0 / 24.0))) + x4 * (
        (1.0 / 120.0 + x * (1.0 / 720.0)) + x2 * (1.0 / 5040.0 + x * (1.0 / 40320.0)))) + x8 * (
        ((1.0 / 362880.0 + x * (1.0 / 3628800.0)) + x2 * (
            1.0 / 39916800.0 + x * (1.0 / 479001600.0))) + x4 * (1.0 / 6227020800.0))
    p = x * q
    # 2^-k from the bits of k, as a product tree (powers of two: exact in any order, and no
    # partial product is below the whole).
    ki = np.int32(k)
    s01 = (0.5 if (ki & 1) else 1.0) * (0.25 if (ki & 2) else 1.0)
    s23 = (0.0625 if (ki & 4) else 1.0) * (0.00390625 if (ki & 8) else 1.0)
    s45 = (1.52587890625e-05 if (ki & 16) else 1.0) * (
        2.3283064365386963e-10 if (ki & 32) else 1.0)
    s67 = (5.421010862427522e-20 if (ki & 64) else 1.0) * (
        2.938735877055719e-39 if (ki & 128) else 1.0)
    s89 = (8.636168555094445e-78 if (ki & 256) else 1.0) * (
        7.458340731200207e-155 if (ki & 512) else 1.0)
    scale = ((s01 * s23) * (s45 * s67)) * s89
    e = (1.0 + p) * scale
    em1 = p if ki == 0 else e - 1.0
    return e, em1


@njit(cache=True, error_model="numpy", inline="always")
def _recip(x, y):
    # 1/(x + i y) without the branches of the general complex division; magnitudes stay
    # far from the overflow/underflow limits for admittances in CGS units.
    s = 1.0 / (x * x + y * y)
    return x * s, -y * s


@njit(cache=True, error_model="numpy", inline="always")
def _segment_unit(kr, ki):
    """(Y11/g, Y12/g) of a segment as (re, im, re, im): -i cot(kappa) and i csc(kappa).

    With E = e^{2 i kappa} on the half plane where |E| <= 1 (reached by conjugation:
    -i cot(k) = -conj(-i cot(conj k)), and i csc likewise), -i cot = (E + 1)/(E - 1) and
    i csc = -2 e^{i kappa}/(E - 1). E - 1 is formed from expm1 and 1 - cos 2a = 2 sin^2 a,
    so nothing overflows for large |Im kappa| and nothing cancels for small kappa.
    """
    flip = ki < 0.0
    b = abs(ki)
    ca, sa = _cos_sin(kr)
    e, em1 = _exp_neg(b)
    e2 = e * e
    s2a = 2.0 * sa * ca
    c2a = 1.0 - 2.0 * sa * sa
    ir, ii = _recip(em1 * (e + 1.0) * c2a - 2.0 * sa * sa, e2 * s2a)  # 1/(E - 1)
    nr = e2 * c2a + 1.0
    ni = e2 * s2a
    cr = nr * ir - ni * ii
    ci = nr * ii + ni * ir
    mr = -2.0 * e * ca
    mi = -2.0 * e * sa
    sr = mr * ir - mi * ii
    si = mr * ii + mi * ir
    sign = -1.0 if flip else 1.0
    return sign * cr, ci, sign * sr, si


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _segment_kernel(omega, radius, length, mu, stiffness, rho, method, tab_re, tab_im, out):
    # out[j, i, :] = (Y11, Y12) of segment i at omega[j]; Y22 = Y11, Y21 = Y12.
    nf = omega.size
    w = np.empty(nf)
    phr = np.empty(nf)
    phi = np.empty(nf)
    for i in range(radius.size):
        r = radius[i]
        area = math.pi * r * r
        comp = 1.5 * area / stiffness[i]
        g0 = math.sqrt(comp * area / rho)
        c0 = math.sqrt(area / (comp * rho))
        wfac = r * math.sqrt(rho / mu[i])
        gp = math.pi * r**4 / (8.0 * mu[i] * length[i])
        for j in range(nf):
            w[j] = wfac * math.sqrt(omega[j])
        for j in range(nf):
            # One call per frequency: omega need not be sorted here.
            _phi_run(w, j, j + 1, method, _phi_region(max(w[j], 1e-300), method,
                                                       tab_re.shape[0] - 1), tab_re,
                     tab_im, phr, phi)
        for j in range(nf):
            om = omega[j]
            if om == 0.0:
                out[j, i, 0] = gp
                out[j, i, 1] = -gp
                continue
            ir, ii = _recip(phr[j], phi[j])
            f = om * length[i] / c0
            ur, ui, vr, vi = _segment_unit(f * ir, f * ii)
            gr = g0 * phr[j]
            gi = g0 * phi[j]
            out[j, i, 0] = complex(gr * ur - gi * ui, gr * ui + gi * ur)
            out[j, i, 1] = complex(gr * vr - gi * vi, gr * vi + gi * vr)


def segment_admittance(
    omega: ArrayLike,
    radius: ArrayLike,
    length: ArrayLike,
    stiffness: float | ArrayLike,
    *,
    settings: Settings | str | None = None,
    blood: Blood = DEFAULT_BLOOD,
    mu: ArrayLike | None = None,
) -> NDArray[np.complex128]:
    """Two-port admittance of elastic tube segments, dimensional.

    Parameters
    ----------
    omega : array_like, (F,)
        Angular frequencies, non-negative. [rad/s]
    radius, length : array_like, (S,)
        Segment radii and lengths. [cm]
    stiffness : float or array_like, (S,)
        Wall stiffness Eh/r0. [dyn/cm^2]
    settings : Settings, preset name or None
        Chooses the viscosity law and the Womersley factor.
    blood : Blood
        Density and large-vessel viscosity.
    mu : array_like, optional
        Viscosity per segment, overriding the settings' law. [g/(cm s)]

    Returns
    -------
    ndarray of complex, (F, S, 2, 2)
        ``[Q1; Q2] = Y [P1; P2]``, flows into the segment. [cm^3/s per dyn/cm^2]

    Raises
    ------
    ParameterError
        For non-positive or non-finite geometry, stiffness or viscosity.

    Notes
    -----
    With compliance per length :math:`C = 3A/(2K)`, :math:`g = \\sqrt{CA/\\rho}\\,\\varphi`,
    :math:`c = \\sqrt{A/(C\\rho)}\\,\\varphi` and :math:`\\kappa = \\omega l/c`,

    .. math:: Y = \\frac{i g}{\\sin\\kappa}
              \\begin{pmatrix} -\\cos\\kappa & 1 \\\\ 1 & -\\cos\\kappa \\end{pmatrix},

    and at :math:`\\omega = 0` the Poiseuille limit
    :math:`\\pi r^4/(8\\mu l)\\,[[1, -1], [-1, 1]]` (numerics §4.6).
    """
    settings = resolve(settings)
    om = np.ascontiguousarray(np.atleast_1d(np.asarray(omega, dtype=float)))
    r = np.ascontiguousarray(np.atleast_1d(np.asarray(radius, dtype=float)))
    ln = np.broadcast_to(np.asarray(length, dtype=float), r.shape).copy()
    k = np.broadcast_to(np.asarray(stiffness, dtype=float), r.shape).copy()
    if om.ndim != 1 or r.ndim != 1:
        raise ValueError("omega and radius must be scalars or 1-d arrays")
    if np.any(~(om >= 0)) or np.any(~np.isfinite(om)):
        raise ValueError("angular frequencies must be finite and non-negative")
    for name, arr in (("radius", r), ("length", ln), ("stiffness", k)):
        if np.any(~(arr > 0)) or np.any(~np.isfinite(arr)):
            raise ParameterError(f"segment {name} must be finite and positive")
    if mu is None:
        mu_arr = settings_viscosity(r, settings, blood)
    else:
        mu_arr = np.broadcast_to(np.asarray(mu, dtype=float), r.shape).copy()
        if np.any(~(mu_arr > 0)) or np.any(~np.isfinite(mu_arr)):
            raise ParameterError("segment viscosity must be finite and positive")
    buf = np.empty((om.size, r.size, 2), dtype=complex)
    tab_re, tab_im = _phi_tables(settings.womersley)
    _segment_kernel(om, r, ln, mu_arr, k, blood.rho, _method_code(settings.womersley), tab_re,
                    tab_im, buf)
    out = np.empty((om.size, r.size, 2, 2), dtype=complex)
    out[..., 0, 0] = out[..., 1, 1] = buf[..., 0]
    out[..., 0, 1] = out[..., 1, 0] = buf[..., 1]
    return out


# --------------------------------------------------------------------------------------
# Tree topology (numerics §4.2, §4.6)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TreeNodes:
    """The distinct nodes of a structured tree in topological order (parents first).

    Attributes
    ----------
    n, m : ndarray of int, (N,)
        Powers of alpha and beta; node 0 is the root (0, 0).
    radius : ndarray, (N,)
        Node radius ``alpha^n beta^m r_root``. [cm]
    child_alpha, child_beta : ndarray of int, (N,)
        Index of the children (n + 1, m) and (n, m + 1); -1 for terminal nodes.
    """

    n: np.ndarray
    m: np.ndarray
    radius: np.ndarray
    child_alpha: np.ndarray
    child_beta: np.ndarray

    @property
    def count(self) -> int:
        """Number of distinct (n, m) nodes."""
        return int(self.n.size)

    @property
    def terminal(self) -> np.ndarray:
        """Mask of the terminal nodes (radius below r_min)."""
        return self.child_alpha < 0

    @property
    def max_n(self) -> int:
        """Largest power of alpha in the tree (terminal nodes included)."""
        return int(self.n.max())

    @property
    def max_m(self) -> int:
        """Largest power of beta in the tree (terminal nodes included)."""
        return int(self.m.max())

    @property
    def generation_start(self) -> np.ndarray:
        """Where each generation (n + m) starts, and the count last: generation g is
        the nodes ``generation_start[g]:generation_start[g + 1]``."""
        g = self.n + self.m
        return np.searchsorted(g, np.arange(int(g[-1]) + 2)).astype(np.int64)

    def index(self, n: int, m: int) -> int:
        """Index of node (n, m). Raises KeyError if the tree has no such node."""
        hit = np.flatnonzero((self.n == n) & (self.m == m))
        if hit.size == 0:
            raise KeyError(f"the tree has no node ({n}, {m})")
        return int(hit[0])

    def pathway(self, which: str) -> np.ndarray:
        """Indices of the alpha pathway (j, 0) or beta pathway (0, j), root first."""
        if which == "alpha":
            mask = self.m == 0
            order = self.n
        elif which == "beta":
            mask = self.n == 0
            order = self.m
        else:
            raise ValueError(f"pathway {which!r} must be 'alpha' or 'beta'")
        idx = np.flatnonzero(mask)
        return idx[np.argsort(order[idx])]


def _check_tree_inputs(root_radius: float, alpha: float, beta: float, r_min: float) -> None:
    for name, value in (("alpha", alpha), ("beta", beta), ("r_min", r_min)):
        check_physical(name, float(value))
    if not (math.isfinite(root_radius) and root_radius > 0):
        raise ParameterError(f"root radius = {root_radius!r} cm must be finite and positive")
    if not r_min < root_radius:
        raise ParameterError(
            f"parameter r_min = {r_min:g} cm must be below the tree's root radius "
            f"{root_radius:g} cm")
    # The smallest vessels have radius >= min(alpha, beta) r_min; the viscosity law needs
    # their diameter above 1.1 um.
    smallest = min(alpha, beta) * r_min
    if not 2e4 * smallest > PRIES_DIAMETER_OFFSET_UM:
        raise ParameterError(
            f"parameter r_min = {r_min:g} cm gives vessels of radius {smallest:g} cm, below "
            f"the {PRIES_DIAMETER_OFFSET_UM / 2e4:g} cm where the viscosity law is defined")
    span = math.log(root_radius / r_min)
    la, lb = -math.log(alpha), -math.log(beta)
    generations = math.floor(span / min(la, lb)) + 1
    if generations > MAX_TREE_GENERATIONS:
        raise ParameterError(
            f"parameters alpha = {alpha:g}, beta = {beta:g}, r_min = {r_min:g} cm give a tree "
            f"with {generations} generations (more than {MAX_TREE_GENERATIONS})")
    # Non-terminal nodes: n la + m lb <= span. Terminal ones at most double that.
    m = np.arange(math.floor(span / lb) + 1)
    interior = int(np.sum(np.floor((span - m * lb) / la) + 1))
    if 2 * interior + 1 > MAX_TREE_NODES:
        raise ParameterError(
            f"parameters alpha = {alpha:g}, beta = {beta:g}, r_min = {r_min:g} cm give a tree "
            f"of about {2 * interior} nodes (at most {MAX_TREE_NODES} allowed)")


@njit(cache=True, error_model="numpy")
def _node_grid(root_radius, alpha, beta, r_min, n_max, m_max):
    """The nodes of :func:`tree_nodes` on the (n, m) grid up to (n_max + 1, m_max + 1)."""
    rows, cols = n_max + 2, m_max + 2
    pa = np.empty(rows)
    pb = np.empty(cols)
    for n in range(rows):
        pa[n] = root_radius * alpha ** float(n)  # C's pow, as numpy's and Python's
    for m in range(cols):
        pb[m] = beta ** float(m)
    interior = np.zeros((rows, cols), dtype=np.bool_)
    for n in range(rows):
        for m in range(cols):
            interior[n, m] = pa[n] * pb[m] >= r_min
    nodes = interior.copy()
    for n in range(rows):
        for m in range(cols):
            if (n > 0 and interior[n - 1, m]) or (m > 0 and interior[n, m - 1]):
                nodes[n, m] = True
    if not interior.any():
        nodes[0, 0] = True
    count = int(nodes.sum())
    nn = np.empty(count, dtype=np.int64)
    mm = np.empty(count, dtype=np.int64)
    index = np.full((rows, cols), -1, dtype=np.int64)
    k = 0
    for g in range(rows + cols - 1):  # by generation n + m, then n
        for n in range(max(0, g - cols + 1), min(g, rows - 1) + 1):
            if nodes[n, g - n]:
                nn[k] = n
                mm[k] = g - n
                index[n, g - n] = k
                k += 1
    ca = np.full(count, -1, dtype=np.int64)
    cb = np.full(count, -1, dtype=np.int64)
    radius = np.empty(count)
    for k in range(count):
        n, m = nn[k], mm[k]
        if interior[n, m]:
            ca[k] = index[n + 1, m]
            cb[k] = index[n, m + 1]
        radius[k] = pa[n] * pb[m]
    return nn, mm, radius, ca, cb


def tree_nodes(root_radius: float, alpha: float, beta: float, r_min: float) -> TreeNodes:
    """Enumerate the distinct (n, m) nodes of a structured tree.

    Parameters
    ----------
    root_radius : float
        Radius of the root segment (the terminal artery's). [cm]
    alpha, beta : float
        Radius ratios of the two daughters, in (0, 1). [-]
    r_min : float
        A node with radius strictly below ``r_min`` is terminal. [cm]

    Returns
    -------
    TreeNodes

    Raises
    ------
    ParameterError
        For impossible parameters or a tree larger than ``MAX_TREE_NODES``.

    Notes
    -----
    Node (n, m) is interior iff ``alpha^n beta^m r_root >= r_min`` (radii shrink along
    every path, so all its ancestors are interior too); the tree is the interior nodes plus
    their children.

    Examples
    --------
    >>> t = tree_nodes(0.829, 0.83, 0.67, 0.0085)
    >>> t.count, t.max_n, t.max_m
    (185, 25, 12)
    """
    _check_tree_inputs(root_radius, alpha, beta, r_min)
    # interior[n, m]: the same test, evaluated as written, root_radius * alpha**n * beta**m
    # (left to right; numpy's power is C's pow, as Python's float ** int is)
    m_max = 0
    while root_radius * beta ** (m_max + 1) >= r_min:
        m_max += 1
    n_max = 0
    while root_radius * alpha ** (n_max + 1) >= r_min:
        n_max += 1
    nn, mm, radius, ca, cb = _node_grid(float(root_radius), float(alpha), float(beta),
                                        float(r_min), n_max, m_max)
    return TreeNodes(nn, mm, radius, ca, cb)


# --------------------------------------------------------------------------------------
# Tree assembly kernel (numerics §4.6)
# --------------------------------------------------------------------------------------

#: Harmonics per block of the tree kernel, about (the blocks of one call are made equal in
#: size; node buffers of 6 x rows x block doubles, two generations' rows unpruned, which
#: stay in the L2 cache, and a row per node pruned: see _node_rows).
TREE_BLOCK: int = 64

#: Attenuation exponent beyond which a node's reflections no longer reach the root's
#: admittance (exp(-32) = 1.3e-14 of the round trip, at most 1e-15 of the root's admittance
#: where measured; see _block_needs), and the margin on the exponents taken at a block's
#: lowest harmonic.
TREE_PRUNE_EXPONENT: float = 32.0
PRUNE_MARGIN: float = 0.9

#: Harmonics 0..WHOLE_HARMONICS - 1 of an impulse response, those of the 512-sample
#: records, are evaluated on the whole tree, so that the distal march can take its pathway
#: admittances from the same evaluation (:func:`impulse_response_and_pathways`); pruning
#: starts above them.
WHOLE_HARMONICS: int = SAMPLES_PER_PERIOD // 2 + 1


@njit(cache=True, error_model="numpy")
def _tree_dc(radius, len_a, len_v, mu, child_a, child_b, slot, out_node, out_seg, j):
    # Poiseuille at omega = 0: segments G [[1, -1], [-1, 1]], det 0.
    nn = radius.size
    y11 = np.empty(nn)
    y12 = np.empty(nn)
    y22 = np.empty(nn)
    for i in range(nn - 1, -1, -1):
        r4 = radius[i] ** 4
        a = math.pi * r4 / (8.0 * mu[i] * len_a[i])
        v = math.pi * r4 / (8.0 * mu[i] * len_v[i])
        ca = child_a[i]
        if ca < 0:
            inv = 1.0 / (a + v)
            s11 = a * v * inv
            s12 = -a * v * inv
            s22 = a * v * inv
        else:
            cb = child_b[i]
            c11 = y11[ca] + y11[cb]
            c12 = y12[ca] + y12[cb]
            c22 = y22[ca] + y22[cb]
            inv = 1.0 / (a + c11)
            t11 = a * c11 * inv
            t12 = a * c12 * inv
            t22 = (c11 * c22 - c12 * c12 + a * c22) * inv
            inv = 1.0 / (t22 + v)
            s11 = (t11 * t22 - t12 * t12 + t11 * v) * inv
            s12 = t12 * v * inv
            s22 = t22 * v * inv
        y11[i] = s11
        y12[i] = s12
        y22[i] = s22
        k = slot[i]
        if k >= 0:
            out_node[k, j, 0] = s11
            out_node[k, j, 1] = s12
            out_node[k, j, 2] = s22
            if out_seg.shape[0] > 0:
                out_seg[k, j, 0] = a
                out_seg[k, j, 1] = -a
                out_seg[k, j, 2] = v
                out_seg[k, j, 3] = -v


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _visible(om, wf, fmin, method, tab_re, tab_im, w1, pr1, pi1):
    # Attenuation exponent of a node's less damped segment at om: min |Im kappa|.
    w1[0] = wf * math.sqrt(om)
    _phi_run(w1, 0, 1, method, _phi_region(max(w1[0], 1e-300), method, tab_re.shape[0] - 1),
             tab_re, tab_im, pr1, pi1)
    return om * fmin * abs(pi1[0]) / (pr1[0] * pr1[0] + pi1[0] * pi1[0])


@njit(cache=True, error_model="numpy")
def _block_needs(om0, wfac, fmin, child_a, child_b, prune, method, tab_re, tab_im, need,
                 depth, own, w1, pr1, pi1):
    # need[i]: node i is evaluated in the block that starts at om0. Parents first, depth[i]
    # is the least attenuation exponent sum(|Im kappa|) from the root through node i; a
    # node's children are skipped where 2 depth exceeds ``prune`` (numerics §4.6: their
    # reflection reaches the root damped by exp(-2 depth)). The exponents are taken at the
    # block's lowest harmonic, a lower bound over the block (|Im kappa| grows with omega;
    # PRUNE_MARGIN covers the blend of the approximate factor, which dips by 0.6 %).
    nn = need.size
    for i in range(nn):
        need[i] = False
    need[0] = True
    own[0] = _visible(om0, wfac[0], fmin[0], method, tab_re, tab_im, w1, pr1, pi1)
    depth[0] = own[0]
    for i in range(nn):
        if not need[i] or child_a[i] < 0 or 2.0 * PRUNE_MARGIN * depth[i] >= prune:
            continue
        for c in (child_a[i], child_b[i]):
            if not need[c]:
                need[c] = True
                own[c] = _visible(om0, wfac[c], fmin[c], method, tab_re, tab_im, w1, pr1, pi1)
                depth[c] = depth[i] + own[c]
            else:
                depth[c] = min(depth[c], depth[i] + own[c])


@njit(cache=True, error_model="numpy")
def _block_length(n, block):
    """Harmonics per block of the tree kernel for ``n`` non-zero frequencies: blocks of
    about ``block``, equal in size, so there is no short last block (65 harmonics are one
    block, not 64 + 1; each block costs every node its set-up)."""
    count = max(1, int(round(n / block)))
    return max(1, -(-n // count))


def tree_work_size(nodes: TreeNodes, omega: np.ndarray, block: int = TREE_BLOCK,
                   stiffnesses: int = 1, prune: bool = False) -> int:
    """Doubles of scratch the tree kernel needs for the tree ``nodes`` at the angular
    frequencies ``omega`` (ascending) and ``stiffnesses`` wall stiffnesses, with pruning
    or without."""
    return _work_size(nodes.generation_start, omega, block, stiffnesses, prune)


def _work_size(gen_start, omega, block, stiffnesses, prune) -> int:
    # tree_work_size from the tree's generations (TreeNodes.generation_start)
    n = omega.size - int(omega.size > 0 and omega[0] == 0.0)
    nb = int(_block_length(n, int(block)))
    width, _, rows = _node_rows(gen_start, nb, bool(prune))
    return 6 * int(stiffnesses) * rows * nb + int(_lanes_size(nb, width))


@njit(cache=True, error_model="numpy")
def _node_rows(gen_start, nb, pruning):
    """The tree kernel's node buffers for blocks of ``nb`` harmonics: (the widest
    generation, the rows of one generation's half, all rows).

    Without pruning a generation reads only the next one, so the rows of two generations
    serve in turn (node p of generation g in row (g % 2) half + p): a few hundred kB
    instead of megabytes for the largest trees, which stay in the L2 cache. With a row per
    node, an 891-node tree at two stiffnesses took 2.1 ms where its 5.5 MB of rows had left
    the cache (after other work), 1.3 ms where not; two generations' rows, 1.65 and 1.3 ms
    (measured). A node's row and its children's lie at least ~LANE_GAP apart (see
    _lanes_size). With pruning a skipped node keeps its row: a row per node (half 0)."""
    width = 1
    for g in range(gen_start.size - 1):
        width = max(width, gen_start[g + 1] - gen_start[g])
    if pruning:
        return width, 0, gen_start[-1]
    half = width - 1 + max(3, -(-LANE_GAP // nb))
    return width, half, 2 * half


#: Doubles left free between the kernel's per-harmonic arrays (see _lanes_size).
LANE_GAP: int = 256


@njit(cache=True, error_model="numpy")
def _lanes_size(nb, width):
    """Doubles of the tree kernel's per-harmonic arrays for blocks of ``nb`` harmonics and
    generations of at most ``width`` nodes (sq, om, the segments' (8, nb), a generation's
    Womersley factors (2, width, nb) and their gathered arguments and values (3, width
    nb)), each after LANE_GAP free ones.

    LLVM vectorises the loops over harmonics behind a run-time check that the arrays they
    read and write are far enough apart (about 1 kB); where two of them are closer it runs
    the loop's scalar version. Allocated one by one, small arrays lie wherever the
    allocator puts them, and a thread's fresh arena puts them side by side: the kernel
    took 1.7 ms instead of 1.2 ms for an 891-node tree (measured), in whichever thread had
    such an arena. Carved from the caller's scratch with gaps, they never are."""
    return (10 + 5 * width) * nb + 8 * LANE_GAP


@njit(cache=True, error_model="numpy", fastmath=FAST, nogil=True)
def _tree_kernel(omega, radius, len_a, len_v, mu, stiffness, child_a, child_b, gen_start, rho,
                 method, tab_re, tab_im, block, prune, slot, out_node, out_seg, work):
    """Admittances of all nodes (dimensional), children before parents, at one or more
    wall stiffnesses ``stiffness`` (S,) in one pass (the Womersley factors, which do not
    depend on it, are shared).

    At stiffness s, node i is stored where ``slot[s, i] = k >= 0``:
    ``out_node[s, k, j] = (Y11, Y12, Y22)`` and, for ``s < out_seg.shape[0]`` (unless
    ``out_seg.shape[1]`` is 0), ``out_seg[s, k, j] = (YA11, YA12, YV11, YV12)`` of its two
    segments. The nodes come by generation, generation g being
    ``gen_start[g]:gen_start[g + 1]`` (:attr:`TreeNodes.generation_start`). omega must be
    ascending with omega[j] > 0 for j >= 1 (omega[0] may be 0). ``prune`` (inf: never)
    skips, block by block, the nodes whose reflections reach the root damped by more than
    exp(-prune) at every stiffness (see _block_needs); only for the root's values.
    ``work``: scratch of at least ``tree_work_size(nodes, omega, block, S, prune < inf)``
    doubles for the node buffers and the per-harmonic arrays (a smaller one is replaced by
    a fresh array), its contents overwritten. Returns the number of (node, harmonic) pairs
    evaluated (the DC harmonic aside), each counted once for all stiffnesses.
    """
    nn = radius.size
    nf = omega.size
    ns = stiffness.size
    nseg = out_seg.shape[0] if out_seg.shape[1] > 0 else 0
    first = 0
    if nf > 0 and omega[0] == 0.0:
        # Poiseuille: the same at every stiffness
        no_seg = np.empty((0, nf, 4), dtype=np.complex128)
        for s in range(ns):
            _tree_dc(radius, len_a, len_v, mu, child_a, child_b, slot[s], out_node[s],
                     out_seg[s] if s < nseg else no_seg, 0)
        first = 1
    # Frequency-independent factors per node: g = g0 phi, kappa = omega l/(c0 phi).
    g0 = np.empty((ns, nn))
    fa = np.empty((ns, nn))
    fv = np.empty((ns, nn))
    wfac = np.empty(nn)
    fmin = np.empty(nn)
    for i in range(nn):
        area = math.pi * radius[i] ** 2
        for s in range(ns):
            comp = 1.5 * area / stiffness[s]
            g0[s, i] = math.sqrt(comp * area / rho)
            c0 = math.sqrt(area / (comp * rho))
            fa[s, i] = len_a[i] / c0
            fv[s, i] = len_v[i] / c0
        wfac[i] = radius[i] * math.sqrt(rho / mu[i])
        # the least damped segment at the least damped stiffness: a node skipped at it is
        # skipped at every stiffness
        fmin[i] = min(fa[0, i], fv[0, i])
        for s in range(1, ns):
            fmin[i] = min(fmin[i], fa[s, i], fv[s, i])
    pruning = prune < np.inf
    need = np.ones(nn, dtype=np.bool_)
    depth = np.empty(nn)
    own = np.empty(nn)
    w1 = np.empty(1)
    pr1 = np.empty(1)
    pi1 = np.empty(1)
    nb = _block_length(nf - first, block)
    # Node buffers (real/imaginary parts of Y11, Y12, Y22) for one block of harmonics, in
    # the caller's scratch (see _node_rows): without pruning, where every node is
    # evaluated in every block before its parent reads it, two generations' rows in turn;
    # with pruning a row per node, zeros first: a skipped node's parent reads a closed end
    # until its first evaluation.
    width, half, rows = _node_rows(gen_start, nb, pruning)
    row = np.empty(nn, dtype=np.int64)
    for g in range(gen_start.size - 1):
        for i in range(gen_start[g], gen_start[g + 1]):
            row[i] = (g % 2) * half + (i - gen_start[g]) if half > 0 else i
    size = ns * rows * nb
    lanes = 6 * size
    if work.size < lanes + _lanes_size(nb, width):
        work = np.empty(lanes + _lanes_size(nb, width))
    if pruning:
        work[:6 * size] = 0.0
    all11r = work[0:size].reshape((ns, rows, nb))
    all11i = work[size:2 * size].reshape((ns, rows, nb))
    all12r = work[2 * size:3 * size].reshape((ns, rows, nb))
    all12i = work[3 * size:4 * size].reshape((ns, rows, nb))
    all22r = work[4 * size:5 * size].reshape((ns, rows, nb))
    all22i = work[5 * size:6 * size].reshape((ns, rows, nb))
    # the per-harmonic arrays, apart (see _lanes_size); a generation's Womersley factors,
    # which all stiffnesses share
    at = lanes + LANE_GAP
    sq = work[at:at + nb]
    at += nb + LANE_GAP
    om = work[at:at + nb]
    at += nb + LANE_GAP
    seg_tmp = work[at:at + 8 * nb].reshape((8, nb))
    at += 8 * nb + LANE_GAP
    gphr = work[at:at + width * nb].reshape((width, nb))
    at += width * nb + LANE_GAP
    gphi = work[at:at + width * nb].reshape((width, nb))
    at += width * nb + LANE_GAP
    flat_w = work[at:at + width * nb]
    at += width * nb + LANE_GAP
    flat_re = work[at:at + width * nb]
    at += width * nb + LANE_GAP
    flat_im = work[at:at + width * nb]
    regions = 3 if method == 0 else tab_re.shape[0]
    bounds = np.empty((width, regions + 3), dtype=np.int64)
    starts = np.empty((2, regions + 1), dtype=np.int64)
    evaluated = 0
    for j0 in range(first, nf, nb):
        n = min(nb, nf - j0)
        for jj in range(n):
            om[jj] = omega[j0 + jj]
            sq[jj] = math.sqrt(om[jj])
        if pruning:
            _block_needs(om[0], wfac, fmin, child_a, child_b, prune, method, tab_re, tab_im,
                         need, depth, own, w1, pr1, pi1)
        for g in range(gen_start.size - 2, -1, -1):  # generations, the last first
            g_first = gen_start[g]
            _phi_generation(wfac, sq, n, g_first, gen_start[g + 1], need, method, tab_re,
                            tab_im, bounds, starts, flat_w, flat_re, flat_im, gphr, gphi)
            for s in range(ns):
                b11r = all11r[s]
                b11i = all11i[s]
                b12r = all12r[s]
                b12i = all12i[s]
                b22r = all22r[s]
                b22i = all22i[s]
                for i in range(gen_start[g + 1] - 1, g_first - 1, -1):
                    if not need[i]:
                        continue
                    p = i - g_first
                    if s == 0:
                        evaluated += n
                    g0i = g0[s, i]
                    fai = fa[s, i]
                    fvi = fv[s, i]
                    ri = row[i]
                    ca = row[child_a[i]] if child_a[i] >= 0 else -1
                    cb = row[child_b[i]] if child_b[i] >= 0 else -1
                    for jj in range(n):
                        pr = gphr[p, jj]
                        pim = gphi[p, jj]
                        ir, ii = _recip(pr, pim)
                        gr = g0i * pr  # g = g0 phi, the same for both segments (Q20)
                        gi = g0i * pim
                        dr = gr * gr - gi * gi  # det of a segment = g^2
                        di = 2.0 * gr * gi
                        # Arterial segment.
                        f = om[jj] * fai
                        ur, ui, vr, vi = _segment_unit(f * ir, f * ii)
                        a11r = gr * ur - gi * ui
                        a11i = gr * ui + gi * ur
                        a12r = gr * vr - gi * vi
                        a12i = gr * vi + gi * vr
                        # Venous segment.
                        f = om[jj] * fvi
                        ur, ui, vr, vi = _segment_unit(f * ir, f * ii)
                        v11r = gr * ur - gi * ui
                        v11i = gr * ui + gi * ur
                        v12r = gr * vr - gi * vi
                        v12i = gr * vi + gi * vr
                        if ca < 0:
                            # Terminal node: S(Y_A, Y_V).
                            t11r, t11i = a11r, a11i
                            t12r, t12i = a12r, a12i
                            t22r, t22i = a11r, a11i
                            tdr, tdi = dr, di
                        else:
                            # S(Y_A, Y_children): den = A22 + C11.
                            c11r = b11r[ca, jj] + b11r[cb, jj]
                            c11i = b11i[ca, jj] + b11i[cb, jj]
                            c12r = b12r[ca, jj] + b12r[cb, jj]
                            c12i = b12i[ca, jj] + b12i[cb, jj]
                            c22r = b22r[ca, jj] + b22r[cb, jj]
                            c22i = b22i[ca, jj] + b22i[cb, jj]
                            xr, xi = _recip(a11r + c11r, a11i + c11i)
                            # t11 = (D_A + A11 C11)/den
                            nr = dr + a11r * c11r - a11i * c11i
                            ni = di + a11r * c11i + a11i * c11r
                            t11r = nr * xr - ni * xi
                            t11i = nr * xi + ni * xr
                            # t12 = -A12 C12/den
                            nr = -(a12r * c12r - a12i * c12i)
                            ni = -(a12r * c12i + a12i * c12r)
                            t12r = nr * xr - ni * xi
                            t12i = nr * xi + ni * xr
                            # t22 = (D_C + A22 C22)/den, D_C = C11 C22 - C12^2
                            nr = (c11r * c22r - c11i * c22i) - (c12r * c12r - c12i * c12i) + (
                                a11r * c22r - a11i * c22i)
                            ni = (c11r * c22i + c11i * c22r) - 2.0 * c12r * c12i + (
                                a11r * c22i + a11i * c22r)
                            t22r = nr * xr - ni * xi
                            t22i = nr * xi + ni * xr
                            tdr = (t11r * t22r - t11i * t22i) - (t12r * t12r - t12i * t12i)
                            tdi = (t11r * t22i + t11i * t22r) - 2.0 * t12r * t12i
                        # S(T, Y_V): den = T22 + V11.
                        xr, xi = _recip(t22r + v11r, t22i + v11i)
                        nr = tdr + t11r * v11r - t11i * v11i
                        ni = tdi + t11r * v11i + t11i * v11r
                        s11r = nr * xr - ni * xi
                        s11i = nr * xi + ni * xr
                        nr = -(t12r * v12r - t12i * v12i)
                        ni = -(t12r * v12i + t12i * v12r)
                        s12r = nr * xr - ni * xi
                        s12i = nr * xi + ni * xr
                        nr = dr + t22r * v11r - t22i * v11i
                        ni = di + t22r * v11i + t22i * v11r
                        s22r = nr * xr - ni * xi
                        s22i = nr * xi + ni * xr
                        b11r[ri, jj] = s11r
                        b11i[ri, jj] = s11i
                        b12r[ri, jj] = s12r
                        b12i[ri, jj] = s12i
                        b22r[ri, jj] = s22r
                        b22i[ri, jj] = s22i
                    k = slot[s, i]
                    if k >= 0:  # unsigned harmonics: no wraparound tests (see _phi_run)
                        for jj in range(np.uint64(n)):
                            jo = np.uint64(j0) + jj
                            out_node[s, k, jo, 0] = complex(b11r[ri, jj], b11i[ri, jj])
                            out_node[s, k, jo, 1] = complex(b12r[ri, jj], b12i[ri, jj])
                            out_node[s, k, jo, 2] = complex(b22r[ri, jj], b22i[ri, jj])
                        if s < nseg:
                            _segments_into(om, n, gphr, gphi, p, g0i, fai, fvi, out_seg[s],
                                           k, j0, seg_tmp)
    return evaluated


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _segments_into(om, n, phr, phi, p, g0i, fai, fvi, out_seg, i, j0, tmp):
    # Recompute the node's segment admittances for the distal march (into slot i): in
    # real arithmetic into ``tmp`` (8, >= n), a loop LLVM vectorises, then into out_seg;
    # the Womersley factors are row p of phr and phi.
    for jj in range(n):
        pr = phr[p, jj]
        pim = phi[p, jj]
        ir, ii = _recip(pr, pim)
        gr = g0i * pr
        gi = g0i * pim
        f = om[jj] * fai
        ur, ui, vr, vi = _segment_unit(f * ir, f * ii)
        tmp[0, jj] = gr * ur - gi * ui
        tmp[1, jj] = gr * ui + gi * ur
        tmp[2, jj] = gr * vr - gi * vi
        tmp[3, jj] = gr * vi + gi * vr
        f = om[jj] * fvi
        ur, ui, vr, vi = _segment_unit(f * ir, f * ii)
        tmp[4, jj] = gr * ur - gi * ui
        tmp[5, jj] = gr * ui + gi * ur
        tmp[6, jj] = gr * vr - gi * vi
        tmp[7, jj] = gr * vi + gi * vr
    for jj in range(np.uint64(n)):  # unsigned: no wraparound tests (see _phi_run)
        jo = np.uint64(j0) + jj
        for q in range(4):
            out_seg[i, jo, q] = complex(tmp[2 * q, jj], tmp[2 * q + 1, jj])


# --------------------------------------------------------------------------------------
# Public tree functions
# --------------------------------------------------------------------------------------


def tree_frequencies(settings: Settings, n_samples: int | None = None,
                     period_s: float = PERIOD_S) -> NDArray[np.float64]:
    """Angular frequencies at which the structured tree is evaluated (numerics §4.5, Q1).

    Parameters
    ----------
    settings : Settings
        ``tree_omega = 'nondimensional'``: ``2 pi j / 8.5`` (the nondimensional harmonics,
        used as rad/s by the reference); ``'physical'``: ``2 pi j / 0.85`` rad/s.
    n_samples : int, optional
        Samples per period of the series the tree acts on; harmonics ``j = 0..n/2``.
        Default ``settings.steps_per_period``.
    period_s : float
        Cardiac period (default the model's 0.85 s). [s]

    Returns
    -------
    ndarray, (n_samples/2 + 1,)
        Angular frequency actually used in the tree formulas. [rad/s]
    """
    n = settings.steps_per_period if n_samples is None else int(n_samples)
    if n < 2 or n % 2:
        raise ValueError(f"n_samples = {n} must be an even number >= 2")
    period = (SCALES.period_nd(period_s) if settings.tree_omega == "nondimensional"
              else period_s)
    return 2.0 * np.pi * np.arange(n // 2 + 1) / period


def _tree_stiffness(params: ModelParameters, stiffness: float | None) -> float:
    k = params.K_ST if stiffness is None else stiffness
    try:
        k = float(k)
    except (TypeError, ValueError):
        raise ParameterError(f"stiffness = {k!r} is not a number") from None
    if not (math.isfinite(k) and k > 0):
        raise ParameterError(f"stiffness = {k!r} dyn/cm^2 must be finite and positive")
    return k


def _stored_nodes(nodes: TreeNodes, store: str) -> np.ndarray:
    """Indices of the nodes whose admittances are kept: 'root', 'pathways' or 'all'."""
    if store == "root":
        return np.zeros(1, dtype=np.int64)
    if store == "pathways":  # the nodes (j, 0) and (0, j), ascending
        return np.flatnonzero((nodes.n == 0) | (nodes.m == 0))
    if store == "all":
        return np.arange(nodes.count, dtype=np.int64)
    raise ValueError(f"store = {store!r} must be 'root', 'pathways' or 'all'")


def _tree_setup(root_radius, params, settings, stiffness, blood):
    """A tree's checked inputs: (nodes, their viscosities, the wall stiffness)."""
    if not isinstance(params, ModelParameters):
        raise TypeError(f"params must be ModelParameters, not {type(params).__name__}")
    for name in ("lrr_A", "lrr_V"):
        check_physical(name, float(getattr(params, name)))
    k = _tree_stiffness(params, stiffness)
    nodes = tree_nodes(float(root_radius), params.alpha, params.beta, params.r_min)
    return nodes, settings_viscosity(nodes.radius, settings, blood), k


def _evaluate(root_radius, params, settings, omega, stiffness, store, blood, prune=True,
              setup=None, workspace=None):
    # setup: _tree_setup's result, where the caller evaluates the same tree more than once;
    # workspace: a Workspace whose scratch the kernel uses (a fresh one otherwise)
    settings = resolve(settings)
    nodes, mu, k = setup or _tree_setup(root_radius, params, settings, stiffness, blood)
    [(stored, out_node, out_seg)], evaluated = _evaluate_at(
        root_radius, params, settings, omega, nodes, mu, [(k, store)], blood, prune,
        workspace)
    return nodes, stored, out_node, out_seg, evaluated


def _evaluate_at(root_radius, params, settings, omega, nodes, mu, cases, blood, prune,
                 workspace):
    """One kernel pass over a tree for several (stiffness, store) ``cases``: a list of
    (stored nodes, their admittances, their segments), a case each, and the pairs
    evaluated."""
    nf = omega.size
    ns = len(cases)
    # the cases that keep segments first: the kernel stores them for s < out_seg.shape[0]
    order = sorted(range(ns), key=lambda c: cases[c][1] == "root")
    stored = [_stored_nodes(nodes, cases[c][1]) for c in order]
    width = max(st.size for st in stored)
    for c, st in zip(order, stored, strict=True):
        if cases[c][1] != "root" and st.size * nf > MAX_STORED_VALUES:
            raise ParameterError(
                f"a tree of {nodes.count} nodes at {nf} harmonics is too large to store node "
                f"by node; check alpha = {params.alpha:g}, beta = {params.beta:g}, "
                f"r_min = {params.r_min:g}")
    slot = np.full((ns, nodes.count), -1, dtype=np.int64)
    for s, st in enumerate(stored):
        slot[s, st] = np.arange(st.size)
    n_seg = sum(cases[c][1] != "root" for c in order)
    out_node = np.empty((ns, width, nf, 3), dtype=complex)
    out_seg = np.empty((n_seg, width, nf, 4), dtype=complex)
    tab_re, tab_im = _phi_tables(settings.womersley)
    # Pruning keeps the root's admittance only: stored inner nodes need their whole subtree.
    exponent = (TREE_PRUNE_EXPONENT if prune and all(store == "root" for _, store in cases)
                else np.inf)
    gen_start = nodes.generation_start
    size = _work_size(gen_start, omega, TREE_BLOCK, ns, exponent < np.inf)
    work = np.empty(size) if workspace is None else workspace.array("tree", (size,))
    stiffness = np.array([cases[c][0] for c in order], dtype=np.float64)
    evaluated = _tree_kernel(
        omega, nodes.radius, params.lrr_A * nodes.radius, params.lrr_V * nodes.radius, mu,
        stiffness, nodes.child_alpha, nodes.child_beta, gen_start, blood.rho,
        _method_code(settings.womersley), tab_re, tab_im, TREE_BLOCK, exponent, slot,
        out_node, out_seg, work)
    results = [None] * ns
    for s, c in enumerate(order):
        node = out_node[s, :stored[s].size]
        if not np.all(np.isfinite(node)):
            raise FloatingPointError(
                f"non-finite structured-tree admittance for root radius {root_radius:g} cm "
                f"and parameters {params.as_dict()}")
        seg = out_seg[s, :stored[s].size] if s < n_seg else out_seg[:0, 0]
        results[c] = (stored[s], node, seg)
    return results, evaluated


def _as_matrix(y3: np.ndarray) -> np.ndarray:
    out = np.empty(y3.shape[:-1] + (2, 2), dtype=complex)
    out[..., 0, 0] = y3[..., 0]
    out[..., 0, 1] = out[..., 1, 0] = y3[..., 1]
    out[..., 1, 1] = y3[..., 2]
    return out


def grand_admittance(
    root_radius: float,
    params: ModelParameters,
    settings: Settings | str | None = None,
    *,
    stiffness: float | None = None,
    n_samples: int | None = None,
    blood: Blood = DEFAULT_BLOOD,
    period_s: float = PERIOD_S,
    workspace: Workspace | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """Grand admittance of the joined arterial/venous structured tree at each harmonic.

    Parameters
    ----------
    root_radius : float
        Radius of the terminal artery the tree hangs from; the venous tree has the same
        root radius (Q20). [cm]
    params : ModelParameters
        Uses ``alpha``, ``beta``, ``lrr_A``, ``lrr_V``, ``r_min`` and ``K_ST``.
    settings : Settings, preset name or None
        ``tree_omega`` (Q1), ``viscosity_exp_coeff`` (Q7), ``viscosity_constants`` and
        ``womersley`` (Q8); ``steps_per_period`` sets the number of harmonics.
    stiffness : float, optional
        Wall stiffness Eh/r0 of both trees, overriding ``params.K_ST``. [dyn/cm^2]
    n_samples : int, optional
        Samples per period (default ``settings.steps_per_period``): harmonics 0..n/2.
    blood : Blood
        Density and large-vessel viscosity.
    period_s : float
        Cardiac period (:func:`tree_frequencies`). [s]
    workspace : Workspace, optional
        Scratch to evaluate the tree in, reused from one call to the next (one per thread);
        the results are the same without it, only slower where many trees are evaluated.

    Returns
    -------
    omega_rad_s : ndarray, (n/2 + 1,)
        Angular frequency at which the tree was evaluated (see ``tree_omega``). [rad/s]
    Y : ndarray of complex, (n/2 + 1, 2, 2)
        ``[Q_art; Q_ven] = Y [P_art; P_ven]``, flows into the tree at its arterial and
        venous roots; symmetric. [cm^3/s per dyn/cm^2]

    Raises
    ------
    ParameterError
        For impossible parameters, ``r_min >= root_radius`` or an absurdly large tree.

    Notes
    -----
    For node (n, m) with segments :math:`Y_A`, :math:`Y_V` (:func:`segment_admittance`)
    and series connection :math:`S`,
    :math:`Y(n,m) = S(S(Y_A, Y(n+1,m) + Y(n,m+1)), Y_V)`, or :math:`S(Y_A, Y_V)` when its
    radius is below ``r_min`` (numerics §4.6). Nodes whose reflections reach the root
    damped by more than ``exp(-TREE_PRUNE_EXPONENT)`` are skipped: ``Y`` is the whole
    tree's to ~1e-15 of its largest entry (entries far below that, the transfer admittance
    at the highest harmonics, only to that absolute accuracy). Nondimensional values (as in
    the reference's files) are ``Y / SCALES.admittance``.

    Examples
    --------
    >>> from model import preset, validate
    >>> omega, Y = grand_admittance(0.829, validate({}), preset("reference"))
    >>> Y.shape, round(float(Y[0, 0, 0].real / SCALES.admittance), 8)
    ((4097, 2, 2), 0.23260002)
    """
    settings = resolve(settings)
    omega = tree_frequencies(settings, n_samples, period_s)
    _, _, out_node, _, _ = _evaluate(root_radius, params, settings, omega, stiffness, "root",
                                  blood, workspace=workspace)
    return omega, _as_matrix(out_node[0])


@dataclass(frozen=True, slots=True)
class NodeAdmittances:
    """Admittances of the stored nodes of a tree and of their two segments (dimensional).

    Attributes
    ----------
    nodes : TreeNodes
        The whole tree.
    omega : ndarray, (F,)
        Angular frequencies. [rad/s]
    stored : ndarray of int, (K,)
        Indices into ``nodes`` of the stored nodes, ascending (all N nodes, or those of the
        alpha and beta pathways).
    packed_node : ndarray of complex, (K, F, 3)
        ``(Y11, Y12, Y22)`` of the subtree rooted at each stored node (symmetric, Y21 = Y12),
        as the tree kernel writes them. [cm^3/s per dyn/cm^2]
    packed_segments : ndarray of complex, (K, F, 4)
        ``(YA11, YA12, YV11, YV12)`` of the node's own arterial and venous segments
        (each symmetric with equal diagonal). [cm^3/s per dyn/cm^2]

    Notes
    -----
    :attr:`node`, :attr:`arterial` and :attr:`venous` give the same values as full 2 x 2
    matrices, built on each access; the distal march reads the packed arrays.
    """

    nodes: TreeNodes
    omega: np.ndarray
    stored: np.ndarray
    packed_node: np.ndarray
    packed_segments: np.ndarray

    @property
    def node(self) -> np.ndarray:
        """(K, F, 2, 2) grand admittance of the subtree rooted at each stored node."""
        return _as_matrix(self.packed_node)

    @property
    def arterial(self) -> np.ndarray:
        """(K, F, 2, 2) admittance of each stored node's arterial segment."""
        seg = self.packed_segments
        return _as_matrix(np.stack([seg[..., 0], seg[..., 1], seg[..., 0]], axis=-1))

    @property
    def venous(self) -> np.ndarray:
        """(K, F, 2, 2) admittance of each stored node's venous segment."""
        seg = self.packed_segments
        return _as_matrix(np.stack([seg[..., 2], seg[..., 3], seg[..., 2]], axis=-1))

    def position(self, indices: ArrayLike) -> np.ndarray:
        """Positions in the stored arrays of the given node indices (KeyError if absent)."""
        idx = np.asarray(indices, dtype=np.int64)
        pos = np.searchsorted(self.stored, idx)
        pos = np.minimum(pos, self.stored.size - 1)
        if not np.array_equal(self.stored[pos], idx):
            raise KeyError(f"nodes {sorted(set(idx.tolist()) - set(self.stored.tolist()))} "
                           "are not stored")
        return pos


def node_admittances(
    root_radius: float,
    params: ModelParameters,
    settings: Settings | str | None = None,
    *,
    stiffness: float | None = None,
    n_samples: int | None = None,
    blood: Blood = DEFAULT_BLOOD,
    store: str = "all",
    period_s: float = PERIOD_S,
    workspace: Workspace | None = None,
) -> NodeAdmittances:
    """Admittances of the nodes and segments of a tree (for marching down pathways).

    Same parameters as :func:`grand_admittance` (``workspace`` included), and ``store``:
    ``'all'`` nodes, or only
    the ``'pathways'`` (the alpha and beta pathways, all a march needs; the whole tree is
    still evaluated, only less is kept). ``node[0]`` (the root) equals ``Y`` of the whole
    tree (:func:`grand_admittance` skips nodes, to within rounding).

    Returns
    -------
    NodeAdmittances
    """
    if store not in ("all", "pathways"):
        raise ValueError(f"store = {store!r} must be 'all' or 'pathways'")
    settings = resolve(settings)
    omega = tree_frequencies(settings, n_samples, period_s)
    nodes, stored, out_node, out_seg, _ = _evaluate(root_radius, params, settings, omega,
                                                    stiffness, store, blood,
                                                    workspace=workspace)
    return NodeAdmittances(nodes, omega, stored, out_node, out_seg)


def pathways_and_grand_admittance(
    root_radius: float,
    params: ModelParameters,
    settings: Settings | str | None = None,
    *,
    stiffness: float,
    n_samples: int | None = None,
    blood: Blood = DEFAULT_BLOOD,
    period_s: float = PERIOD_S,
    workspace: Workspace | None = None,
) -> tuple[NodeAdmittances, NDArray[np.complex128]]:
    """A tree's pathway admittances at ``stiffness`` and its grand admittance at
    ``params.K_ST``, in one pass (for the reference preset, whose distal march takes K_V,
    Q19, where the network's trees take K_ST).

    The same as :func:`node_admittances` with ``stiffness`` and ``store='pathways'``, bit
    for bit, and :func:`grand_admittance`, to rounding (no node is skipped here, where that
    skips those whose reflections no longer reach the root); the tree's set-up and its
    Womersley factors, which the stiffness does not change, are shared. Parameters as for
    :func:`node_admittances`.

    Returns
    -------
    pathways : NodeAdmittances
    Y : ndarray of complex, (n/2 + 1, 2, 2)
    """
    settings = resolve(settings)
    omega = tree_frequencies(settings, n_samples, period_s)
    nodes, mu, k = _tree_setup(root_radius, params, settings, stiffness, blood)
    cases = [(k, "pathways"), (_tree_stiffness(params, None), "root")]
    ((stored, node, seg), (_, root, _)), _ = _evaluate_at(
        root_radius, params, settings, omega, nodes, mu, cases, blood, False, workspace)
    return NodeAdmittances(nodes, omega, stored, node, seg), _as_matrix(root[0])


def impulse_response(
    root_radius: float,
    params: ModelParameters,
    settings: Settings | str | None = None,
    *,
    stiffness: float | None = None,
    blood: Blood = DEFAULT_BLOOD,
    period_s: float = PERIOD_S,
    workspace: Workspace | None = None,
) -> NDArray[np.float64]:
    """Nondimensional impulse responses of the tree over one period (numerics §4.7).

    Parameters
    ----------
    root_radius, params, settings, stiffness, blood, period_s, workspace
        As for :func:`grand_admittance`; ``blood`` also sets the admittance scale.

    Returns
    -------
    ndarray, (4, N_t)
        ``(y11, y12, y21, y22)[m]`` at nondimensional times ``m k``, ``k = 8.5/N_t``:
        ``y = (N_t/8.5) irfft(Y_nd, N_t)`` so that ``k sum(y) = Y_nd(0)``; the solver
        convolves them with nondimensional pressures. [-]

    Notes
    -----
    The period is the nondimensional 8.5 whatever ``tree_omega`` says: the solver is
    nondimensional, only the frequencies fed into the tree formulas change (Q1). The
    harmonics below ``WHOLE_HARMONICS`` are evaluated on the whole tree, those above it
    pruned (numerics §4.6).
    """
    return _impulse_and_pathways(root_radius, params, settings, stiffness, blood, period_s,
                                 keep=False, workspace=workspace)[0]


def impulse_response_and_pathways(
    root_radius: float,
    params: ModelParameters,
    settings: Settings | str | None = None,
    *,
    stiffness: float | None = None,
    blood: Blood = DEFAULT_BLOOD,
    period_s: float = PERIOD_S,
    workspace: Workspace | None = None,
) -> tuple[NDArray[np.float64], NodeAdmittances]:
    """:func:`impulse_response` and, from the same evaluation, the pathway admittances.

    The pathways are those of :func:`node_admittances` with ``store='pathways'`` and
    ``n_samples = 2 (WHOLE_HARMONICS - 1)`` (512), bit for bit, and the impulse responses
    are :func:`impulse_response`'s, bit for bit: the harmonics below ``WHOLE_HARMONICS``
    are evaluated on the whole tree either way. This saves the distal march a second
    evaluation of the tree where its stiffness is the network's (``K_ST``).

    Raises
    ------
    ValueError
        If ``settings.steps_per_period`` gives fewer than ``WHOLE_HARMONICS`` harmonics.
    """
    return _impulse_and_pathways(root_radius, params, settings, stiffness, blood, period_s,
                                 keep=True, workspace=workspace)


def tree_settings(settings: Settings) -> tuple:
    """The settings a tree's admittances depend on (besides the number of harmonics)."""
    return (settings.tree_omega, settings.womersley, settings.viscosity_exp_coeff,
            settings.viscosity_constants)


def _impulse_and_pathways(root_radius, params, settings, stiffness, blood, period_s, keep,
                          workspace=None):
    settings = resolve(settings)
    n_t = settings.steps_per_period
    omega = tree_frequencies(settings, n_t, period_s)
    split = min(WHOLE_HARMONICS, omega.size)
    if keep and split < WHOLE_HARMONICS:
        raise ValueError(f"steps_per_period = {n_t} gives {omega.size} harmonics, fewer than "
                         f"the {WHOLE_HARMONICS} of the pathway admittances")
    setup = _tree_setup(root_radius, params, settings, stiffness, blood)
    workspace = Workspace() if workspace is None else workspace  # for both calls
    nodes, stored, low, seg, _ = _evaluate(root_radius, params, settings, omega[:split],
                                           stiffness, "pathways" if keep else "root", blood,
                                           prune=False, setup=setup, workspace=workspace)
    root = low[0]  # node 0 is stored first either way
    if split < omega.size:
        _, _, high, _, _ = _evaluate(root_radius, params, settings, omega[split:], stiffness,
                                     "root", blood, setup=setup, workspace=workspace)
        root = np.concatenate([root, high[0]])
    Y = _as_matrix(root)
    scales = SCALES if blood == SCALES.blood else Scales(blood=blood)
    y_nd = Y / scales.admittance
    factor = n_t / scales.period_nd(period_s)
    comps = (y_nd[:, 0, 0], y_nd[:, 0, 1], y_nd[:, 1, 0], y_nd[:, 1, 1])
    y = np.stack([factor * np.fft.irfft(c, n=n_t) for c in comps])
    paths = NodeAdmittances(nodes, omega[:split], stored, low, seg) if keep else None
    return y, paths
