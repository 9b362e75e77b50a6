"""The batched Newton solvers of the kernels against the damped one-at-a-time solvers."""

import numpy as np
import pytest

from model import kernels as K

KAPPA, FR2, FRIC, GF = 0.5 * 1e-3, 0.5, -0.2, 1.1


def _vessels(rng, n):
    """n vessels of 6 nodes (5 half points) with a smooth, slightly distended state."""
    N = np.full(n, 5, dtype=np.int64)
    noff = np.arange(n, dtype=np.int64) * 6
    hoff = np.arange(n, dtype=np.int64) * 5
    A0 = rng.uniform(0.5, 2.0, n)
    fr = rng.uniform(40.0, 90.0, n)
    th = np.full(n, 0.01)
    A = np.repeat(A0, 6) * rng.uniform(1.05, 1.15, 6 * n)
    Q = rng.uniform(-0.3, 0.6, 6 * n)
    Ah = 0.5 * (A.reshape(n, 6)[:, 1:] + A.reshape(n, 6)[:, :-1]).ravel()
    Qh = 0.5 * (Q.reshape(n, 6)[:, 1:] + Q.reshape(n, 6)[:, :-1]).ravel()
    A0h = np.repeat(A0, 5)
    frh = np.repeat(fr, 5)
    R2h = GF * Qh**2 / Ah + frh / (3 * FR2) * (Ah**1.5 / np.sqrt(A0h) - A0h)
    S2h = FRIC * Qh / Ah
    return N, noff, hoff, A0, np.sqrt(A0), fr, th, A, Q, Ah, Qh, R2h, S2h


def test_junction_batch_finds_the_root_of_junction_solve():
    rng = np.random.default_rng(4)
    N, noff, hoff, A0, A0s, fr, th, A, Q, Ah, Qh, R2h, S2h = _vessels(rng, 3)
    p, d1, d2 = 0, 1, 2
    # the ghosts start at the adjacent half-point values
    guess = np.array([Qh[hoff[p] + 4], Ah[hoff[p] + 4], Qh[hoff[d1]], Ah[hoff[d1]],
                      Qh[hoff[d2]], Ah[hoff[d2]]])
    An, Qn = A.copy(), Q.copy()
    x = guess.copy()
    it = K.junction_solve(p, d1, d2, A, Q, An, Qn, Ah, Qh, R2h, S2h, noff, hoff, N, A0, A0s,
                          fr, th, KAPPA, FR2, FRIC, GF, 1e-12, np.empty(6), np.empty(6), x,
                          np.empty(6))
    assert it > 0
    nodes = [(noff[p] + 5, hoff[p] + 4), (noff[d1], hoff[d1]), (noff[d2], hoff[d2])]
    dyn = np.empty((18, 1))
    sta = np.empty((12, 1))
    for c, (ib, ih) in enumerate(nodes):
        dyn[6 * c:6 * c + 6, 0] = Q[ib], A[ib], Qh[ih], R2h[ih], S2h[ih], Ah[ih]
        vv = (p, d1, d2)[c]
        sta[4 * c:4 * c + 4, 0] = A0[vv], A0s[vv], fr[vv], th[vv]
    # from a guess as close as the solver's extrapolation from earlier steps
    X = (x * (1.0 + 1e-4 * rng.standard_normal(6)))[:, None]
    out = np.empty((7, 1))
    K.junction_batch(1, dyn, sta, KAPPA, FR2, FRIC, GF, X, out)
    assert out[6, 0] <= 1e-12  # converged in two Newton steps
    np.testing.assert_allclose(X[:, 0], x, rtol=1e-10, atol=1e-12)
    for c, (ib, _) in enumerate(nodes):
        assert out[2 * c, 0] == pytest.approx(Qn[ib], rel=1e-10, abs=1e-12)
        assert out[2 * c + 1, 0] == pytest.approx(An[ib], rel=1e-10)
    # a state it cannot take (negative ghost area) is handed back, never accepted
    X = guess[:, None].copy()
    X[1] = -1.0
    K.junction_batch(1, dyn, sta, KAPPA, FR2, FRIC, GF, X, out)
    assert not out[6, 0] <= 1e-12


def test_matching_batch_finds_the_root_of_matching_solve():
    rng = np.random.default_rng(5)
    N, noff, hoff, A0, A0s, fr, th, A, Q, Ah, Qh, R2h, S2h = _vessels(rng, 2)
    a, v = 0, 1
    k = 1e-3
    y0 = np.array([0.8, -0.3, -0.3, 0.9])  # a symmetric, positive definite tree admittance
    sig_a, sig_v = 0.05, -0.04
    ia, iv, ha, hv = noff[a] + 5, noff[v] + 5, hoff[a] + 4, hoff[v] + 4
    guess = np.array([Ah[ha], Qh[ha], Ah[hv], Qh[hv], 0, 0, 0, 0], dtype=float)
    An, Qn = A.copy(), Q.copy()
    g = guess.copy()
    it = K.matching_solve(a, v, A, Q, An, Qn, Ah, Qh, R2h, S2h, noff, hoff, N, A0, A0s, fr,
                          th, KAPPA, FR2, FRIC, GF, k, y0, sig_a, sig_v, 1e-12, np.empty(4),
                          np.empty(4), g, g, np.empty(4))
    assert it > 0
    dyn = np.empty((12, 1))
    sta = np.empty((8, 1))
    for c, (vv, ib, ih) in enumerate(((a, ia, ha), (v, iv, hv))):
        dyn[6 * c:6 * c + 6, 0] = Q[ib], A[ib], Qh[ih], R2h[ih], S2h[ih], Ah[ih]
        sta[4 * c:4 * c + 4, 0] = A0[vv], A0s[vv], fr[vv], th[vv]
    X = (g[:4] * (1.0 + 1e-4 * rng.standard_normal(4)))[:, None]
    out = np.empty((5, 1))
    K.matching_batch(1, dyn, sta, (k * y0)[:, None], np.array([[sig_a], [sig_v]]), KAPPA,
                     FR2, FRIC, GF, X, out)
    assert out[4, 0] <= 1e-12
    np.testing.assert_allclose(X[:, 0], g[:4], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(out[:4, 0], [Qn[ia], An[ia], Qn[iv], An[iv]], rtol=1e-10)


def test_block_convolution_of_a_periodic_history_equals_the_direct_sum():
    # The partitioned (FFT) history sums at the first block, from the delay line built of
    # a periodic initial history, against k-free direct sums
    # sum_{m >= r} y[m] P[(r - m) mod nt], r = 1..B.
    from model.solver import initial_delay_line

    rng = np.random.default_rng(6)
    nt, B = 1024, 64
    y = rng.standard_normal((1, 4, nt)) * np.exp(-np.arange(nt) / 200.0)
    H2 = rng.standard_normal((1, 2, nt))
    G = K.partition_kernels(y, B)
    Xc = initial_delay_line(H2, B, G.shape[2])
    Cold = np.zeros((1, 2, B + 1))
    bitrev, tw = K.fft_tables(2 * B)
    K.block_history(0, 0, B, nt, H2, G, Xc, 0, Cold, np.empty(2 * B, dtype=complex),
                    np.empty((2, B + 1), dtype=complex), bitrev, tw, True)
    m = np.arange(nt)
    for r in (1, 2, B // 2, B):
        idx = (r - m[r:]) % nt
        pa, pv = H2[0, 0, idx], H2[0, 1, idx]
        want_a = y[0, 0, r:] @ pa + y[0, 1, r:] @ pv
        want_v = y[0, 2, r:] @ pa + y[0, 3, r:] @ pv
        assert Cold[0, 0, r] == pytest.approx(want_a, rel=1e-10, abs=1e-12)
        assert Cold[0, 1, r] == pytest.approx(want_v, rel=1e-10, abs=1e-12)
