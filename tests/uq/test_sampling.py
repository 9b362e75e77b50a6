"""Sampling designs: seeding, bounds, stratification, independent validation streams."""

import numpy as np
import pytest

from model.params import ParameterError, bounds
from model.uq.sampling import (
    DESIGNS,
    check_bounds,
    parse_bounds,
    rng_from_seed,
    sample,
    training_validation_design,
    unit_design,
)


def test_seed_zero_is_a_seed():
    # SALib's `if seed:` would treat 0 as no seed; here it reproduces.
    a, b = unit_design(16, 3, "random", seed=0), unit_design(16, 3, "random", seed=0)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, unit_design(16, 3, "random", seed=1))
    rng = np.random.default_rng(5)
    assert rng_from_seed(rng) is rng
    for bad in (1.5, True, "0"):
        with pytest.raises(TypeError):
            rng_from_seed(bad)


@pytest.mark.parametrize("design", DESIGNS)
def test_designs_are_reproducible_and_inside_the_box(design):
    box = check_bounds({"alpha": (0.85, 0.9)})
    X = sample(64, box, design, seed=7)
    np.testing.assert_array_equal(X, sample(64, box, design, seed=7))
    lo = np.array([b[0] for b in box.values()])
    hi = np.array([b[1] for b in box.values()])
    assert X.shape == (64, 8) and np.all((X >= lo) & (X < hi))


def test_lhs_has_one_point_per_stratum_and_sobol_is_balanced():
    u = unit_design(32, 8, "lhs", seed=2)
    for j in range(8):
        assert sorted(np.floor(u[:, j] * 32).astype(int)) == list(range(32))
    s = unit_design(64, 8, "sobol", seed=2)  # a (0, 6, 8)-net in base 2: 4 points per quarter
    for j in range(8):
        assert np.bincount(np.floor(s[:, j] * 4).astype(int)).tolist() == [16] * 4


def test_sobol_of_non_power_of_two_is_a_prefix_without_warning():
    # filterwarnings=error: scipy's balance warning would fail this test.
    big, small = unit_design(2048, 8, "sobol", seed=4), unit_design(1900, 8, "sobol", seed=4)
    np.testing.assert_array_equal(small, big[:1900])


def test_validation_stream_is_independent_of_training():
    a = training_validation_design(1900, 100, seed=0)
    b = training_validation_design(1900, 10, seed=0)
    c = training_validation_design(1900, 0, seed=0)
    assert a.X.shape == (2000, 8) and (a.n_training, a.n_validation) == (1900, 100)
    np.testing.assert_array_equal(a.training, c.X)
    np.testing.assert_array_equal(a.validation[:10], b.validation)
    # Not a continuation of the training sequence, and not a copy of any training point.
    assert not np.isin(a.validation, a.training).any()
    assert a.seed == 0 and training_validation_design(4, 1, seed=None).seed > 0


@pytest.mark.parametrize("given, message", [
    ({"K_X": (1, 2)}, "unknown parameter 'K_X'"),
    ({"alpha": (0.9, 0.85)}, "inverted"),
    ({"alpha": (0.85, 0.85)}, "empty"),
    ({"lrr_A": (5.0, 20.0)}, "prior range"),
    ({"alpha": (0.85,)}, "two numbers"),
    ({"r_min": (float("nan"), 0.005)}, "not a finite number"),
])
def test_bad_bounds_are_refused_by_name(given, message):
    with pytest.raises(ParameterError, match=message.replace("(", r"\(")):
        check_bounds(given)


def test_outside_prior_needs_the_flag_and_stays_physical():
    wide = check_bounds({"lrr_A": (5.0, 60.0)}, allow_outside_prior=True)
    assert wide["lrr_A"] == (5.0, 60.0) and wide["alpha"] == bounds()["alpha"]
    with pytest.raises(ParameterError, match="upper bound of beta"):
        check_bounds({"beta": (0.6, 1.0)}, allow_outside_prior=True)


def test_parse_bounds():
    assert parse_bounds(["alpha=0.85:0.9"]) == {"alpha": (0.85, 0.9)}
    for bad, message in ((["alpha"], "NAME=LO:HI"), (["alpha=1"], "NAME=LO:HI"),
                         (["alpha=a:b"], "two numbers"), (["x=1:2"], "unknown parameter"),
                         (["alpha=0.8:0.9", "alpha=0.8:0.85"], "given twice")):
        with pytest.raises(ParameterError, match=message):
            parse_bounds(bad)
