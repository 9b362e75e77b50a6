"""Cardiac output and mean left-atrial pressure as model inputs (model.boundary).

Physics: the mean MPA flow is the set cardiac output, the venous outlets' mean pressure the set
left-atrial pressure, mean PA pressure rises with both, and the readout's PVR is
(mPAP - LAP) / CO of the solver's own outputs. Unset inputs leave the waveforms untouched.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.state import compute_readout
from model import io
from model.boundary import (
    BOUNDARY_SPECS,
    BoundaryInputs,
    apply_boundary,
    period_mean,
    validate_boundary,
)
from model.cli import main
from model.params import ParameterError
from model.records import sample_record
from model.solver import simulate


@pytest.fixture(scope="module")
def runs():
    return {
        "nominal": simulate(),
        "co5": simulate(cardiac_output=5.0),
        "co8": simulate(cardiac_output=8.0),
        "lap15": simulate({"la_mean_pressure": 15.0}),  # also accepted among the parameters
        "lap20_co4": simulate(cardiac_output=4.0, la_mean_pressure=20.0),
    }


def _mpap(sol):
    return float(sol.pressure_mmhg[:, 0, sol.network.inflow].mean())


def _mean_inflow_l_min(sol):
    return float(sol.blood_flow_ml_s[:, 0, sol.network.inflow].mean()) * 60 / 1000


def _la_mean(sol):
    return float(sol.pressure_mmhg[:, 0, sol.network.la_outlets].mean())


def test_unset_inputs_leave_the_waveforms_untouched(runs):
    q, p = io.load_inflow(), io.load_la_pressure()
    q2, p2 = apply_boundary(q, p, BoundaryInputs())
    assert q2 is q and p2 is p
    sol = runs["nominal"]
    assert sol.boundary["set"] == {}
    assert sol.boundary["cardiac_output_l_min"] == pytest.approx(6.861, abs=1e-3)
    assert sol.boundary["la_mean_pressure_mmhg"] == pytest.approx(5.89, abs=0.01)
    np.testing.assert_array_equal(sol.inflow_ml_s, io.resample_period(q, q.size))


@pytest.mark.parametrize("key, co", [("co5", 5.0), ("co8", 8.0), ("lap20_co4", 4.0)])
def test_mean_mpa_flow_is_the_set_cardiac_output(runs, key, co):
    sol = runs[key]
    assert _mean_inflow_l_min(sol) == pytest.approx(co, rel=5e-3)
    assert sol.boundary["set"]["cardiac_output"] == co
    # the shape is kept: the scaled waveform is proportional to the shipped one
    ratio = sol.inflow_ml_s / runs["nominal"].inflow_ml_s
    assert np.nanstd(ratio[np.abs(runs["nominal"].inflow_ml_s) > 1]) < 1e-9


@pytest.mark.parametrize("key, lap", [("lap15", 15.0), ("lap20_co4", 20.0)])
def test_venous_outlets_sit_at_the_set_left_atrial_pressure(runs, key, lap):
    sol = runs[key]
    assert abs(_la_mean(sol) - lap) < 0.1
    # the pulsatile part is kept
    dp = sol.la_pressure_mmhg - runs["nominal"].la_pressure_mmhg
    assert np.ptp(dp) < 1e-9


def test_mean_pa_pressure_rises_with_cardiac_output_and_left_atrial_pressure(runs):
    assert _mpap(runs["co5"]) < _mpap(runs["nominal"]) < _mpap(runs["co8"])
    assert _mpap(runs["lap15"]) > _mpap(runs["nominal"]) + 5.0
    # total flow still returns to the atrium (mass conservation, +-0.2 %)
    for sol in runs.values():
        back = sol.blood_flow_ml_s[:, 0, sol.network.la_outlets].sum(axis=1).mean()
        assert back == pytest.approx(sol.blood_flow_ml_s[:, 0, sol.network.inflow].mean(),
                                     rel=2e-3)


def test_readout_pvr_is_mpap_minus_lap_over_co_of_the_solver(runs):
    sol = runs["lap20_co4"]
    record = sample_record(sol, sol.params, sol.settings, include_distal=False)
    r = compute_readout(record, list(sol.network.names), sol.network.la_outlets)
    expected = (_mpap(sol) - _la_mean(sol)) / _mean_inflow_l_min(sol)
    assert r.pvr_wood == pytest.approx(expected, rel=2e-3)
    assert r.cardiac_output == pytest.approx(4.0, rel=5e-3)


def test_a_user_waveform_is_rescaled_too():
    t = np.linspace(0.0, 1.0, io.WAVEFORM_SAMPLES)
    q = 80.0 + 60.0 * np.sin(2 * np.pi * t)
    q2, _ = apply_boundary(q, io.load_la_pressure(), validate_boundary({"cardiac_output": 5}))
    assert period_mean(q2) == pytest.approx(5.0 * 1000 / 60, rel=1e-12)


@pytest.mark.parametrize("values, message", [
    ({"cardiac_output": 12.0}, "cardiac_output = 12 L/min is outside its prior [3.5, 8.5]"),
    ({"la_mean_pressure": -3.0}, "la_mean_pressure = -3.0 mmHg is physically impossible"),
    ({"la_mean_pressure": "x"}, "la_mean_pressure = 'x' is not a number"),
    ({"cardiac_outpt": 5.0}, "unknown boundary input 'cardiac_outpt'"),
])
def test_bad_boundary_inputs_are_refused_by_name(values, message):
    with pytest.raises(ParameterError, match=message.replace("[", r"\[").replace("]", r"\]")):
        validate_boundary(values)


def test_outside_the_prior_with_the_flag():
    b = validate_boundary({"cardiac_output": 12.0}, allow_outside_prior=True)
    assert b.cardiac_output == 12.0
    assert BOUNDARY_SPECS["cardiac_output"].unit == "L/min"


def test_cli_takes_the_boundary_inputs(tmp_path, capsys):
    assert main(["simulate", "cardiac_output=5.0", "la_mean_pressure=15"]) == 0
    out = capsys.readouterr().out
    assert "mean MPA flow 83.33 mL/s" in out
    assert "cardiac output 5.00 L/min, mean left-atrial pressure 15.00 mmHg" in out
    assert main(["simulate", "cardiac_output=20"]) == 2
    assert "cardiac_output = 20 L/min is outside its prior" in capsys.readouterr().err


def test_boundary_inputs_can_be_design_dimensions():
    from model.settings import resolve
    from model.uq.ensemble import model_evaluate
    from model.uq.sampling import check_bounds, parse_bounds, training_validation_design

    b = check_bounds(parse_bounds(["cardiac_output=3.5:8.5", "la_mean_pressure=4:22"]))
    assert list(b)[-2:] == ["cardiac_output", "la_mean_pressure"] and len(b) == 10
    d = training_validation_design(8, 0, b, seed=1)
    assert d.training.shape == (8, 10) and d.names[-1] == "la_mean_pressure"
    with pytest.raises(ParameterError, match="outside its prior"):
        check_bounds({"cardiac_output": (2.0, 8.0)})
    point = dict(zip(d.names, d.training[0], strict=True))
    record = model_evaluate(point, settings=resolve("corrected"), include_distal=False)
    mpa = record["flow"][0, 0].mean() * 60 / 1000
    assert mpa == pytest.approx(point["cardiac_output"], rel=5e-3)
