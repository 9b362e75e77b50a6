"""The multiscale forward model against the reference output, conservation, refinement."""

import gzip

import numpy as np
import pytest

import model
from model.errors import CFLError, MatchingNewtonError, NoPeriodicConvergenceError
from model.network import from_table
from model.solver import LOCATIONS, simulate


@pytest.fixture(scope="module")
def reference_table():
    import csv
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "data" / "nominal_reference.csv.gz"
    with gzip.open(path, "rt") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for name in ("pressure_mmHg", "flow_ml_s", "area_cm2", "time_in_cycle_s"):
        arr = np.array([float(r[name]) for r in rows])
        # rows are ordered (time, location, vessel)
        out[name] = arr.reshape(512, 3, 27)
    assert [r["vessel_name"] for r in rows[:2]] == ["MPA", "LPA"]
    assert rows[27]["location"] == "mid"
    return out


@pytest.fixture(scope="module")
def reference_run():
    return simulate(preset="reference")


@pytest.fixture(scope="module")
def corrected_run():
    return simulate()


@pytest.mark.reference
def test_reference_preset_reproduces_published_output(reference_run, reference_table):
    sol = reference_run
    assert sol.periods == 6  # converged after 5, the 6th written
    np.testing.assert_allclose(sol.time_in_cycle_s, reference_table["time_in_cycle_s"][:, 0, 0],
                               atol=1e-9)
    dp = sol.pressure_mmhg - reference_table["pressure_mmHg"]
    rms_p = np.sqrt(np.mean(dp**2, axis=0))
    dq = sol.flow_ml_s - reference_table["flow_ml_s"]
    peak = np.abs(reference_table["flow_ml_s"]).max(axis=0)
    rms_q = np.sqrt(np.mean(dq**2, axis=0)) / peak
    # A faithful port reaches ~1e-7 mmHg; anything above 1e-3 is a misread of the method.
    assert rms_p.max() < 1e-5, rms_p.max()
    assert rms_q.max() < 1e-6, rms_q.max()
    np.testing.assert_allclose(sol.area_cm2, reference_table["area_cm2"], rtol=1e-7)


@pytest.mark.reference
def test_reference_summary_values(reference_run):
    p = reference_run.pressure_mmhg[:, 0, 0]
    assert (round(p.max(), 1), round(p.min(), 1), round(p.mean(), 1)) == (38.1, 5.4, 17.2)
    assert reference_run.blood_flow_ml_s[:, 0, 0].mean() == pytest.approx(114.35, abs=0.01)


def test_corrected_preset_conserves_mean_flow(corrected_run):
    q = corrected_run.blood_flow_ml_s
    q_in = q[:, 0, corrected_run.network.inflow].mean()
    q_out = q[:, 0, corrected_run.network.la_outlets].sum(axis=1).mean()
    assert abs(q_out - q_in) / q_in < 2e-3
    # and at every junction the mean flows balance at the half-step level of the scheme
    net = corrected_run.network
    for p in net.junction_parents:
        d1, d2 = net.daughters[p]
        qp = q[:, 2, p].mean()
        qd = q[:, 0, d1].mean() + q[:, 0, d2].mean()
        assert abs(qp - qd) < 5e-3 * abs(qp)


def test_corrected_preset_is_periodic_and_physiological(corrected_run):
    sol = corrected_run
    assert sol.sse_history[-1] < sol.settings.convergence_tol_mmhg2
    p = sol.pressure_mmhg[:, 0, 0]
    # Q1 fixed: physical tree frequencies give a normal resting PA pulse (about 25/10)
    assert 20 < p.max() < 32 and 7 < p.min() < 13
    assert p.mean() == pytest.approx(17.1, abs=0.5)


@pytest.fixture(scope="module")
def limit_cycle():
    """Corrected nominal run from the steady state, without acceleration, until the
    period-to-period change is 5000x below the preset's tolerance."""
    return simulate(settings=model.preset("corrected", initial_state="steady",
                                          period_extrapolation=False,
                                          convergence_tol_mmhg2=1e-5))


def _assert_same_cycle(sol, ref):
    rms = np.sqrt(((sol.pressure_mmhg - ref.pressure_mmhg) ** 2).mean(axis=0))
    assert rms.max() < 0.01  # mmHg, at every vessel and location
    q = sol.blood_flow_ml_s[:, 0, 0].mean()
    assert q == pytest.approx(ref.blood_flow_ml_s[:, 0, 0].mean(), rel=1e-4)


def test_period_extrapolation_lands_on_the_limit_cycle(limit_cycle):
    # From the steady state, the jump along the slow mode (mean volume relaxing through
    # the trees) gives the same periodic state in fewer periods.
    fast = simulate(settings=model.preset("corrected", initial_state="steady"))
    assert fast.timings["extrapolations"] >= 1
    assert fast.periods <= limit_cycle.periods - 5
    _assert_same_cycle(fast, limit_cycle)


def test_linear_periodic_start_is_on_the_limit_cycle(corrected_run, limit_cycle):
    # The linearised network's periodic state leaves so little transient that the first
    # two periods already agree within the tolerance, and they are the limit cycle.
    assert corrected_run.settings.initial_state == "periodic"
    assert corrected_run.periods == 2
    assert corrected_run.timings["extrapolations"] == 0
    _assert_same_cycle(corrected_run, limit_cycle)


def test_single_mode_ratio_detects_one_geometric_mode():
    from model.solver import single_mode_ratio

    rng = np.random.default_rng(0)
    mode = rng.normal(size=512)
    assert single_mode_ratio(0.5 * mode, mode) == pytest.approx(0.5)
    assert single_mode_ratio(0.5 * mode, None) is None
    # a change still carrying a transient of its own is not extrapolated
    assert single_mode_ratio(0.5 * mode + 0.5 * rng.normal(size=512), mode) is None
    # growth or oscillation is never extrapolated
    assert single_mode_ratio(1.2 * mode, mode) is None
    assert single_mode_ratio(-0.5 * mode, mode) is None


def test_solution_is_labelled(corrected_run):
    ds = corrected_run.to_xarray()
    assert ds.pressure.dims == ("time", "location", "vessel")
    assert list(ds.location.values) == list(LOCATIONS)
    assert ds.vessel.values[19] == "LIV_D1"
    assert ds.attrs["periods"] == corrected_run.periods
    # venous blood flow toward the atrium is positive in the labelled data
    assert float(ds.flow.sel(vessel="LIV", location="proximal").mean()) > 0


def test_failure_is_loud():
    with pytest.raises(NoPeriodicConvergenceError,
                       match=r"no periodic convergence .* after 2 periods") as info:
        simulate(settings=model.preset("reference", max_periods=2))
    assert info.value.period == 2 and len(info.value.sse_history) == 1
    # a time step far beyond the CFL limit is detected and named
    with pytest.raises(CFLError, match=r"CFL condition violated .* in vessel \w+ at t =") as info:
        simulate(settings=model.preset("reference", steps_per_period=1024))
    exc = info.value
    assert exc.vessel in model.load_network().names and exc.period == exc.step // 1024 + 1
    assert f"in vessel {exc.vessel} at t = {exc.time_s:.5f} s (period {exc.period}, " \
        f"step {exc.step})" in str(exc)


def test_bad_parameters_refused_before_work():
    with pytest.raises(model.ParameterError, match="K_V = 5e\\+06 is outside"):
        simulate({"K_V": 5e6})


def _two_vessel_network():
    rows = [
        {"index": "0", "name": "A", "kind": "artery", "length_cm": "4.0", "radius_cm": "1.0",
         "parent": "", "paired_vein": "V"},
        {"index": "1", "name": "V", "kind": "vein", "length_cm": "4.0", "radius_cm": "1.0",
         "parent": "", "paired_vein": ""},
    ]
    return from_table(rows, "two-vessel test")


@pytest.mark.parametrize("preset, order", [("corrected", 2.0), ("reference", 1.0)])
def test_single_vessel_convergence_order(preset, order):
    """Artery and vein joined by a resistance, smooth inflow and left-atrial pressure: grid
    refinement at fixed CFL (dx and dt halved together). The corrected preset converges at
    second order; the reference preset is first order, because its LA half step takes the
    old-time sample and its ghost fluxes lack the 11/10 factor (Q3)."""
    net = _two_vessel_network()
    results = []
    for level, pts in enumerate((5, 10, 20, 40)):
        nt = 4096 * 2**level
        s = model.preset(preset, points_per_cm=float(pts), steps_per_period=nt,
                         convergence_tol_mmhg2=1e-12, max_periods=80)
        t = np.linspace(0.0, 1.0, nt + 1)
        q = 80.0 + 60.0 * np.sin(2 * np.pi * t) + 20.0 * np.cos(4 * np.pi * t)
        la = 6.0 + 2.0 * np.sin(2 * np.pi * t)
        k = 8.5 / nt
        G = 0.05  # nondimensional conductance of the outlet resistance
        y = np.zeros((1, 4, nt))
        y[0, :, 0] = np.array([1.0, -1.0, -1.0, 1.0]) * G / k
        sol = simulate(settings=s, network=net, inflow=q, la=la, impulse_responses=y)
        results.append(sol.pressure_mmhg.reshape(512, -1))
    errors = [np.abs(results[i] - results[i + 1]).max() for i in range(len(results) - 1)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - order) < 0.15), (errors, orders)


# A prior sample (paper geometry, low K_ST behind a stiff vein) whose ghost-point matching
# equations lose their root in the first period (numerics §3.6 as written); the characteristic
# matching of the corrected preset solves it.
STIFF_VEIN_POINT = {"K_A": 872556.3006103039, "K_ST": 196006.46561011672,
                    "K_V": 980605.680225417, "alpha": 0.8853490839898587,
                    "beta": 0.6310395296663046, "lrr_A": 17.645726092159748,
                    "lrr_V": 37.67998557537794, "r_min": 0.002694458614103496}


def test_characteristic_matching_solves_where_the_ghost_system_has_no_root():
    with pytest.raises(MatchingNewtonError, match=r"matching Newton .* vessel LSA_D2 .*\(period 1,"):
        simulate(STIFF_VEIN_POINT, settings=model.preset("corrected", matching="ghost",
                                                         initial_state="steady"))
    with pytest.raises(MatchingNewtonError, match=r"matching Newton .* vessel LSA_D[12] .*\(period 1,"):
        simulate(STIFF_VEIN_POINT, settings=model.preset("corrected", matching="ghost"))
    sol = simulate(STIFF_VEIN_POINT, preset="corrected")
    q = sol.blood_flow_ml_s
    q_in = q[:, 0, sol.network.inflow].mean()
    q_out = q[:, 0, sol.network.la_outlets].sum(axis=1).mean()
    assert abs(q_out - q_in) / q_in < 2e-3
    assert 5.0 < sol.pressure_mmhg[:, 0, 0].mean() < 40.0


def test_a_jump_the_scheme_cannot_take_is_undone(monkeypatch):
    # Make the period after the first extrapolation jump fail (as a CFL violation would):
    # the solver must return to the state before the jump and go on without extrapolating,
    # which is exactly the run without extrapolation.
    from model import kernels

    real = kernels.run_steps
    calls = []

    def failing_after_jump(*args):
        calls.append(args[0])
        if len(calls) == 5:  # the steady start jumps after its 4th period
            err = args[-1][-1]  # the recording (every, samples, nodes, err)
            err[0], err[1], err[2] = kernels.ERR_CFL, 0, args[0]
            return None
        return real(*args)

    monkeypatch.setattr(kernels, "run_steps", failing_after_jump)
    sol = simulate(settings=model.preset("corrected", initial_state="steady"))
    monkeypatch.setattr(kernels, "run_steps", real)
    plain = simulate(settings=model.preset("corrected", initial_state="steady",
                                           period_extrapolation=False))
    assert sol.timings["extrapolations"] == 1
    assert sol.periods == plain.periods
    assert sol.sse_history == plain.sse_history
    np.testing.assert_array_equal(sol.pressure_mmhg, plain.pressure_mmhg)


def test_blood_and_period_are_explicit():
    """The blood properties and the period are arguments of simulate (no hidden Blood()):
    the defaults give the default run bit for bit, a more viscous blood a higher pressure."""
    from model.units import PERIOD_S, Blood

    settings = model.preset("reference", max_periods=3, convergence_tol_mmhg2=1e6)
    base = simulate(settings=settings)
    same = simulate(settings=settings, blood=Blood(), period_s=PERIOD_S)
    assert np.array_equal(base.pressure_mmhg, same.pressure_mmhg)
    assert base.blood == Blood() and base.period_s == PERIOD_S
    thick = simulate(settings=settings, blood=Blood(mu=0.045))
    assert thick.blood.mu == 0.045
    assert thick.pressure_mmhg[:, 0, 0].mean() > base.pressure_mmhg[:, 0, 0].mean() + 0.1
    from model.qoi import wall_shear_stress

    assert np.array_equal(thick.wall_shear_stress(),
                          wall_shear_stress(thick.blood_flow_ml_s, thick.area_cm2, mu=0.045))
    with pytest.raises(ValueError, match="period_s"):
        simulate(settings=settings, period_s=0.0)
