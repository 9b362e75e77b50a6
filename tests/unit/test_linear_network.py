"""The linearised frequency-domain network against the nonlinear solver at small pulses."""

import numpy as np
import pytest

import model
from model import io
from model.linear_network import periodic_state
from model.solver import _compile, simulate, steady_state, tree_impulse_responses
from model.units import DYN_PER_MMHG, PERIOD_S, SAMPLES_PER_PERIOD, SCALES, Blood


def _linear_state(settings, q_in, n_harmonics=64):
    """The nominal network's linear periodic state for an inflow (8193,) [mL/s]."""
    net = io.load_network(settings.network)
    point = model.validate({})
    nt = settings.steps_per_period
    k = SCALES.period_nd(PERIOD_S) / nt
    m = _compile(net, point, settings, k)
    y = tree_impulse_responses(net, point, settings)
    fric = -2.0 * np.pi * (Blood().gamma + 2.0) / SCALES.reynolds
    p_la = io.resample_period(io.load_la_pressure(None), nt + 1)
    q_nd = q_in[:nt] / SCALES.flow
    p_la_nd = p_la[:nt] * DYN_PER_MMHG / SCALES.pressure
    ends, flows = steady_state(net, m, y, k, fric, SCALES.froude2, q_nd.mean(),
                               p_la_nd.mean())
    lin = periodic_state(net, m.noff, m.N, m.hv, m.A0v, m.frv, y, k, fric, SCALES.froude2,
                         q_nd, p_la_nd, ends, flows, n_harmonics=n_harmonics)
    return lin, net, m, q_nd, p_la_nd


def _linear_inlet_pressure(q_in, settings):
    """MPA inlet pressure [mmHg] of the linear model at the solver's output samples."""
    lin = _linear_state(settings, q_in)[0]
    nt = settings.steps_per_period
    every = nt // SAMPLES_PER_PERIOD
    samples = (np.arange(1, SAMPLES_PER_PERIOD + 1) * every) % nt  # the solver's output times
    return lin.inlet_pressure[samples] * SCALES.pressure / DYN_PER_MMHG


@pytest.mark.parametrize("eps", [0.05])
def test_linear_network_predicts_small_pulses_of_the_nonlinear_solver(eps):
    # Scale the pulsatile part of the inflow down: the nonlinear limit cycle's MPA pulse
    # must approach the linear prediction (convective terms, the mean-area linearisation
    # and the scheme's dispersion leave a few per cent).
    settings = model.preset("corrected", convergence_tol_mmhg2=1e-4)
    q = io.resample_period(io.load_inflow("reconstructed"), settings.steps_per_period + 1)
    q_small = q.mean() + eps * (q - q.mean())
    sol = simulate(settings=settings, inflow=q_small)
    p_nl = sol.pressure_mmhg[:, 0, sol.network.inflow]
    p_lin = _linear_inlet_pressure(q_small, settings)
    pulse_nl = p_nl - p_nl.mean()
    pulse_lin = p_lin - p_lin.mean()
    rel = np.sqrt(np.mean((pulse_nl - pulse_lin) ** 2)) / np.sqrt(np.mean(pulse_lin**2))
    assert rel < 0.05, rel
    # the pulse is not trivially small or flat: it has the shape of a PA pressure pulse
    assert pulse_lin.max() - pulse_lin.min() > 0.5  # mmHg at 5 % of the nominal pulse


def test_linear_state_satisfies_the_boundary_data():
    # At t = 0 the linear state carries the prescribed MPA inflow and LA pressure.
    settings = model.preset("corrected")
    nt = settings.steps_per_period
    q = io.resample_period(io.load_inflow("reconstructed"), nt + 1)
    lin, net, m, q_nd, p_la_nd = _linear_state(settings, q, n_harmonics=nt // 2)
    # with all harmonics (but Nyquist's) the boundary values at t = 0 are the data's
    def band_limited_start(x):
        spec = np.fft.rfft(x)
        spec[-1] = 0.0
        return np.fft.irfft(spec, x.size)[0]

    assert lin.flow[m.noff[net.inflow]] == pytest.approx(band_limited_start(q_nd), rel=1e-9)
    for v in net.la_outlets:
        assert lin.pressure[m.noff[v]] == pytest.approx(band_limited_start(p_la_nd),
                                                         abs=1e-9)
    # junctions: pressure continuous, flow conserved at t = 0
    for p in net.junction_parents:
        end_p = m.noff[p] + m.N[p]
        for d in net.daughters[p]:
            assert lin.pressure[m.noff[d]] == pytest.approx(lin.pressure[end_p], abs=1e-9)
        q_d = sum(lin.flow[m.noff[d]] for d in net.daughters[p])
        assert q_d == pytest.approx(lin.flow[end_p], abs=1e-9)


def test_failed_linear_start_falls_back_to_the_steady_state(monkeypatch):
    # A linear start that the scheme cannot take (here: flows 50x too large, a CFL
    # violation in the first period) is replaced by the steady start, and recorded.
    from dataclasses import replace

    import model.solver as solver

    real = solver.periodic_state

    def broken(*args, **kwargs):
        lin = real(*args, **kwargs)
        return replace(lin, flow=50.0 * lin.flow)

    monkeypatch.setattr(solver, "periodic_state", broken)
    sol = simulate(preset="corrected")
    assert sol.timings["initial_state"].startswith("steady: the linearised periodic start "
                                                   "failed (CFL condition violated")
    assert sol.settings.initial_state == "steady"
    monkeypatch.setattr(solver, "periodic_state", real)
    ref = simulate(settings=model.preset("corrected", initial_state="steady"))
    np.testing.assert_allclose(sol.pressure_mmhg, ref.pressure_mmhg, atol=1e-12)
