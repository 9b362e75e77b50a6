"""Numba kernels of the 1D network solver (numerics §2-3).

All functions take arrays and scalars only, allocate nothing inside the time loop and do no
I/O. The state of all vessels lives in flat arrays: nodes of vessel v are
``A[noff[v] : noff[v] + N[v] + 1]`` and its half points ``Ah[hoff[v] : hoff[v] + N[v]]``.

Everything is nondimensional (numerics §1.2). The pressure law is linear in sqrt(A/A0),
``P = fr (sqrt(A/A0) - 1)``; untapered vessels have one A0 and one fr each.

The Newton systems of the reference formulation (18 unknowns per junction, 8 per terminal
pair) contain linear equations that give the boundary values at n+1 and n+1/2 explicitly
in terms of the ghost half-point values. They are eliminated exactly, leaving 6 unknowns per
junction and 4 per terminal pair: the same root, found with a fraction of the work. The
Newton steps of these are solved by elimination too (their Jacobians are sparse: the
pressure and half-step rows give some unknowns in terms of others), leaving one 1 x 1 pair
per junction and one 2 x 2 system per terminal pair instead of dense Gaussian elimination.

The kernels use numba's numpy error model (no exception checks on division), so that the
loops over the nodes of a vessel vectorise; non-finite states are detected explicitly. They
allow fused multiply-adds, reciprocal multiplication and no signed-zero care (``FAST``; no
reassociation, no NaN or inf assumptions): the last bits change, the reference output is
still matched to 1.4e-7 mmHg, and a step is ~15 % cheaper.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .errors import (  # noqa: F401  (the codes written into err[0], re-exported)
    ERR_CFL,
    ERR_JUNCTION,
    ERR_MATCHING,
    ERR_NAN,
    ERR_NONE,
    ERROR_CAUSES,
)

#: Floating-point freedoms of all kernels (see the module docstring).
FAST = {"contract", "arcp", "nsz"}

#: Newton iterations before a solve is declared failed.
NEWTON_MAXIT = 60


# ------------------------------------------------------------------------ damped Newton
# The junction and matching solves share one iteration (numerics §3.7): evaluate the
# residual f(x); stop when |f|_1 <= tol or the last step was below tol; if the residual did
# not fall, halve the step back from the previous iterate (backtracking); otherwise take a
# new Newton step dx, halved until the ghost areas stay positive. Each solve writes its
# residual and Newton step; these two helpers are the rest of the iteration.


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _newton_backtrack(x, xo, dx, n, it, fsum, fprev, lam):
    """After a residual |f|_1 = fsum that is not converged: -1 (fail), 1 (backtracked: x
    is reset to xo + lam dx with the returned lam halved, evaluate again) or 0 (the
    residual fell: take a new Newton step). Returns (code, lam)."""
    if it == NEWTON_MAXIT - 1:
        return -1, lam
    if not (fsum < fprev):
        # backtracking: the full Newton step did not reduce the residual
        if it == 0 or lam < 1e-4:
            return -1, lam
        lam *= 0.5
        for r in range(n):
            x[r] = xo[r] + lam * dx[r]
        return 1, lam
    return 0, lam


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _newton_update(x, xo, dx, n, first_area, n_areas, tol):
    """x += lam dx with lam halved until the areas x[first_area + 2 i] (i < n_areas) stay
    positive; xo keeps the iterate before. Returns (ok, converged on the step size, lam)."""
    lam = 1.0
    while lam > 1e-6:
        positive = True
        for i in range(n_areas):
            if x[first_area + 2 * i] + lam * dx[first_area + 2 * i] <= 0.0:
                positive = False
        if positive:
            break
        lam *= 0.5
    dsum = 0.0
    for r in range(n):
        xo[r] = x[r]
        x[r] += lam * dx[r]
        dsum += abs(lam * dx[r])
    ok = dsum < 1e300
    for i in range(n_areas):
        if x[first_area + 2 * i] <= 0.0:
            ok = False
    return ok, dsum <= tol, lam


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _p(A, A0s, fr):
    """Pressure P(A); A0s = sqrt(A0)."""
    return fr * (np.sqrt(A) / A0s - 1.0)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _dp(A, A0s, fr):
    return fr / (2.0 * np.sqrt(A) * A0s)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _b(A, A0, A0s, fr, fr2):
    """B(A) = fr/(3 Fr^2) (A^{3/2}/sqrt(A0) - A0)."""
    return fr / (3.0 * fr2) * (A * np.sqrt(A) / A0s - A0)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _db(A, A0s, fr, fr2):
    return fr * np.sqrt(A) / (A0s * 2.0 * fr2)


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _ghost_side(qg, ag, qb, ab, qh, r2h, s2h, A0, A0s, fr, th, sgn, kappa, fr2, fric, gf):
    """Boundary values at n+1 from the ghost state (qg, ag) by the LW corrector.

    sgn = +1 for a right end (x = L, ghost at x_{N+1/2}), -1 for a left end (x = 0).
    Returns q1, a1 and the derivatives dq1/dqg, dq1/dag, da1/dqg."""
    r2g = gf * qg * qg / ag + _b(ag, A0, A0s, fr, fr2)
    s2g = fric * qg / ag
    q1 = qb - sgn * th * (r2g - r2h) + kappa * (s2g + s2h)
    a1 = ab - sgn * th * (qg - qh)
    dq1_dq = -sgn * th * (2.0 * gf * qg / ag) + kappa * fric / ag
    dq1_da = (-sgn * th * (-gf * qg * qg / (ag * ag) + _db(ag, A0s, fr, fr2))
              - kappa * fric * qg / (ag * ag))
    return q1, a1, dq1_dq, dq1_da, -sgn * th


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _junction_step(f0, f1, f2, f3, f4, f5, dpph, dpp1, s1, s2, e1, e2, gqp, gap, gq1, ga1,
                   gq2, ga2):
    """Newton step J dx = -f of a junction by elimination: rows 2-5 give the daughters'
    ghost areas from the parent's (dx3, dx5 from dx1) and their ghost flows from the
    parent's (dx2, dx4 from dx0); then row 0 holds dx0 alone and row 1 dx1."""
    d0 = (-f0 + 0.5 * (f4 / e1 + f5 / e2)) / (0.5 - 0.5 * dpp1 * (1.0 / e1 + 1.0 / e2))
    d2 = (f4 + dpp1 * d0) / e1
    d4 = (f5 + dpp1 * d0) / e2
    d1 = ((-f1 - gqp * d0 + gq1 * d2 + gq2 * d4 + ga1 * f2 / s1 + ga2 * f3 / s2)
          / (gap - dpph * (ga1 / s1 + ga2 / s2)))
    return d0, d1, d2, (f2 + dpph * d1) / s1, d4, (f3 + dpph * d1) / s2


@njit(cache=True, error_model="numpy", fastmath=FAST)
def junction_solve(p, d1, d2, A, Q, An, Qn, Ah, Qh, R2h, S2h, noff, hoff, N,
                   A0v, A0sv, frv, thv, kappa, fr2, fric, gf, tol, f, dx, x, xo):
    """Bifurcation at the parent's x = L and the daughters' x = 0 (numerics §3.3).

    Unknowns x = (Qg, Ag) of parent, daughter 1, daughter 2 at the ghost half points,
    time n+1/2. Conservation of flow and continuity of static pressure at n+1/2 and n+1.
    ``x`` holds the initial guess on entry (the previous step's ghosts) and the converged
    ghosts on exit. Writes the n+1 boundary values into An, Qn. Returns the Newton
    iteration count, or -1.
    """
    ib0 = noff[p] + N[p]
    ih0 = hoff[p] + N[p] - 1
    ib1 = noff[d1]
    ib2 = noff[d2]
    ih1 = hoff[d1]
    ih2 = hoff[d2]
    step_converged = False
    fprev = np.inf
    lam = 1.0
    for it in range(NEWTON_MAXIT):
        q1p, a1p, gqp, gap, hqp = _ghost_side(
            x[0], x[1], Q[ib0], A[ib0], Qh[ih0], R2h[ih0], S2h[ih0], A0v[p], A0sv[p],
            frv[p], thv[p], 1.0, kappa, fr2, fric, gf)
        q11, a11, gq1, ga1, hq1 = _ghost_side(
            x[2], x[3], Q[ib1], A[ib1], Qh[ih1], R2h[ih1], S2h[ih1], A0v[d1], A0sv[d1],
            frv[d1], thv[d1], -1.0, kappa, fr2, fric, gf)
        q12, a12, gq2, ga2, hq2 = _ghost_side(
            x[4], x[5], Q[ib2], A[ib2], Qh[ih2], R2h[ih2], S2h[ih2], A0v[d2], A0sv[d2],
            frv[d2], thv[d2], -1.0, kappa, fr2, fric, gf)
        ahp = 0.5 * (x[1] + Ah[ih0])
        ah1 = 0.5 * (x[3] + Ah[ih1])
        ah2 = 0.5 * (x[5] + Ah[ih2])
        pph = _p(ahp, A0sv[p], frv[p])
        pp1 = _p(a1p, A0sv[p], frv[p])
        f[0] = 0.5 * (x[0] + Qh[ih0]) - 0.5 * (x[2] + Qh[ih1]) - 0.5 * (x[4] + Qh[ih2])
        f[1] = q1p - q11 - q12
        f[2] = pph - _p(ah1, A0sv[d1], frv[d1])
        f[3] = pph - _p(ah2, A0sv[d2], frv[d2])
        f[4] = pp1 - _p(a11, A0sv[d1], frv[d1])
        f[5] = pp1 - _p(a12, A0sv[d2], frv[d2])
        fsum = 0.0
        for r in range(6):
            fsum += abs(f[r])
        if not (fsum <= tol or step_converged):
            code, lam = _newton_backtrack(x, xo, dx, 6, it, fsum, fprev, lam)
            if code < 0:
                return -1
            if code > 0:
                continue
            fprev = fsum
            # Newton step by elimination (_junction_step)
            dpph = 0.5 * _dp(ahp, A0sv[p], frv[p])
            dpp1 = _dp(a1p, A0sv[p], frv[p]) * hqp
            s1 = 0.5 * _dp(ah1, A0sv[d1], frv[d1])
            s2 = 0.5 * _dp(ah2, A0sv[d2], frv[d2])
            e1 = _dp(a11, A0sv[d1], frv[d1]) * hq1
            e2 = _dp(a12, A0sv[d2], frv[d2]) * hq2
            dx[0], dx[1], dx[2], dx[3], dx[4], dx[5] = _junction_step(
                f[0], f[1], f[2], f[3], f[4], f[5], dpph, dpp1, s1, s2, e1, e2, gqp, gap,
                gq1, ga1, gq2, ga2)
            # damped step (ghost areas x[1], x[3], x[5] kept positive); when converged on
            # the step size, one more pass evaluates the new iterate
            ok, step_converged, lam = _newton_update(x, xo, dx, 6, 1, 3, tol)
            if not ok:
                return -1
            continue
        Qn[ib0] = q1p
        An[ib0] = a1p
        Qn[ib1] = q11
        An[ib1] = a11
        Qn[ib2] = q12
        An[ib2] = a12
        return it + 1
    return -1


#: Rows of the per-step junction inputs (see :func:`junction_batch`), per side c = 0, 1, 2
#: (parent at x = L, daughter 1, daughter 2 at x = 0): row 6 c + (Q, A at the boundary node,
#: Qh, R2h, S2h, Ah at the adjacent half point).
JB_DYNAMIC = 6
#: Rows of the constant junction data, per side: 4 c + (A0, sqrt(A0), fr, h/k).
JB_STATIC = 4


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _junction_residual(x0, x1, x2, x3, x4, x5, dyn, j, A0s0, fr0, th0, A00, A01, A0s1, fr1,
                       th1, A02, A0s2, fr2_, th2, kappa, fr2, fric, gf, step):
    """Residual of one junction at the ghosts x (see :func:`junction_solve`) and, if
    ``step``, the Newton iterate after it; returns the new x, the boundary values and |f|."""
    q1p, a1p, gqp, gap, hqp = _ghost_side(
        x0, x1, dyn[0, j], dyn[1, j], dyn[2, j], dyn[3, j], dyn[4, j], A00, A0s0, fr0, th0,
        1.0, kappa, fr2, fric, gf)
    q11, a11, gq1, ga1, hq1 = _ghost_side(
        x2, x3, dyn[6, j], dyn[7, j], dyn[8, j], dyn[9, j], dyn[10, j], A01, A0s1, fr1, th1,
        -1.0, kappa, fr2, fric, gf)
    q12, a12, gq2, ga2, hq2 = _ghost_side(
        x4, x5, dyn[12, j], dyn[13, j], dyn[14, j], dyn[15, j], dyn[16, j], A02, A0s2, fr2_,
        th2, -1.0, kappa, fr2, fric, gf)
    ahp = 0.5 * (x1 + dyn[5, j])
    ah1 = 0.5 * (x3 + dyn[11, j])
    ah2 = 0.5 * (x5 + dyn[17, j])
    pph = _p(ahp, A0s0, fr0)
    pp1 = _p(a1p, A0s0, fr0)
    f0 = 0.5 * (x0 + dyn[2, j]) - 0.5 * (x2 + dyn[8, j]) - 0.5 * (x4 + dyn[14, j])
    f1 = q1p - q11 - q12
    f2 = pph - _p(ah1, A0s1, fr1)
    f3 = pph - _p(ah2, A0s2, fr2_)
    f4 = pp1 - _p(a11, A0s1, fr1)
    f5 = pp1 - _p(a12, A0s2, fr2_)
    fsum = abs(f0) + abs(f1) + abs(f2) + abs(f3) + abs(f4) + abs(f5)
    if step:
        # the elimination of junction_solve
        dpph = 0.5 * _dp(ahp, A0s0, fr0)
        dpp1 = _dp(a1p, A0s0, fr0) * hqp
        s1 = 0.5 * _dp(ah1, A0s1, fr1)
        s2 = 0.5 * _dp(ah2, A0s2, fr2_)
        e1 = _dp(a11, A0s1, fr1) * hq1
        e2 = _dp(a12, A0s2, fr2_) * hq2
        d0, d1, d2, d3, d4, d5 = _junction_step(f0, f1, f2, f3, f4, f5, dpph, dpp1, s1, s2,
                                                e1, e2, gqp, gap, gq1, ga1, gq2, ga2)
        x0 += d0
        x1 += d1
        x2 += d2
        x3 += d3
        x4 += d4
        x5 += d5
    return x0, x1, x2, x3, x4, x5, q1p, a1p, q11, a11, q12, a12, fsum


@njit(cache=True, error_model="numpy", fastmath=FAST)
def junction_batch(nj, dyn, sta, kappa, fr2, fric, gf, X, out):
    """Two undamped Newton steps of every junction at once, then the residual.

    The same equations as :func:`junction_solve`, in straight-line code over the junctions
    (no data-dependent branches, so that the solves overlap). ``X`` (6, nj) holds the
    initial guesses and receives the iterates; ``out`` (7, nj) the boundary values q1, a1 of
    the three sides and the residual sum |f|, +inf for a non-positive or non-finite state.
    A junction whose residual is not below the tolerance is left to :func:`junction_solve`."""
    for j in range(nj):
        A00, A0s0, fr0, th0 = sta[0, j], sta[1, j], sta[2, j], sta[3, j]
        A01, A0s1, fr1, th1 = sta[4, j], sta[5, j], sta[6, j], sta[7, j]
        A02, A0s2, fr2_, th2 = sta[8, j], sta[9, j], sta[10, j], sta[11, j]
        x0, x1, x2, x3, x4, x5 = X[0, j], X[1, j], X[2, j], X[3, j], X[4, j], X[5, j]
        x0, x1, x2, x3, x4, x5, _, _, _, _, _, _, _ = _junction_residual(
            x0, x1, x2, x3, x4, x5, dyn, j, A0s0, fr0, th0, A00, A01, A0s1, fr1, th1, A02,
            A0s2, fr2_, th2, kappa, fr2, fric, gf, True)
        x0, x1, x2, x3, x4, x5, _, _, _, _, _, _, _ = _junction_residual(
            x0, x1, x2, x3, x4, x5, dyn, j, A0s0, fr0, th0, A00, A01, A0s1, fr1, th1, A02,
            A0s2, fr2_, th2, kappa, fr2, fric, gf, True)
        _, _, _, _, _, _, q1p, a1p, q11, a11, q12, a12, fsum = _junction_residual(
            x0, x1, x2, x3, x4, x5, dyn, j, A0s0, fr0, th0, A00, A01, A0s1, fr1, th1, A02,
            A0s2, fr2_, th2, kappa, fr2, fric, gf, False)
        X[0, j] = x0
        X[1, j] = x1
        X[2, j] = x2
        X[3, j] = x3
        X[4, j] = x4
        X[5, j] = x5
        out[0, j] = q1p
        out[1, j] = a1p
        out[2, j] = q11
        out[3, j] = a11
        out[4, j] = q12
        out[5, j] = a12
        # NaN (e.g. from a non-positive area) fails the comparisons too
        ok = (x1 > 0.0) & (x3 > 0.0) & (x5 > 0.0) & (a1p > 0.0) & (a11 > 0.0) & (a12 > 0.0)
        out[6, j] = fsum if ok else np.inf


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _matching_step(f0, f1, f2, f3, y11, y12, y21, y22, gqa, gaa, gqv, gav, dpa1, dpv1, dpah,
                   dpvh):
    """Newton step J dx = -f of a ghost-point matching, dx = (dAa, dQa, dAv, dQv), by
    elimination: the half-step rows 2, 3 give the ghost flows from the ghost areas,
    dQ = q0 + q1 dAa + q2 dAv; rows 0, 1 are then a 2 x 2 system in (dAa, dAv)."""
    qa0 = -2.0 * f2
    qa1 = 2.0 * y11 * dpah
    qa2 = 2.0 * y12 * dpvh
    qv0 = -2.0 * f3
    qv1 = 2.0 * y21 * dpah
    qv2 = 2.0 * y22 * dpvh
    c01 = gqa - y11 * dpa1
    c03 = -y12 * dpv1
    c11 = -y21 * dpa1
    c13 = gqv - y22 * dpv1
    m11 = gaa + c01 * qa1 + c03 * qv1
    m12 = c01 * qa2 + c03 * qv2
    m21 = c11 * qa1 + c13 * qv1
    m22 = gav + c11 * qa2 + c13 * qv2
    r1 = -f0 - c01 * qa0 - c03 * qv0
    r2 = -f1 - c11 * qa0 - c13 * qv0
    det = m11 * m22 - m12 * m21
    da = (r1 * m22 - m12 * r2) / det
    dv = (m11 * r2 - m21 * r1) / det
    return da, qa0 + qa1 * da + qa2 * dv, dv, qv0 + qv1 * da + qv2 * dv


@njit(cache=True, error_model="numpy", fastmath=FAST)
def matching_solve(a, v, A, Q, An, Qn, Ah, Qh, R2h, S2h, noff, hoff, N, A0v, A0sv, frv, thv,
                   kappa, fr2, fric, gf, k, y0, sig_a, sig_v, tol, f, dx, x, guess, xo):
    """Terminal artery a (x = L) and vein v (x = L) joined by the tree (numerics §3.6).

    y0 = (y11[0], y12[0], y21[0], y22[0]); sig_a, sig_v the history sums. Unknowns
    x = (Aa_g, Qa_g, Av_g, Qv_g), the ghost values at n+1/2; ``guess`` holds the initial
    guess on entry and the converged ghosts on exit. Returns iterations, or -1."""
    ia = noff[a] + N[a]
    iv = noff[v] + N[v]
    ha = hoff[a] + N[a] - 1
    hv = hoff[v] + N[v] - 1
    for r in range(4):
        x[r] = guess[r]
    y11 = k * y0[0]
    y12 = k * y0[1]
    y21 = k * y0[2]
    y22 = k * y0[3]
    step_converged = False
    fprev = np.inf
    lam = 1.0
    for it in range(NEWTON_MAXIT):
        q1a, a1a, gqa, gaa, hqa = _ghost_side(
            x[1], x[0], Q[ia], A[ia], Qh[ha], R2h[ha], S2h[ha], A0v[a], A0sv[a], frv[a],
            thv[a], 1.0, kappa, fr2, fric, gf)
        q1v, a1v, gqv, gav, hqv = _ghost_side(
            x[3], x[2], Q[iv], A[iv], Qh[hv], R2h[hv], S2h[hv], A0v[v], A0sv[v], frv[v],
            thv[v], 1.0, kappa, fr2, fric, gf)
        pa1 = _p(a1a, A0sv[a], frv[a])
        pv1 = _p(a1v, A0sv[v], frv[v])
        aha = 0.5 * (Ah[ha] + x[0])
        ahv = 0.5 * (Ah[hv] + x[2])
        pah = _p(aha, A0sv[a], frv[a])
        pvh = _p(ahv, A0sv[v], frv[v])
        f[0] = q1a - (sig_a + y11 * pa1 + y12 * pv1)
        f[1] = q1v - (sig_v + y21 * pa1 + y22 * pv1)
        f[2] = 0.5 * (x[1] + Qh[ha]) - (sig_a + y11 * pah + y12 * pvh)
        f[3] = 0.5 * (x[3] + Qh[hv]) - (sig_v + y21 * pah + y22 * pvh)
        fsum = abs(f[0]) + abs(f[1]) + abs(f[2]) + abs(f[3])
        if not (fsum <= tol or step_converged):
            code, lam = _newton_backtrack(x, xo, dx, 4, it, fsum, fprev, lam)
            if code < 0:
                return -1
            if code > 0:
                continue
            fprev = fsum
            dpa1 = _dp(a1a, A0sv[a], frv[a]) * hqa  # d pa1 / d Qa_g
            dpv1 = _dp(a1v, A0sv[v], frv[v]) * hqv
            dpah = 0.5 * _dp(aha, A0sv[a], frv[a])  # d pah / d Aa_g
            dpvh = 0.5 * _dp(ahv, A0sv[v], frv[v])
            dx[0], dx[1], dx[2], dx[3] = _matching_step(
                f[0], f[1], f[2], f[3], y11, y12, y21, y22, gqa, gaa, gqv, gav, dpa1, dpv1,
                dpah, dpvh)
            # damped step (ghost areas x[0], x[2] kept positive)
            ok, step_converged, lam = _newton_update(x, xo, dx, 4, 0, 2, tol)
            if not ok:
                return -1
            continue
        Qn[ia] = q1a
        An[ia] = a1a
        Qn[iv] = q1v
        An[iv] = a1v
        for r in range(4):
            guess[r] = x[r]
        return it + 1
    return -1


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _matching_residual(x0, x1, x2, x3, dyn, t, A0a, A0sa, fra, tha, A0v_, A0sv_, frv_, thv_,
                       y11, y12, y21, y22, sig_a, sig_v, kappa, fr2, fric, gf, step):
    """Residual of one ghost-point matching at x = (Aa_g, Qa_g, Av_g, Qv_g) (see
    :func:`matching_solve`) and, if ``step``, the Newton iterate after it; returns the new x,
    the boundary values (q1a, a1a, q1v, a1v) and |f|."""
    q1a, a1a, gqa, gaa, hqa = _ghost_side(
        x1, x0, dyn[0, t], dyn[1, t], dyn[2, t], dyn[3, t], dyn[4, t], A0a, A0sa, fra, tha,
        1.0, kappa, fr2, fric, gf)
    q1v, a1v, gqv, gav, hqv = _ghost_side(
        x3, x2, dyn[6, t], dyn[7, t], dyn[8, t], dyn[9, t], dyn[10, t], A0v_, A0sv_, frv_,
        thv_, 1.0, kappa, fr2, fric, gf)
    pa1 = _p(a1a, A0sa, fra)
    pv1 = _p(a1v, A0sv_, frv_)
    aha = 0.5 * (dyn[5, t] + x0)
    ahv = 0.5 * (dyn[11, t] + x2)
    pah = _p(aha, A0sa, fra)
    pvh = _p(ahv, A0sv_, frv_)
    f0 = q1a - (sig_a + y11 * pa1 + y12 * pv1)
    f1 = q1v - (sig_v + y21 * pa1 + y22 * pv1)
    f2 = 0.5 * (x1 + dyn[2, t]) - (sig_a + y11 * pah + y12 * pvh)
    f3 = 0.5 * (x3 + dyn[8, t]) - (sig_v + y21 * pah + y22 * pvh)
    fsum = abs(f0) + abs(f1) + abs(f2) + abs(f3)
    if step:
        # the elimination of matching_solve
        dpa1 = _dp(a1a, A0sa, fra) * hqa
        dpv1 = _dp(a1v, A0sv_, frv_) * hqv
        dpah = 0.5 * _dp(aha, A0sa, fra)
        dpvh = 0.5 * _dp(ahv, A0sv_, frv_)
        d0, d1, d2, d3 = _matching_step(f0, f1, f2, f3, y11, y12, y21, y22, gqa, gaa, gqv,
                                        gav, dpa1, dpv1, dpah, dpvh)
        x0 += d0
        x1 += d1
        x2 += d2
        x3 += d3
    return x0, x1, x2, x3, q1a, a1a, q1v, a1v, fsum


@njit(cache=True, error_model="numpy", fastmath=FAST)
def matching_batch(T, dyn, sta, yk, sig, kappa, fr2, fric, gf, X, out):
    """Two undamped Newton steps of every ghost-point matching at once, then the residual
    (as :func:`junction_batch` for :func:`matching_solve`).

    dyn (12, T): per side (artery 0, vein 1) rows 6 c + (Q, A at the x = L node, Qh, R2h,
    S2h, Ah at the last half point); sta (8, T): 4 c + (A0, sqrt(A0), fr, h/k); yk (4, T):
    k y[0] of (y11, y12, y21, y22); sig (2, T): the history sums. X (4, T): guesses in,
    iterates out; out (5, T): q1a, a1a, q1v, a1v and |f| (+inf for a non-positive or
    non-finite state)."""
    for t in range(T):
        A0a, A0sa, fra, tha = sta[0, t], sta[1, t], sta[2, t], sta[3, t]
        A0v_, A0sv_, frv_, thv_ = sta[4, t], sta[5, t], sta[6, t], sta[7, t]
        y11, y12, y21, y22 = yk[0, t], yk[1, t], yk[2, t], yk[3, t]
        sig_a, sig_v = sig[0, t], sig[1, t]
        x0, x1, x2, x3 = X[0, t], X[1, t], X[2, t], X[3, t]
        x0, x1, x2, x3, _, _, _, _, _ = _matching_residual(
            x0, x1, x2, x3, dyn, t, A0a, A0sa, fra, tha, A0v_, A0sv_, frv_, thv_, y11, y12,
            y21, y22, sig_a, sig_v, kappa, fr2, fric, gf, True)
        x0, x1, x2, x3, _, _, _, _, _ = _matching_residual(
            x0, x1, x2, x3, dyn, t, A0a, A0sa, fra, tha, A0v_, A0sv_, frv_, thv_, y11, y12,
            y21, y22, sig_a, sig_v, kappa, fr2, fric, gf, True)
        _, _, _, _, q1a, a1a, q1v, a1v, fsum = _matching_residual(
            x0, x1, x2, x3, dyn, t, A0a, A0sa, fra, tha, A0v_, A0sv_, frv_, thv_, y11, y12,
            y21, y22, sig_a, sig_v, kappa, fr2, fric, gf, False)
        X[0, t] = x0
        X[1, t] = x1
        X[2, t] = x2
        X[3, t] = x3
        out[0, t] = q1a
        out[1, t] = a1a
        out[2, t] = q1v
        out[3, t] = a1v
        ok = (x0 > 0.0) & (x2 > 0.0) & (a1a > 0.0) & (a1v > 0.0)
        out[4, t] = fsum if ok else np.inf


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _outgoing(A, Q, i, A0s, fr, th, k, fr2, fric, gf):
    """Outgoing characteristic at the x = L node i, frozen at time n: returns (lambda-, r)
    with Q1 = r + lambda- A1 the upwind discretisation (see :func:`matching_characteristic`)."""
    A1, Q1 = A[i], Q[i]
    u = Q1 / A1
    root = np.sqrt(gf * (gf - 1.0) * u * u + _db(A1, A0s, fr, fr2))  # c^2 = dB/dA
    lp = gf * u + root
    lm = gf * u - root
    # l . (U_N - U_{N-1}) with l = (-lambda-, 1)
    dl = -lm * (A1 - A[i - 1]) + (Q1 - Q[i - 1])
    return lm, Q1 - lm * A1 - th * lp * dl + k * fric * Q1 / A1


@njit(cache=True, error_model="numpy", fastmath=FAST)
def matching_characteristic(a, v, A, Q, An, Qn, noff, N, A0v, A0sv, frv, thv, k, fr2, fric,
                            gf, y0, sig_a, sig_v, tol, guess):
    """Alternative to :func:`matching_solve`: the same tree coupling at n+1 with the outgoing
    characteristic of each vessel instead of the ghost-point corrector.

    The ghost-point equations can lose their root (with a stiff vein behind a compliant
    tree the momentum flux makes the venous residual non-monotone in the ghost state). Then
    each boundary node takes the upwind discretisation of its outgoing characteristic
    (speed lambda+ = gf u + sqrt(gf (gf - 1) u^2 + c^2) > 0 at x = L, left eigenvector
    (-lambda-, 1) of the flux Jacobian, frozen at time n):
    Q1 = Q + lambda- (A1 - A) - k lambda+ (l . (U_N - U_{N-1}))/h + k fric Q/A,
    linear in A1 with slope lambda- < 0, and the tree relations
    Q1a = sig_a + y11 P(A1a) + y12 P(A1v), Q1v = sig_v + y21 P(A1a) + y22 P(A1v)
    give a monotone 2 x 2 system in (A1a, A1v), solved by Newton. Returns the iterations,
    or -1. ``guess[:4]`` is set to the new boundary values (A, Q of artery and vein);
    ``guess[4]``, ``guess[6]`` hold the areas of the step before, for the initial guess."""
    y11 = k * y0[0]
    y12 = k * y0[1]
    y21 = k * y0[2]
    y22 = k * y0[3]
    lma, rha = _outgoing(A, Q, noff[a] + N[a], A0sv[a], frv[a], thv[a], k, fr2, fric, gf)
    lmv, rhv = _outgoing(A, Q, noff[v] + N[v], A0sv[v], frv[v], thv[v], k, fr2, fric, gf)
    xa0, xv0 = A[noff[a] + N[a]], A[noff[v] + N[v]]
    # Newton starts from the linear extrapolation of the two previous steps' areas
    xa, xv = 2.0 * xa0 - guess[4], 2.0 * xv0 - guess[6]
    if not (xa > 0.0 and xv > 0.0):
        xa, xv = xa0, xv0
    guess[4] = xa0
    guess[6] = xv0
    for it in range(NEWTON_MAXIT):
        pa = _p(xa, A0sv[a], frv[a])
        pv = _p(xv, A0sv[v], frv[v])
        fa = rha + lma * xa - (sig_a + y11 * pa + y12 * pv)
        fv = rhv + lmv * xv - (sig_v + y21 * pa + y22 * pv)
        if abs(fa) + abs(fv) <= tol:
            ia = noff[a] + N[a]
            iv = noff[v] + N[v]
            An[ia] = xa
            Qn[ia] = rha + lma * xa
            An[iv] = xv
            Qn[iv] = rhv + lmv * xv
            guess[0] = xa
            guess[1] = Qn[ia]
            guess[2] = xv
            guess[3] = Qn[iv]
            return it + 1
        dpa = _dp(xa, A0sv[a], frv[a])
        dpv = _dp(xv, A0sv[v], frv[v])
        j11 = lma - y11 * dpa
        j12 = -y12 * dpv
        j21 = -y21 * dpa
        j22 = lmv - y22 * dpv
        det = j11 * j22 - j12 * j21
        da = -(fa * j22 - fv * j12) / det
        dv = -(j11 * fv - j21 * fa) / det
        lam = 1.0
        while (xa + lam * da <= 0.0 or xv + lam * dv <= 0.0) and lam > 1e-6:
            lam *= 0.5
        xa += lam * da
        xv += lam * dv
        if not (xa > 0.0 and xv > 0.0 and abs(da) + abs(dv) < 1e300):
            return -1
    return -1


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def sample_index(n, nt):
    """Boundary-file sample used at global step n (numerics §3.1, Q14): 0 at n = 0, then
    1 + ((n - 1) mod nt), so samples 1..nt are cycled."""
    if n == 0:
        return 0
    return 1 + (n - 1) % nt


@njit(cache=True, error_model="numpy", fastmath=FAST)
def fft_inplace(z, inverse, bitrev, tw):
    """Iterative radix-2 complex FFT of length L = z.size (unnormalised).

    bitrev: bit-reversal permutation (L,); tw: exp(-2 pi i j/L), j < L/2."""
    L = z.shape[0]
    for i in range(L):
        j = bitrev[i]
        if j > i:
            tmp = z[i]
            z[i] = z[j]
            z[j] = tmp
    size = 2
    while size <= L:
        half = size // 2
        step = L // size
        for start in range(0, L, size):
            for m in range(half):
                w = tw[m * step]
                if inverse:
                    w = w.conjugate()
                a = z[start + m]
                b = z[start + m + half] * w
                z[start + m] = a + b
                z[start + m + half] = a - b
        size *= 2


def fft_tables(L):
    """Bit-reversal permutation and twiddles for :func:`fft_inplace`."""
    bits = int(np.log2(L))
    if 1 << bits != L:
        raise ValueError(f"FFT length {L} is not a power of two")
    idx = np.arange(L)
    rev = np.zeros(L, dtype=np.int64)
    for b in range(bits):
        rev |= ((idx >> b) & 1) << (bits - 1 - b)
    tw = np.exp(-2j * np.pi * np.arange(L // 2) / L)
    return rev, tw


def partition_kernels(y, B):
    """Spectra of the impulse-response partitions for the block convolution.

    y : (T, 4, nt) impulse responses (y11, y12, y21, y22). Returns G (T, 4, P, B + 1):
    FFT (length 2B) of g_q[k] = y[qB + k], k < 2B (zero beyond nt - 1), bins 0..B."""
    T, _, nt = y.shape
    P = -(-(nt - 1) // B)
    ypad = np.zeros((T, 4, (P + 1) * B))
    ypad[:, :, :nt] = y
    segs = np.stack([ypad[:, :, q * B:q * B + 2 * B] for q in range(P)], axis=2)
    return np.ascontiguousarray(np.fft.fft(segs, axis=-1)[..., :B + 1])


@njit(cache=True, error_model="numpy", fastmath=FAST)
def block_history(t, jB, B, nt, H2, G, Xc, xslot, Cold, z, acc, bitrev, tw, need):
    """History sums of all targets of the block starting at global step jB.

    Pushes the spectrum of the newest B pressures (P[jB - i], i < B; artery as real part,
    vein as imaginary part of one complex FFT) into the delay line Xc (conjugated), then,
    if ``need``, Cold[t, o, r] = sum_{m >= r} y_o.[m] P[jB + r - m] for r = 1..B from the
    partitioned spectra G (uniformly partitioned overlap-save)."""
    L = 2 * B
    P = G.shape[2]
    for i in range(L):
        z[i] = 0.0
    for i in range(B):
        sl = (jB - i) % nt  # before t = 0: the periodic initial history
        z[i] = complex(H2[t, 0, sl], H2[t, 1, sl])
    fft_inplace(z, False, bitrev, tw)
    slot = xslot
    for f in range(B + 1):
        zf = z[f]
        zc = z[(L - f) % L].conjugate()
        xa = 0.5 * (zf + zc)
        xv = -0.5j * (zf - zc)
        Xc[t, 0, slot, f] = xa.conjugate()
        Xc[t, 1, slot, f] = xv.conjugate()
    if not need:
        return
    # spectra of the artery and vein sums over the partitions (bins 0..B), then the packed
    # inverse transform of the two real series: z = Sa + i Sv, z[L - f] = conj(Sa) + i conj(Sv)
    for f in range(B + 1):
        acc[0, f] = 0.0
        acc[1, f] = 0.0
    for q in range(P):
        sq = (slot - q) % P
        for f in range(B + 1):
            xa = Xc[t, 0, sq, f]
            xv = Xc[t, 1, sq, f]
            acc[0, f] += G[t, 0, q, f] * xa + G[t, 1, q, f] * xv
            acc[1, f] += G[t, 2, q, f] * xa + G[t, 3, q, f] * xv
    for f in range(B + 1):
        z[f] = acc[0, f] + 1j * acc[1, f]
    for f in range(1, B):
        z[L - f] = acc[0, f].conjugate() + 1j * acc[1, f].conjugate()
    fft_inplace(z, True, bitrev, tw)
    for r in range(1, B + 1):
        Cold[t, 0, r] = z[r].real / L
        Cold[t, 1, r] = z[r].imag / L


@njit(cache=True, inline="always", error_model="numpy", fastmath=FAST)
def _gather_side(dyn, row, col, ib, ih, Q, A, Qh, R2h, S2h, Ah):
    """dyn[row:row + 6, col] = Q, A at boundary node ib and Qh, R2h, S2h, Ah at half point ih
    (the per-step inputs of :func:`junction_batch` and :func:`matching_batch`)."""
    dyn[row, col] = Q[ib]
    dyn[row + 1, col] = A[ib]
    dyn[row + 2, col] = Qh[ih]
    dyn[row + 3, col] = R2h[ih]
    dyn[row + 4, col] = S2h[ih]
    dyn[row + 5, col] = Ah[ih]


@njit(cache=True, error_model="numpy", fastmath=FAST | {"reassoc"})
def recent_sums(y11, y12, y21, y22, pa, pv, start, count):
    """sum_m (y11[m] pa[start + m] + y12[m] pv[start + m]) and the same with y21, y22,
    m < count: the recent part of the history convolution (reassociated, so it vectorises)."""
    sa = 0.0
    sv = 0.0
    for m in range(count):
        a = pa[start + m]
        b = pv[start + m]
        sa += y11[m] * a + y12[m] * b
        sv += y21[m] * a + y22[m] * b
    return sa, sv


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _interior(n, state, grid, coef, R2n, S2n, err):
    """Predictor with CFL check, then the interior corrector, vessel by vessel (numerics
    §2.4). Returns True on a CFL violation or NaN (err set)."""
    A, Q, An, Qn, Ah, Qh, R2h, S2h, H2, Xc, Cold, ghosts, jghost = state
    noff, hoff, N, A0v, A0sv, frv, thv = grid
    k, fr2, fric, ff, gf, p_scale_mmhg = coef
    kappa = 0.5 * k
    nv = N.shape[0]
    # --- predictor with CFL check, then the interior corrector, vessel by vessel.
    # The loops are branch-free over the nodes of a vessel, so that they vectorise.
    for v in range(nv):
        o = noff[v]
        oh = hoff[v]
        Nv = N[v]
        A0 = A0v[v]
        A0s = A0sv[v]
        fr = frv[v]
        th = thv[v]
        bcoef = fr / (3.0 * fr2)
        ccoef = fr / (A0s * 2.0 * fr2)
        speed_limit = 1.0 / th
        a_ = A[o:o + Nv + 1]
        q_ = Q[o:o + Nv + 1]
        bad = False
        for i in range(Nv + 1):
            a = a_[i]
            q = q_[i]
            sa = np.sqrt(a)
            u = q / a
            R2n[i] = ff * q * u + bcoef * (a * sa / A0s - A0)
            S2n[i] = fric * u
            # CFL: |u| + c <= 1/th, c^2 = ccoef sqrt(a); false for NaN too
            margin = speed_limit - abs(u)
            bad |= not (margin >= 0.0 and ccoef * sa <= margin * margin)
        if bad:
            err[0] = ERR_CFL
            for i in range(Nv + 1):
                w = abs(q_[i] / a_[i]) + np.sqrt(ccoef * np.sqrt(a_[i]))
                if w != w:
                    err[0] = ERR_NAN
            err[1] = v
            err[2] = n
            return True
        ah_ = Ah[oh:oh + Nv]
        qh_ = Qh[oh:oh + Nv]
        rh_ = R2h[oh:oh + Nv]
        sh_ = S2h[oh:oh + Nv]
        for i in range(Nv):
            ah = 0.5 * (a_[i] + a_[i + 1]) - 0.5 * th * (q_[i + 1] - q_[i])
            qh = (0.5 * (q_[i] + q_[i + 1]) - 0.5 * th * (R2n[i + 1] - R2n[i])
                  + 0.5 * kappa * (S2n[i] + S2n[i + 1]))
            uh = qh / ah
            ah_[i] = ah
            qh_[i] = qh
            rh_[i] = ff * qh * uh + bcoef * (ah * np.sqrt(ah) / A0s - A0)
            sh_[i] = fric * uh
        an_ = An[o:o + Nv + 1]
        qn_ = Qn[o:o + Nv + 1]
        for i in range(1, Nv):
            an_[i] = a_[i] - th * (qh_[i] - qh_[i - 1])
            qn_[i] = (q_[i] - th * (rh_[i] - rh_[i - 1])
                      + kappa * (sh_[i] + sh_[i - 1]))
    return False


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _inflow_and_atrium(n, nt, state, grid, coef, topo, forcing):
    """The MPA inflow (numerics §3.2) and the left-atrial pressure at x = 0 of the large
    veins (§3.5, Q2)."""
    A, Q, An, Qn, Ah, Qh, R2h, S2h, H2, Xc, Cold, ghosts, jghost = state
    noff, hoff, N, A0v, A0sv, frv, thv = grid
    k, fr2, fric, ff, gf, p_scale_mmhg = coef
    inflow_v, jp, jd1, jd2, ta, tv, la_v = topo
    q_in, p_la, la_consistent, la_average, char_matching = forcing
    kappa = 0.5 * k
    s_old = sample_index(n, nt)
    s_new = sample_index(n + 1, nt)
    # --- MPA inflow (numerics §3.2)
    o = noff[inflow_v]
    qin1 = q_in[s_new]
    qg = qin1 + q_in[s_old] - Qh[hoff[inflow_v]]
    Qn[o] = qin1
    An[o] = A[o] - thv[inflow_v] * (Qh[hoff[inflow_v]] - qg)
    # --- left-atrial pressure at x = 0 of the large veins (numerics §3.5, Q2)
    for j in range(la_v.shape[0]):
        v = la_v[j]
        o = noff[v]
        oh = hoff[v]
        A0 = A0v[v]
        fr = frv[v]
        pn = p_la[s_new]
        if la_average:
            ph = 0.5 * (p_la[s_old] + p_la[s_new])
        else:
            ph = p_la[s_old]
        if la_consistent:
            a1 = A0 * (1.0 + pn / fr) ** 2
            ahalf = A0 * (1.0 + ph / fr) ** 2
        else:
            a1 = A0 / (1.0 - pn / fr) ** 2
            ahalf = A0 / (1.0 - ph / fr) ** 2
        ag = 2.0 * ahalf - Ah[oh]
        qg = Qh[oh] + (a1 - A[o]) / thv[v]
        r2g = ff * qg * qg / ag + _b(ag, A0, A0sv[v], fr, fr2)
        s2g = fric * qg / ag
        An[o] = a1
        Qn[o] = Q[o] - thv[v] * (R2h[oh] - r2g) + kappa * (S2h[oh] + s2g)


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _junctions(n, state, grid, coef, topo, jtab, work, tol, err):
    """The junctions (numerics §3.3), Newton started from the previous step's ghosts: all at
    once (junction_batch), and by the damped scalar solver where that is not enough.
    Returns True if one fails (err set)."""
    A, Q, An, Qn, Ah, Qh, R2h, S2h, H2, Xc, Cold, ghosts, jghost = state
    noff, hoff, N, A0v, A0sv, frv, thv = grid
    k, fr2, fric, ff, gf, p_scale_mmhg = coef
    inflow_v, jp, jd1, jd2, ta, tv, la_v = topo
    kappa = 0.5 * k
    nj, jnode, jhalf, jsta, jdyn, jX, jout = jtab
    fw, dxw, xw6, xow = work
    newton_tol_j = tol
    # --- junctions (numerics §3.3), Newton started from the previous step's ghosts: all at
    # once (junction_batch), and by the damped scalar solver where that is not enough
    for j in range(nj):
        # quadratic extrapolation of the ghosts of the three previous steps
        for c in range(6):
            cur = jghost[j, c]
            prev = jghost[j, 6 + c]
            if n >= 2:
                g0 = 3.0 * (cur - prev) + jghost[j, 12 + c]
            elif n == 1:
                g0 = 2.0 * cur - prev
            else:
                g0 = cur
            jX[c, j] = g0
            jghost[j, 12 + c] = prev
            jghost[j, 6 + c] = cur
            jghost[j, c] = g0
        for c in range(3):
            _gather_side(jdyn, 6 * c, j, jnode[j, c], jhalf[j, c], Q, A, Qh, R2h, S2h, Ah)
    junction_batch(nj, jdyn, jsta, kappa, fr2, fric, gf, jX, jout)
    for j in range(nj):
        if jout[6, j] <= newton_tol_j:
            for c in range(6):
                jghost[j, c] = jX[c, j]
            for c in range(3):
                ib = jnode[j, c]
                Qn[ib] = jout[2 * c, j]
                An[ib] = jout[2 * c + 1, j]
            continue
        for c in range(6):
            xw6[c] = jghost[j, c]  # the extrapolated guess
        it = junction_solve(jp[j], jd1[j], jd2[j], A, Q, An, Qn, Ah, Qh, R2h, S2h, noff,
                            hoff, N, A0v, A0sv, frv, thv, kappa, fr2, fric, gf,
                            newton_tol_j, fw, dxw, xw6, xow)
        for c in range(6):
            jghost[j, c] = xw6[c]
        if it < 0:
            err[0] = ERR_JUNCTION
            err[1] = jp[j]
            err[2] = n
            return True
    return False


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _matchings(n, r, nt, state, grid, coef, topo, forcing, conv, mtab, Rb, work, tol, err):
    """The terminal matchings through the structured trees (numerics §3.6), and the new
    distal pressures into the history. Returns True if one fails (err set)."""
    A, Q, An, Qn, Ah, Qh, R2h, S2h, H2, Xc, Cold, ghosts, jghost = state
    noff, hoff, N, A0v, A0sv, frv, thv = grid
    k, fr2, fric, ff, gf, p_scale_mmhg = coef
    inflow_v, jp, jd1, jd2, ta, tv, la_v = topo
    q_in, p_la, la_consistent, la_average, char_matching = forcing
    y, memory_from, B, G, bitrev, tw = conv
    kappa = 0.5 * k
    T = ta.shape[0]
    msta, myk, mdyn, msig, mX, mout = mtab
    fw, dxw, xw6, xow = work
    newton_tol_m = tol
    # --- terminal matching through the structured trees (numerics §3.6)
    s0 = (n + 1) % nt
    for t in range(T):
        a = ta[t]
        v = tv[t]
        sig_a = 0.0
        sig_v = 0.0
        if n >= memory_from:
            # P[n + 1 - m] for m < r were computed in this block: Rb[t, :, B - r + m]
            rec_a, rec_v = recent_sums(y[t, 0, 1:], y[t, 1, 1:], y[t, 2, 1:],
                                       y[t, 3, 1:], Rb[t, 0], Rb[t, 1], B - r + 1, r - 1)
            sig_a = k * (Cold[t, 0, r] + rec_a)
            sig_v = k * (Cold[t, 1, r] + rec_v)
        msig[0, t] = sig_a
        msig[1, t] = sig_v
        g = ghosts[t]
        if n <= nt:  # first period: start Newton from the boundary values
            ia = noff[a] + N[a]
            iv = noff[v] + N[v]
            g[0] = A[ia]
            g[1] = Q[ia]
            g[2] = A[iv]
            g[3] = Q[iv]
        if char_matching:
            it = matching_characteristic(a, v, A, Q, An, Qn, noff, N, A0v, A0sv, frv, thv,
                                         k, fr2, fric, gf, y[t, :, 0], sig_a, sig_v,
                                         newton_tol_m, g)
            if it < 0:
                err[0] = ERR_MATCHING
                err[1] = a
                err[2] = n
                return True
            continue
        # linear extrapolation of the ghosts of the two previous steps
        for c in range(4):
            cur = g[c]
            if n > nt + 1:
                g[c] = 2.0 * cur - g[4 + c]
            g[4 + c] = cur
            mX[c, t] = g[c]
        _gather_side(mdyn, 0, t, noff[a] + N[a], hoff[a] + N[a] - 1, Q, A, Qh, R2h, S2h,
                     Ah)
        _gather_side(mdyn, 6, t, noff[v] + N[v], hoff[v] + N[v] - 1, Q, A, Qh, R2h, S2h,
                     Ah)
    if not char_matching:
        # all ghost-point matchings at once, the damped solver where that is not enough
        matching_batch(T, mdyn, msta, myk, msig, kappa, fr2, fric, gf, mX, mout)
        for t in range(T):
            a = ta[t]
            v = tv[t]
            g = ghosts[t]
            ia = noff[a] + N[a]
            iv = noff[v] + N[v]
            if mout[4, t] <= newton_tol_m:
                for c in range(4):
                    g[c] = mX[c, t]
                Qn[ia] = mout[0, t]
                An[ia] = mout[1, t]
                Qn[iv] = mout[2, t]
                An[iv] = mout[3, t]
                continue
            it = matching_solve(a, v, A, Q, An, Qn, Ah, Qh, R2h, S2h, noff, hoff, N, A0v,
                                A0sv, frv, thv, kappa, fr2, fric, gf, k, y[t, :, 0],
                                msig[0, t], msig[1, t], newton_tol_m, fw, dxw, g, g, xow)
            if it < 0:
                err[0] = ERR_MATCHING
                err[1] = a
                err[2] = n
                return True
    for t in range(T):
        a = ta[t]
        v = tv[t]
        pa1 = _p(An[noff[a] + N[a]], A0sv[a], frv[a])
        pv1 = _p(An[noff[v] + N[v]], A0sv[v], frv[v])
        H2[t, 0, s0] = pa1
        H2[t, 1, s0] = pv1
        Rb[t, 0, B - r] = pa1  # P[jB + r], newest first
        Rb[t, 1, B - r] = pv1
    return False


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _advance_and_record(n, step, state, grid, coef, out):
    """n+1 becomes the current step; every rec_every steps the nodes are checked (area > 0,
    finite flow) and the samples recorded. Returns True on a bad value (err set)."""
    A, Q, An, Qn, Ah, Qh, R2h, S2h, H2, Xc, Cold, ghosts, jghost = state
    noff, hoff, N, A0v, A0sv, frv, thv = grid
    k, fr2, fric, ff, gf, p_scale_mmhg = coef
    rec_every, rec, rec_nodes, err = out
    nv = N.shape[0]
    # --- advance
    for i in range(A.shape[0]):
        A[i] = An[i]
        Q[i] = Qn[i]
    if (n + 1) % rec_every == 0:
        ok = True
        for i in range(A.shape[0]):
            if not (A[i] > 0.0 and abs(Q[i]) < 1e300):
                ok = False
        if not ok:
            for v in range(nv):
                for i in range(N[v] + 1):
                    ii = noff[v] + i
                    if not (A[ii] > 0.0 and abs(Q[ii]) < 1e300):
                        err[0] = ERR_NAN
                        err[1] = v
                        err[2] = n + 1
                        return True
        if rec.shape[0] > 0:
            rr = step // rec_every
            for c in range(rec_nodes.shape[0]):
                ii = rec_nodes[c, 0]
                v = rec_nodes[c, 1]
                rec[rr, c, 0] = _p(A[ii], A0sv[v], frv[v]) * p_scale_mmhg
                rec[rr, c, 1] = Q[ii]
                rec[rr, c, 2] = A[ii]
    return False


@njit(cache=True, error_model="numpy", fastmath=FAST)
def run_steps(n0, nsteps, state, grid, coef, topo, forcing, conv, tols, out):
    """Advance the network ``nsteps`` steps from global step ``n0`` (numerics §2.4, §3.0).

    The inputs come in tuples, one per kind (built by ``kernel_args()`` of the classes of the
    same names in :mod:`model.solver`):

    - ``state`` = (A, Q, An, Qn, Ah, Qh, R2h, S2h, H2, Xc, Cold, ghosts, jghost), updated in
      place;
    - ``grid`` = (noff, hoff, N, A0v, A0sv, frv, thv), the nodes and the vessels' constants;
    - ``coef`` = (k, fr2, fric, ff, gf, p_scale_mmhg), the scheme's scalars;
    - ``topo`` = (inflow_v, jp, jd1, jd2, ta, tv, la_v), junctions, terminal pairs, outlets;
    - ``forcing`` = (q_in, p_la, la_consistent, la_average, char_matching);
    - ``conv`` = (y, memory_from, B, G, bitrev, tw), the trees' impulse responses;
    - ``tols`` = (newton_tol_j, newton_tol_m);
    - ``out`` = (rec_every, rec, rec_nodes, err), the recording.

    History: H2[t, 0|1, :] is a circular buffer (length nt) of the nondimensional pressures
    at the distal ends of terminal artery t (0) and its vein (1). The history sums
    k sum_{m=1}^{nt-1} y[m] P[n+1-m] are split into the part known at the start of each
    block of B steps (FFT-partitioned, :func:`block_history`) and the recent part inside the
    block (direct sum of fewer than B terms). They are used when the old step index
    n >= memory_from (Q9). n0 must be a multiple of B.

    Every ``rec_every`` steps the pressure [mmHg], flow and area at the nodes ``rec_nodes``
    (flat indices) are written to rec[sample, :, field]. On error err = (code, vessel, step).
    ``char_matching`` selects :func:`matching_characteristic` over :func:`matching_solve`.
    """
    A, Q, An, Qn, Ah, Qh, R2h, S2h, H2, Xc, Cold, ghosts, jghost = state
    noff, hoff, N, A0v, A0sv, frv, thv = grid
    k, fr2, fric, ff, gf, p_scale_mmhg = coef
    inflow_v, jp, jd1, jd2, ta, tv, la_v = topo
    q_in, p_la, la_consistent, la_average, char_matching = forcing
    y, memory_from, B, G, bitrev, tw = conv
    newton_tol_j, newton_tol_m = tols
    rec_every, rec, rec_nodes, err = out
    nt = y.shape[2]
    nv = N.shape[0]
    T = ta.shape[0]
    fw = np.empty(6)
    dxw = np.empty(6)
    xw6 = np.empty(6)
    xow = np.empty(6)
    nmax = 0
    for v in range(nv):
        if N[v] > nmax:
            nmax = N[v]
    R2n = np.empty(nmax + 1)
    S2n = np.empty(nmax + 1)
    z = np.empty(2 * B, dtype=np.complex128)
    acc = np.empty((2, B + 1), dtype=np.complex128)
    Rb = np.zeros((T, 2, B))  # this block's terminal pressures, time reversed
    # junction data in structure-of-arrays form for junction_batch
    nj = jp.shape[0]
    jnode = np.empty((nj, 3), dtype=np.int64)
    jhalf = np.empty((nj, 3), dtype=np.int64)
    jsta = np.empty((JB_STATIC * 3, nj))
    for j in range(nj):
        jnode[j, 0] = noff[jp[j]] + N[jp[j]]
        jhalf[j, 0] = hoff[jp[j]] + N[jp[j]] - 1
        jnode[j, 1] = noff[jd1[j]]
        jhalf[j, 1] = hoff[jd1[j]]
        jnode[j, 2] = noff[jd2[j]]
        jhalf[j, 2] = hoff[jd2[j]]
        for c, vv in enumerate((jp[j], jd1[j], jd2[j])):
            jsta[4 * c, j] = A0v[vv]
            jsta[4 * c + 1, j] = A0sv[vv]
            jsta[4 * c + 2, j] = frv[vv]
            jsta[4 * c + 3, j] = thv[vv]
    jdyn = np.empty((JB_DYNAMIC * 3, nj))
    # terminal pairs in structure-of-arrays form for matching_batch
    msta = np.empty((8, T))
    myk = np.empty((4, T))
    for t in range(T):
        for c, vv in enumerate((ta[t], tv[t])):
            msta[4 * c, t] = A0v[vv]
            msta[4 * c + 1, t] = A0sv[vv]
            msta[4 * c + 2, t] = frv[vv]
            msta[4 * c + 3, t] = thv[vv]
        for o in range(4):
            myk[o, t] = k * y[t, o, 0]
    mdyn = np.empty((12, T))
    msig = np.empty((2, T))
    mX = np.empty((4, T))
    mout = np.empty((5, T))
    jX = np.empty((6, nj))
    jout = np.empty((7, nj))
    jtab = (nj, jnode, jhalf, jsta, jdyn, jX, jout)
    mtab = (msta, myk, mdyn, msig, mX, mout)
    work = (fw, dxw, xw6, xow)
    for step in range(nsteps):
        n = n0 + step
        r = n % B + 1
        if r == 1:
            need = n + B > memory_from
            for t in range(T):
                block_history(t, n, B, nt, H2, G, Xc, (n // B) % G.shape[2], Cold, z,
                              acc, bitrev, tw, need)
        if _interior(n, state, grid, coef, R2n, S2n, err):
            return
        _inflow_and_atrium(n, nt, state, grid, coef, topo, forcing)
        if _junctions(n, state, grid, coef, topo, jtab, work, newton_tol_j, err):
            return
        if _matchings(n, r, nt, state, grid, coef, topo, forcing, conv, mtab, Rb, work,
                      newton_tol_m, err):
            return
        if _advance_and_record(n, step, state, grid, coef, out):
            return
