"""Parameters, presets and the network tables."""

import math

import numpy as np
import pytest

import model
from model.params import ParameterError, validate
from model.units import SCALES


def test_nominal_point_and_bounds():
    nom = model.nominal()
    assert list(nom) == ["K_A", "K_ST", "K_V", "alpha", "beta", "lrr_A", "lrr_V", "r_min"]
    assert list(nom.values()) == [7.0e5, 2.0e5, 6.0e5, 0.83, 0.67, 26, 15, 0.0085]
    b = model.bounds()
    assert b["K_A"] == (5.6e5, 1.04e6)
    assert b["beta"] == (0.60, 0.70)
    assert b["r_min"] == (1e-3, 1e-2)
    for name, (lo, hi) in b.items():
        assert lo <= nom[name] <= hi


@pytest.mark.parametrize(
    "name, value, fragment",
    [
        ("K_A", 2.0e6, "K_A = 2e+06 is outside its prior range [560000, 1.04e+06]"),
        ("alpha", 0.5, "alpha = 0.5 is outside its prior range [0.8, 0.92]"),
        ("r_min", 0.05, "outside its prior range [0.001, 0.01] cm"),
    ],
)
def test_outside_prior_names_parameter_value_and_range(name, value, fragment):
    with pytest.raises(ParameterError, match=fragment.replace("+", r"\+").replace("[", r"\[")):
        validate({name: value})
    # The explicit opt-in accepts it.
    assert getattr(validate({name: value}, allow_outside_prior=True), name) == value


@pytest.mark.parametrize(
    "name, value",
    [("K_A", 0.0), ("K_ST", -1.0), ("K_V", float("nan")), ("alpha", 1.0), ("beta", 1.2),
     ("r_min", 0.3), ("lrr_A", -3.0), ("alpha", float("inf"))],
)
def test_impossible_values_always_refused(name, value):
    with pytest.raises(ParameterError, match=name):
        validate({name: value}, allow_outside_prior=True)


def test_unknown_and_malformed():
    with pytest.raises(ParameterError, match="unknown parameter 'K_X'"):
        validate({"K_X": 1.0})
    with pytest.raises(ParameterError, match="not a number"):
        validate({"alpha": "abc"})


def test_scales_match_spec():
    assert math.isclose(SCALES.froude2, 0.10193679918, rel_tol=1e-10)
    assert math.isclose(SCALES.reynolds, 329.6875, rel_tol=1e-12)
    assert math.isclose(SCALES.pressure, 1034.955, rel_tol=1e-12)
    assert math.isclose(SCALES.admittance * 103.4955, 1.0, rel_tol=1e-12)
    assert math.isclose(SCALES.period_nd(), 8.5)


def test_reference_grid_sizes():
    net = model.load_network("reference")
    N, h = net.grid_points(model.preset("reference"))
    expected = [43, 25, 57, 21, 12, 23, 19, 19, 13, 11, 9, 21, 14, 11, 15,
                21, 12, 23, 19, 19, 13, 11, 9, 21, 14, 17, 11]
    assert N.tolist() == expected
    assert np.all(h == 0.1)


def test_corrected_grid_is_exact_length():
    net = model.load_network("paper")
    N, h = net.grid_points(model.preset("corrected"))
    np.testing.assert_allclose(N * h, net.length, rtol=1e-14)
    assert np.all(np.abs(h - 0.1) < 0.03)


def test_network_topology_and_geometry_differences():
    ref = model.load_network("reference")
    pap = model.load_network("paper")
    assert ref.junction_parents.tolist() == [0, 1, 2, 3, 4, 5, 6, 15, 16, 17, 18]
    assert ref.terminal_arteries.tolist() == list(range(7, 15))
    assert ref.paired_vein[7:15].tolist() == list(range(19, 27))
    assert ref.la_outlets.tolist() == [15, 16, 17, 18]
    assert ref.inflow == 0
    np.testing.assert_array_equal(ref.daughters, pap.daughters)
    # Q6: code daughter veins have the artery radii; the paper's table does not.
    np.testing.assert_array_equal(ref.radius[19:27], ref.radius[7:15])
    assert pap.radius[19] == 0.576 and pap.length[10] == 0.75 and ref.length[10] == 0.95


def test_presets():
    ref, cor = model.preset("reference"), model.preset("corrected")
    assert ref.network == "reference" and cor.network == "paper"
    assert ref.ghost_flux_factor == 1.0 and cor.ghost_flux_factor == 1.1
    assert model.preset() == cor
    with pytest.raises(ValueError, match="unknown preset"):
        model.preset("fast")
    with pytest.raises(ValueError, match="unknown setting"):
        model.preset("reference", gamma_profile=9)


