"""The network linearised about its steady state, solved harmonic by harmonic.

Its periodic solution is the solver's initial state ``initial_state = 'periodic'``: the
nonlinear scheme then only has to correct the nonlinear part of the cycle, instead of
building the whole pulse from rest or from the mean flow.

Each vessel is a uniform transmission line (nondimensional, as in :mod:`model.kernels`):

    i w a + q_x = 0,    i w q + (A_s/Fr^2) p_x = (fric/A_s) q,    a = C p,

linearised about the steady area ``A_s = A0 (1 + P_s/fr)^2`` at the vessel's mean steady
pressure, with compliance ``C = dA/dP = 2 sqrt(A_s A0)/fr`` and the convective terms
dropped. Per unit length, the series impedance is ``Z = (Fr^2/A_s)(i w - fric/A_s)`` and the
shunt admittance ``Y = i w C``; ``gamma = sqrt(Z Y)``, ``Z_c = Z/gamma``, and

    p(x) = cosh(gamma x) p(0) - Z_c sinh(gamma x) q(0)
    q(x) = -sinh(gamma x) p(0)/Z_c + cosh(gamma x) q(0).

The unknowns are p(0), q(0) of every vessel (2 V); the equations are the MPA inflow, the
left-atrial pressure at the large veins, continuity of pressure and conservation of flow at
the junctions, and at each terminal pair the tree's discrete admittance
``Y_hat = k sum_m y[m] exp(-i w m k)``, the transfer function of the solver's convolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .network import Network

#: Harmonics of the linear solution (the inflow's energy above the 64th is ~1e-5 of it).
N_HARMONICS = 64


@dataclass(frozen=True)
class PeriodicState:
    """Linear periodic state, nondimensional.

    Attributes
    ----------
    pressure, flow : ndarray (n_nodes,)
        Pressure and flow (toward increasing x) at every grid node at t = 0.
    terminal_history : ndarray (T, 2, nt)
        Pressure at the x = L ends of each terminal artery (0) and its vein (1) at
        t = s k, s < nt, over one period.
    inlet_pressure : ndarray (nt,)
        Pressure at the MPA inlet at t = s k, s < nt.
    """

    pressure: np.ndarray
    flow: np.ndarray
    terminal_history: np.ndarray
    inlet_pressure: np.ndarray


def _harmonics(series: np.ndarray, K: int) -> np.ndarray:
    """Complex amplitudes c_j, j = 1..K, of s(t) = c_0 + 2 Re sum_j c_j exp(i w_j t)."""
    return np.fft.rfft(series)[1:K + 1] / series.size


def line_constants(N: np.ndarray, h: np.ndarray, A0: np.ndarray, fr: np.ndarray, fric: float,
                   fr2: float, omega: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, ...]:
    """Each vessel's transmission line about its mean steady pressure (module docstring):
    (gamma, Zc, cosh(gamma L), sinh(gamma L)), each (V, K)."""
    A_s = A0 * (1.0 + ends.mean(axis=1) / fr) ** 2
    C = 2.0 * np.sqrt(A_s * A0) / fr
    Z = (fr2 / A_s)[:, None] * (1j * omega[None, :] - (fric / A_s)[:, None])  # (V, K)
    gamma = np.sqrt(Z * (1j * omega[None, :] * C[:, None]))
    gL = gamma * (N * h)[:, None]
    return gamma, Z / gamma, np.cosh(gL), np.sinh(gL)


def _harmonic_solve(net: Network, N: np.ndarray, h: np.ndarray, A0: np.ndarray,
                    fr: np.ndarray, Yt: np.ndarray, fric: float, fr2: float, omega: np.ndarray,
                    q_in_h: np.ndarray, p_la_h: np.ndarray, ends: np.ndarray
                    ) -> tuple[np.ndarray, ...]:
    """Inlet harmonics (p0, q0) of every vessel, (V, K), and its line constants.

    ``Yt`` (T, 4, K) holds the trees' admittances (y11, y12, y21, y22) at ``omega`` (K,);
    ``q_in_h``, ``p_la_h`` (K,) the harmonics of the MPA inflow and left-atrial pressure.
    Returns (gamma, Zc, ch, sh, p0, q0), each (V, K)."""
    K = omega.size
    V = net.n_vessels
    gamma, Zc, ch, sh = line_constants(N, h, A0, fr, fric, fr2, omega, ends)

    # rows of pL and qL in terms of the unknowns (p0, q0) of the vessel
    def p_end(v):
        return ((2 * v, ch[v]), (2 * v + 1, -Zc[v] * sh[v]))

    def q_end(v):
        return ((2 * v, -sh[v] / Zc[v]), (2 * v + 1, ch[v]))

    M = np.zeros((K, 2 * V, 2 * V), dtype=complex)
    rhs = np.zeros((K, 2 * V), dtype=complex)
    row = 0

    def put(terms, scale=1.0):
        for col, coef in terms:
            M[:, row, col] += scale * coef

    M[:, row, 2 * net.inflow + 1] = 1.0
    rhs[:, row] = q_in_h
    row += 1
    for v in net.la_outlets:
        M[:, row, 2 * v] = 1.0
        rhs[:, row] = p_la_h
        row += 1
    for p in net.junction_parents:
        d1, d2 = net.daughters[p]
        for d in (d1, d2):
            put(p_end(p))
            M[:, row, 2 * d] -= 1.0
            row += 1
        put(q_end(p))
        M[:, row, 2 * d1 + 1] -= 1.0
        M[:, row, 2 * d2 + 1] -= 1.0
        row += 1
    ta = net.terminal_arteries
    tv = net.paired_vein[ta]
    for t, (a, v) in enumerate(zip(ta, tv)):
        for side, (y_a, y_v) in ((a, (Yt[t, 0], Yt[t, 1])), (v, (Yt[t, 2], Yt[t, 3]))):
            put(q_end(side))
            put(p_end(a), -y_a)
            put(p_end(v), -y_v)
            row += 1
    if row != 2 * V:
        raise ValueError(f"network gives {row} equations for {2 * V} unknowns")
    sol = np.linalg.solve(M, rhs[..., None])[..., 0]  # (K, 2V)
    return gamma, Zc, ch, sh, sol[:, 0::2].T, sol[:, 1::2].T


def periodic_state(net: Network, noff: np.ndarray, N: np.ndarray, h: np.ndarray,
                   A0: np.ndarray, fr: np.ndarray, y: np.ndarray, k: float, fric: float,
                   fr2: float, q_in: np.ndarray, p_la: np.ndarray, ends: np.ndarray,
                   flows: np.ndarray, n_harmonics: int = N_HARMONICS) -> PeriodicState:
    """Periodic solution of the linearised network plus the steady state.

    Parameters
    ----------
    net : Network
    noff, N, h, A0, fr : ndarray (V,)
        Node offsets, intervals, grid spacing, reference area and pressure scale per vessel.
    y : ndarray (T, 4, nt)
        Tree impulse responses (y11, y12, y21, y22) of the solver.
    k, fric, fr2 : float
        Time step, friction coefficient and Froude number squared (nondimensional).
    q_in, p_la : ndarray (nt,)
        MPA inflow and left-atrial pressure at t = s k, s < nt (nondimensional).
    ends, flows : ndarray (V, 2), (V,)
        Steady end pressures and flows (:func:`model.solver.steady_state`).
    n_harmonics : int
        Harmonics of the linear solution.

    Returns
    -------
    PeriodicState
    """
    nt = q_in.size
    K = min(n_harmonics, nt // 2 - 1)
    omega = 2.0 * np.pi * np.arange(1, K + 1) / (nt * k)  # (K,)
    Yt = k * np.fft.rfft(y, axis=-1)[..., 1:K + 1]  # (T, 4, K)
    gamma, Zc, ch, sh, p0, q0 = _harmonic_solve(net, N, h, A0, fr, Yt, fric, fr2, omega,
                                                _harmonics(q_in, K), _harmonics(p_la, K),
                                                ends)
    V = net.n_vessels
    ta = net.terminal_arteries
    tv = net.paired_vein[ta]

    n_nodes = int((N + 1).sum())
    pressure = np.empty(n_nodes)
    flow = np.empty(n_nodes)
    for v in range(V):
        x = np.arange(N[v] + 1) * h[v]
        gx = gamma[v][None, :] * x[:, None]  # (nodes, K)
        cx, sx = np.cosh(gx), np.sinh(gx)
        pj = cx * p0[v] - Zc[v] * sx * q0[v]
        qj = -sx * p0[v] / Zc[v] + cx * q0[v]
        sl = slice(noff[v], noff[v] + N[v] + 1)
        pressure[sl] = np.linspace(ends[v, 0], ends[v, 1], N[v] + 1) + 2.0 * pj.real.sum(1)
        flow[sl] = flows[v] + 2.0 * qj.real.sum(1)

    def series(mean, amplitudes):
        spec = np.zeros(nt // 2 + 1, dtype=complex)
        spec[1:K + 1] = nt * amplitudes
        return mean + np.fft.irfft(spec, nt)

    history = np.empty((ta.size, 2, nt))
    for t, (a, v) in enumerate(zip(ta, tv)):
        for c, side in enumerate((a, v)):
            history[t, c] = series(ends[side, 1],
                                   ch[side] * p0[side] - Zc[side] * sh[side] * q0[side])
    inlet = series(ends[net.inflow, 0], p0[net.inflow])
    return PeriodicState(pressure, flow, history, inlet)
