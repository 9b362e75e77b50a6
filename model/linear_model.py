"""The linearised model as a :class:`~model.solver.Solution`: the solver's cheap companion.

:func:`linear_solution` takes the arguments of :func:`model.solver.simulate` and returns a
solution of the same layout (512 samples, 3 locations, 27 vessels) from the network linearised
about its steady state (:mod:`model.linear_network`): the steady (mean-flow) state plus the
first ``n_harmonics`` harmonics of the periodic solution of the linear transmission-line
network. The trees enter through their admittances at those harmonics only
(:func:`model.structured_tree.grand_admittance` at ``2 (K + 1)`` samples per period), which
are exactly the solver's (the discrete transform of its impulse responses at the same
harmonics), so the linear model has the trees' discrete structure: the number of vessels of
each tree is an integer function of alpha, beta and r_min, and the split of flow between the
eight trees jumps where a generation appears or disappears, in the solver and in this model
alike.

What it leaves out is the nonlinear part (convective terms, the pressure-area law beyond its
tangent at the mean pressure, the scheme's dispersion). The surrogates of
:mod:`model.uq.accurate` can fit the solver's departure from this model (``low_fidelity``),
which is smoother in the parameters than the solver's outputs themselves.

Units: nondimensional inside (as :mod:`model.kernels`); the solution in mmHg, mL/s and cm^2.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from .boundary import ML_S_PER_L_MIN, period_mean
from .linear_network import N_HARMONICS, _harmonic_solve, _harmonics
from .params import ModelParameters
from .solver import Coefficients, Solution, _compile, prepare_inputs, steady_state
from .structured_tree import grand_admittance
from .units import DYN_PER_MMHG, SAMPLES_PER_PERIOD

#: Smallest factor sqrt(A / A0) = 1 + P / fr the linear model's areas take (the linear
#: pressure can fall below -fr in extreme corners of the prior, where A would vanish).
MIN_AREA_FACTOR = 0.05


def tree_admittances(inputs, n_harmonics: int = N_HARMONICS) -> np.ndarray:
    """The trees' admittances (y11, y12, y21, y22) at harmonics 0..K, (T, 4, K + 1),
    nondimensional (``[Q_art; Q_ven] = Y [P_art; P_ven]``, flows into the tree)."""
    net, sc = inputs.network, inputs.scales
    out = np.empty((net.terminal_arteries.size, 4, n_harmonics + 1), dtype=complex)
    for t, a in enumerate(net.terminal_arteries):
        _, Y = grand_admittance(float(net.radius[a]), inputs.point, inputs.settings,
                                n_samples=2 * (n_harmonics + 1), blood=inputs.blood,
                                period_s=inputs.period_s)
        out[t] = Y[:n_harmonics + 1].reshape(-1, 4).T / sc.admittance
    return out


def linear_solution(params: Mapping[str, float] | ModelParameters | None = None, *,
                    n_harmonics: int = N_HARMONICS, **kwargs) -> Solution:
    """The linearised model's periodic solution, laid out as :func:`~model.solver.simulate`'s.

    Parameters
    ----------
    params, **kwargs
        As for :func:`model.solver.simulate` (preset or settings, boundary inputs, waveforms,
        network, blood, period).
    n_harmonics : int
        Harmonics kept (the MPA inflow's energy above the 64th is ~1e-5 of it).

    Returns
    -------
    Solution
        ``periods = 0`` and an empty ``sse_history``: no period was integrated.

    Raises
    ------
    ParameterError
        Invalid parameters or boundary inputs (the checks of :func:`simulate`).
    """
    t_start = time.perf_counter()
    inp = prepare_inputs(params, **kwargs)
    net, sc, settings = inp.network, inp.scales, inp.settings
    nt = settings.steps_per_period
    K = min(int(n_harmonics), SAMPLES_PER_PERIOD // 2 - 1)
    k = sc.period_nd(inp.period_s) / nt
    m = _compile(net, inp.point, settings, k, sc)
    coef = Coefficients.of(inp, k)
    Yt = tree_admittances(inp, K)
    q_in = inp.inflow_ml_s[:nt] / sc.flow
    p_la = inp.la_pressure_mmhg[:nt] * DYN_PER_MMHG / sc.pressure
    ends, flows = steady_state(net, m, None, k, coef.fric, coef.fr2, float(q_in.mean()),
                               float(p_la.mean()), conductance=Yt[:, 0, 0].real)
    omega = 2.0 * np.pi * np.arange(1, K + 1) / (nt * k)
    gamma, Zc, _ch, _sh, p0, q0 = _harmonic_solve(
        net, m.N, m.hv, m.A0v, m.frv, Yt[..., 1:], coef.fric, coef.fr2, omega,
        _harmonics(q_in, K), _harmonics(p_la, K), ends)

    # harmonics at the recorded nodes (x = 0, mid, L), then one period of 512 samples at
    # t = s T / 512, s = 1..512 (the solver's output times)
    length = m.N * m.hv
    x = m.x_cm / sc.length  # (3, V)
    gx = gamma[None, :, :] * x[:, :, None]  # (3, V, K)
    cx, sx = np.cosh(gx), np.sinh(gx)
    ph = cx * p0[None] - Zc[None] * sx * q0[None]
    qh = -sx * p0[None] / Zc[None] + cx * q0[None]
    n = SAMPLES_PER_PERIOD

    def series(mean: np.ndarray, amp: np.ndarray) -> np.ndarray:  # -> (512, 3, V)
        spec = np.zeros(amp.shape[:-1] + (n // 2 + 1,), dtype=complex)
        spec[..., 1:K + 1] = n * amp
        vals = mean[..., None] + np.fft.irfft(spec, n, axis=-1)
        return np.moveaxis(np.roll(vals, -1, axis=-1), -1, 0)

    p_mean = ends[:, 0][None] + (ends[:, 1] - ends[:, 0])[None] * x / length[None]
    P = series(p_mean, ph)
    Q = series(np.broadcast_to(flows, x.shape), qh)
    factor = np.maximum(1.0 + P / m.frv, MIN_AREA_FACTOR)
    area = m.A0v * factor**2 * sc.length**2
    t_cycle = np.arange(1, n + 1) * inp.period_s / n
    given = {key: v for key, v in inp.boundary.as_dict().items() if v is not None}
    boundary_used = {
        "cardiac_output_l_min": period_mean(inp.inflow_ml_s) / ML_S_PER_L_MIN,
        "la_mean_pressure_mmhg": period_mean(inp.la_pressure_mmhg),
        "set": given,
    }
    wall = time.perf_counter() - t_start
    return Solution(inp.point, settings, net, t_cycle, P * sc.pressure / DYN_PER_MMHG,
                    Q * sc.flow, area, m.x_cm, 0, (), wall, {"linear_model_s": wall},
                    inp.inflow_ml_s, inp.la_pressure_mmhg, boundary_used, inp.period_s,
                    inp.blood)
