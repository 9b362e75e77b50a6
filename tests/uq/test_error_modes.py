"""Error modes: the covariance of a surrogate's error from held-out residuals."""

from __future__ import annotations

import numpy as np
import pytest

from model.uq.error_modes import (
    ERROR_MODES_FILE,
    fit_error_modes,
    load_error_modes,
    save_error_modes,
)
from model.uq.surrogate import load_surrogate


def test_fit_recovers_a_low_rank_plus_diagonal_covariance():
    # residuals drawn from N(0, A^T A + diag(d)), rank 3 + diagonal: the fitted components
    # and remainder give back that covariance (to sampling error)
    rng = np.random.default_rng(4)
    m, n = 60, 20000
    a = rng.normal(size=(3, m)) * np.array([[3.0], [2.0], [1.0]])
    d = rng.uniform(0.05, 0.2, m)
    cov = a.T @ a + np.diag(d)
    r = rng.multivariate_normal(np.zeros(m), cov, n)
    modes = fit_error_modes(r, k=3)
    est = modes.factors(np.arange(m)).T @ modes.factors(np.arange(m)) + np.diag(modes.rest)
    assert np.max(np.abs(est - cov)) < 0.06 * np.max(np.abs(cov))
    np.testing.assert_allclose(modes.variance(np.arange(m)), np.diag(cov), rtol=0.05)
    # the remainder is what the kept components leave: the diagonal
    np.testing.assert_allclose(modes.rest, d, rtol=0.1, atol=0.02)


def test_an_uncentred_moment_keeps_a_mean_error():
    # a constant offset of every residual is an error the covariance must carry
    r = np.full((50, 10), 0.3) + 1e-3 * np.random.default_rng(0).normal(size=(50, 10))
    modes = fit_error_modes(r, k=1)
    np.testing.assert_allclose(modes.variance(np.arange(10)), 0.09, rtol=0.01)


def test_save_and_load_round_trip_in_float16(tmp_path):
    rng = np.random.default_rng(1)
    modes = {"pressure": fit_error_modes(rng.normal(size=(40, 30)), k=5),
             "flow": fit_error_modes(rng.normal(size=(40, 12)), k=4)}
    path = save_error_modes(tmp_path, modes, {"runs": 40})
    assert path.name == ERROR_MODES_FILE
    back, info = load_error_modes(tmp_path)
    assert info == {"runs": 40} and set(back) == {"pressure", "flow"}
    for k, m in modes.items():
        np.testing.assert_allclose(back[k].components, m.components, rtol=1e-3, atol=1e-4)
        np.testing.assert_array_equal(back[k].rest, m.rest)
    assert load_error_modes(tmp_path / "none") == ({}, {})


@pytest.mark.parametrize("name", ["corrected", "reference", "boundary-corrected",
                                  "boundary-reference"])
def test_shipped_surrogates_carry_checked_error_modes(name):
    # every shipped direct surrogate has modes for the measurable groups, made from its own
    # test store, whose half-split check came out calibrated or conservative (a ratio of
    # Mahalanobis norm to expectation near or below 1; the per-mode model gave 3.98)
    sur = load_surrogate(name, fidelity="direct")
    assert set(sur.error_modes) == {"pressure", "flow", "wss"}
    info = sur.error_modes_info
    assert info["test_store"] == sur.metadata["designs"]["test"]["store"]
    ratios = info["half_split_check"]["mean_mahalanobis_over_expectation"]
    assert all(0.3 <= v <= 1.5 for v in ratios.values()), ratios
    for g, m in sur.error_modes.items():
        assert m.components.shape == (info["components"], int(np.prod(sur.layout[g]["shape"])))
        assert np.all(m.rest >= 0)


def test_residuals_are_normalised_transformed_errors():
    # the solver's outputs replaced by the surrogate's own prediction shifted by 0.01 w(x)
    # in the transformed units: the normalised residuals are 0.01 everywhere
    from model.uq.error_modes import group_residuals

    sur = load_surrogate("corrected", fidelity="direct")
    rng = np.random.default_rng(2)
    lo = np.array([b[0] for b in sur.bounds.values()])
    hi = np.array([b[1] for b in sur.bounds.values()])
    x = lo + rng.random((6, len(lo))) * (hi - lo)
    g = sur._groups["pressure"]
    assert not g.transform.identity  # the log transform is exercised
    t = (sur.basis.evaluate(x) @ g.coef.astype(np.float64) @ g.modes.astype(np.float64)
         + g.offset)
    w = np.exp(g.error.basis.evaluate(x) @ g.error.coef)
    y = g.transform.inverse(t + 0.01 * w[:, None])
    np.testing.assert_allclose(group_residuals(sur, "pressure", x, y), 0.01, atol=1e-6)
    pred = sur.predict(x)["pressure"].reshape(len(x), -1)
    assert np.max(np.abs(group_residuals(sur, "pressure", x, pred))) < 1e-3 * np.max(np.abs(t))
