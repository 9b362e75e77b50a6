"""Polynomial chaos expansions and Sobol' indices for many outputs (model.uq)."""

import math

import chaospy
import numpy as np
import pytest
import scipy.special

import model
from model.uq import (
    PCE,
    evaluate_basis,
    fit_pce,
    generalized_indices,
    legendre_table,
    load_pce,
    n_terms,
    select_degree,
    total_degree_indices,
)
from model.uq import test_functions as tf


def uniform(rng, bounds, n):
    lo, hi = np.asarray(bounds, dtype=float).T
    return lo + (hi - lo) * rng.random((n, lo.size))


PARAM_BOUNDS = list(model.bounds().values())


# --- basis ---------------------------------------------------------------------------


@pytest.mark.parametrize("degree, size", [(2, 45), (3, 165), (4, 495)])
def test_basis_sizes_in_eight_dimensions(degree, size):
    alpha = total_degree_indices(8, degree)
    assert n_terms(8, degree) == size
    assert alpha.shape == (size, 8)
    assert np.unique(alpha, axis=0).shape[0] == size
    assert alpha.sum(axis=1).max() == degree


def test_multi_indices_are_graded():
    alpha = total_degree_indices(3, 3)
    degrees = alpha.sum(axis=1)
    assert np.all(np.diff(degrees) >= 0)
    assert alpha[0].tolist() == [0, 0, 0]
    assert alpha[1:4].tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    # descending lexicographic order within each degree
    for k in range(4):
        block = [tuple(r) for r in alpha[degrees == k].tolist()]
        assert block == sorted(block, reverse=True)
        assert len(block) == math.comb(k + 2, 2)


def test_legendre_recurrence_matches_scipy_and_is_orthonormal():
    u = np.linspace(-1, 1, 7)
    table = legendre_table(u, 6)
    for k in range(7):
        np.testing.assert_allclose(table[:, k], np.sqrt(2 * k + 1) * scipy.special.eval_legendre(k, u),
                                   rtol=0, atol=1e-13)
    nodes, weights = np.polynomial.legendre.leggauss(10)
    gram = (legendre_table(nodes, 6).T * weights / 2) @ legendre_table(nodes, 6)
    np.testing.assert_allclose(gram, np.eye(7), atol=1e-13)


def test_tensor_basis_is_orthonormal():
    nodes, weights = np.polynomial.legendre.leggauss(4)
    grid = np.stack(np.meshgrid(nodes, nodes, indexing="ij"), -1).reshape(-1, 2)
    w = np.outer(weights, weights).ravel() / 4
    psi = evaluate_basis(grid, total_degree_indices(2, 3))
    np.testing.assert_allclose((psi.T * w) @ psi, np.eye(10), atol=1e-13)


# --- exact reproduction of a polynomial ------------------------------------------------


BOUNDS3 = [(0.5, 2.0), (-3.0, 1.0), (10.0, 50.0)]


def poly_model(x):
    """2 + 3 u1 - u2 u3 + u1^2 / 2 in reference coordinates u in [-1, 1]."""
    lo, hi = np.asarray(BOUNDS3).T
    u = 2 * (x - lo) / (hi - lo) - 1
    return 2 + 3 * u[:, 0] - u[:, 1] * u[:, 2] + 0.5 * u[:, 0] ** 2


@pytest.mark.parametrize("degree", [2, 3])
def test_polynomial_reproduced_exactly(degree):
    rng = np.random.default_rng(11)
    x = uniform(rng, BOUNDS3, 40)
    pce = fit_pce(x, poly_model(x), BOUNDS3, degree)
    # u = psi_1 / sqrt(3); u^2 = 1/3 + 2 psi_2 / (3 sqrt(5)); u2 u3 = psi_1 psi_1 / 3
    exact = {(0, 0, 0): 2 + 1 / 6, (1, 0, 0): math.sqrt(3), (0, 1, 1): -1 / 3,
             (2, 0, 0): 1 / (3 * math.sqrt(5))}
    for alpha, c in zip(pce.multi_indices.tolist(), pce.coefficients[:, 0]):
        assert c == pytest.approx(exact.get(tuple(alpha), 0.0), abs=1e-12)
    var = 3 + 1 / 45 + 1 / 9
    assert pce.mean[0] == pytest.approx(2 + 1 / 6, abs=1e-12)
    assert pce.variance[0] == pytest.approx(var, rel=1e-12)
    np.testing.assert_allclose(pce.first_order()[:, 0], [(3 + 1 / 45) / var, 0, 0], atol=1e-12)
    np.testing.assert_allclose(pce.total_order()[:, 0], [(3 + 1 / 45) / var, 1 / 9 / var, 1 / 9 / var],
                               atol=1e-12)
    xs = uniform(rng, BOUNDS3, 5)
    np.testing.assert_allclose(pce.predict(xs)[:, 0], poly_model(xs), rtol=1e-12)
    assert pce.loo_error().mse[0] < 1e-24
    report = pce.validation_error(xs, poly_model(xs))
    assert report.mse[0] < 1e-24 and report.relative[0] < 1e-24


# --- analytic sensitivity benchmarks ----------------------------------------------------


def test_ishigami_indices():
    rng = np.random.default_rng(2024)
    x = uniform(rng, tf.ISHIGAMI_BOUNDS, 3000)
    pce = fit_pce(x, tf.ishigami(x), tf.ISHIGAMI_BOUNDS, degree=12)
    ref = tf.ishigami_indices()
    np.testing.assert_allclose(pce.first_order()[:, 0], ref.first, atol=0.01)
    np.testing.assert_allclose(pce.total_order()[:, 0], ref.total, atol=0.01)
    # the degree-12 fit is much better than the required 0.01 (UQ_REFERENCES.md)
    np.testing.assert_allclose(pce.first_order()[:, 0], ref.first, atol=1e-4)
    np.testing.assert_allclose(pce.total_order()[:, 0], ref.total, atol=1e-4)
    assert pce.mean[0] == pytest.approx(ref.mean, abs=1e-3)
    assert pce.variance[0] == pytest.approx(ref.variance, rel=1e-3)


def test_sobol_g_indices():
    rng = np.random.default_rng(7)
    bounds = tf.sobol_g_bounds()
    x = uniform(rng, bounds, 2000)
    pce = fit_pce(x, tf.sobol_g(x), bounds, degree=4)
    ref = tf.sobol_g_indices()
    first, total = pce.first_order()[:, 0], pce.total_order()[:, 0]
    # the kink at x = 1/2 limits a degree-4 PCE: important inputs to about 0.01, and the
    # totals of negligible inputs are overstated (~0.005 instead of ~1e-4)
    np.testing.assert_allclose(first[:4], ref.first[:4], atol=0.02)
    np.testing.assert_allclose(total[:4], ref.total[:4], atol=0.02)
    assert np.all(first[4:] < 0.005)
    assert np.all(total[4:] < 0.015)
    assert pce.mean[0] == pytest.approx(1.0, abs=0.01)


def test_generalized_indices_time_dependent_ishigami():
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 1.0, 201)
    x = uniform(rng, tf.ISHIGAMI_BOUNDS, 4000)
    pce = fit_pce(x, tf.ishigami_time(x, t), tf.ISHIGAMI_BOUNDS, degree=12)
    curve = pce.generalized(coordinate=t, cumulative=True)
    assert curve.first.shape == (3, 200)  # J = 2..201
    # table of UQ_REFERENCES.md (t = 0.25, 0.5, 1.0 are indices 50, 100, 200)
    expected = {"GS1": [0.553814, 0.528054, 0.445218], "GS2": [0.016261, 0.062019, 0.209160],
                "GST1": [0.983739, 0.937981, 0.790840], "GST3": [0.429924, 0.409927, 0.345622]}
    cols = [49, 99, 199]
    got = {"GS1": curve.first[0, cols], "GS2": curve.first[1, cols],
           "GST1": curve.total[0, cols], "GST3": curve.total[2, cols]}
    for key in expected:
        np.testing.assert_allclose(got[key], expected[key], atol=2e-4, err_msg=key)
    np.testing.assert_allclose(curve.first[2], 0.0, atol=1e-4)
    exact_first, exact_total = tf.ishigami_time_generalized(t[1:])
    np.testing.assert_allclose(curve.first, exact_first, atol=2e-4)
    np.testing.assert_allclose(curve.total, exact_total, atol=2e-4)
    # the value at the last index; unit spacing gives the same on a uniform grid
    last = pce.generalized()
    np.testing.assert_allclose(last.first, curve.first[:, -1], rtol=1e-12)
    np.testing.assert_allclose(last.total, curve.total[:, -1], rtol=1e-12)
    # and it differs from the pointwise index at t = 1 (V2 grows with t)
    assert pce.first_order()[1, -1] - last.first[1] > 0.2


def test_generalized_linear_model_with_groups_and_coordinate():
    rng = np.random.default_rng(3)
    k = 30
    t = np.sort(rng.random(k))
    c = np.vstack([np.sin(3 * t) + 2, t**2, np.ones(k) * 0.3])  # (3, k)
    c2 = np.vstack([t, 1 - t, t * (1 - t)])
    x = rng.uniform(-1, 1, (50, 3))
    y = np.hstack([tf.linear(x, c), tf.linear(x, c2)])
    layout = {"pressure": {"shape": [2, k], "dims": ["vessel", "time"],
                           "coords": {"vessel": ["MPA", "LPA"]}, "unit": "mmHg"}}
    pce = fit_pce(x, y, [(-1, 1)] * 3, degree=2, output_layout=layout)
    g = pce.generalized("pressure", axis="time", coordinate=t)
    assert g.first.shape == (3, 2)
    np.testing.assert_allclose(g.first[:, 0], tf.linear_generalized(c, t), atol=1e-12)
    np.testing.assert_allclose(g.first[:, 1], tf.linear_generalized(c2, t), atol=1e-12)
    np.testing.assert_allclose(g.total, g.first, atol=1e-12)
    # integer axis and explicit output indices give the same
    by_index = pce.generalized(outputs=pce.output_indices("pressure", vessel="MPA"),
                               coordinate=t)
    np.testing.assert_allclose(by_index.first, g.first[:, 0], rtol=1e-13)
    np.testing.assert_allclose(pce.generalized("pressure", axis=1, coordinate=t).first, g.first)
    # slicing the layout
    idx = pce.output_indices("pressure", vessel="LPA")
    np.testing.assert_array_equal(idx, np.arange(k, 2 * k))
    assert pce.output_group(pce.mean, "pressure").shape == (2, k)
    assert pce.output_group(pce.first_order(), "pressure").shape == (3, 2, k)
    assert pce.output_slice("pressure") == slice(0, 2 * k)


def test_generalized_indices_function_contract():
    d1 = np.array([[1.0, 0.0, 0.0]])
    var = np.array([1.0, 3.0, 0.0])
    g = generalized_indices(d1, d1, var, cumulative=True)
    np.testing.assert_allclose(g.first, [[0.25, 0.5 / 3.5]])
    g = generalized_indices(np.zeros((2, 4)), np.zeros((2, 4)), np.zeros(4))
    assert np.all(np.isnan(g.first)) and np.all(np.isnan(g.total))
    with pytest.raises(ValueError, match="at least 2 points"):
        generalized_indices(d1[:, :1], d1[:, :1], var[:1])
    with pytest.raises(ValueError, match="coordinate must have shape"):
        generalized_indices(d1, d1, var, coordinate=[0, 1])
    with pytest.raises(ValueError, match="monotonic"):
        generalized_indices(d1, d1, var, coordinate=[0, 1, 0.5])


# --- independent cross-check with chaospy ------------------------------------------------


def chaospy_order(expansion, multi_indices):
    """Row of our basis for each term of a chaospy expansion (matched by multi-index)."""
    ours = {tuple(a): i for i, a in enumerate(multi_indices.tolist())}
    rows = []
    for poly in expansion:
        exps, coefs = poly.exponents, np.asarray(poly.coefficients)
        lead = exps[np.argmax(exps.sum(axis=1) * (coefs != 0))]
        rows.append(ours[tuple(int(e) for e in lead)])
    return np.array(rows)


@pytest.mark.parametrize("bounds, degree, n", [(BOUNDS3, 3, 60), (PARAM_BOUNDS, 2, 120)])
def test_coefficients_match_chaospy_ols(bounds, degree, n):
    rng = np.random.default_rng(8)
    x = uniform(rng, bounds, n)
    lo, hi = np.asarray(bounds).T
    u = (x - lo) / (hi - lo)
    y = np.column_stack([np.exp(u[:, 0]) * np.sin(3 * u[:, 1]), (u**2).sum(axis=1),
                         np.cos(u.sum(axis=1)), u[:, -1]])
    pce = fit_pce(x, y, bounds, degree)
    dist = chaospy.J(*[chaospy.Uniform(a, b) for a, b in bounds])
    expansion = chaospy.generate_expansion(degree, dist, normed=True)
    approx, uhat = chaospy.fit_regression(expansion, x.T, y, retall=1)
    rows = chaospy_order(expansion, pce.multi_indices)
    assert sorted(rows.tolist()) == list(range(pce.n_terms))
    np.testing.assert_allclose(pce.coefficients[rows], uhat, rtol=0, atol=1e-8)
    np.testing.assert_allclose(pce.mean, chaospy.E(approx, dist), atol=1e-8)
    np.testing.assert_allclose(pce.variance, chaospy.Var(approx, dist), atol=1e-8)
    if len(bounds) == 3:  # chaospy's Sobol' functions are slow in 8 dimensions
        np.testing.assert_allclose(pce.first_order(), chaospy.Sens_m(approx, dist), atol=1e-8)
        np.testing.assert_allclose(pce.total_order(), chaospy.Sens_t(approx, dist), atol=1e-8)


# --- accuracy measures -------------------------------------------------------------------


def test_loo_error_matches_explicit_refits():
    rng = np.random.default_rng(4)
    bounds = [(0.0, 2.0), (-1.0, 3.0)]
    x = uniform(rng, bounds, 30)
    y = np.column_stack([np.exp(x[:, 0]) * x[:, 1], np.sin(x.sum(axis=1)), x[:, 0] ** 4])
    pce = fit_pce(x, y, bounds, degree=3)
    residuals = np.empty_like(y)
    for i in range(len(x)):
        keep = np.arange(len(x)) != i
        sub = fit_pce(x[keep], y[keep], bounds, degree=3)
        residuals[i] = y[i] - sub.predict(x[i])
    loo = pce.loo_error()
    np.testing.assert_allclose(loo.mse, (residuals**2).mean(axis=0), rtol=1e-9)
    np.testing.assert_allclose(loo.relative, (residuals**2).sum(axis=0)
                               / ((y - y.mean(axis=0)) ** 2).sum(axis=0), rtol=1e-9)


def test_loo_is_infinite_for_an_interpolating_design():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (6, 2))
    pce = fit_pce(x, np.exp(x[:, 0]), [(-1, 1)] * 2, degree=2)  # n = P = 6
    assert np.isinf(pce.loo_error().mse).all()


def test_validation_error_is_eq35():
    rng = np.random.default_rng(9)
    x = uniform(rng, tf.ISHIGAMI_BOUNDS, 400)
    pce = fit_pce(x, tf.ishigami(x), tf.ISHIGAMI_BOUNDS, degree=5)
    xv = uniform(rng, tf.ISHIGAMI_BOUNDS, 100)
    yv = tf.ishigami(xv)
    report = pce.validation_error(xv, yv)
    res = yv - pce.predict(xv)[:, 0]
    assert report.mse[0] == pytest.approx(np.mean(res**2), rel=1e-12)
    assert report.relative[0] == pytest.approx(np.mean(res**2) / np.var(yv), rel=1e-12)
    assert report.r2[0] == pytest.approx(1 - report.relative[0])


def test_select_degree_by_loo():
    rng = np.random.default_rng(10)
    x = uniform(rng, tf.ISHIGAMI_BOUNDS, 600)
    sel = select_degree(x, tf.ishigami(x), tf.ISHIGAMI_BOUNDS, degrees=(2, 4, 8, 30))
    assert sel.degree == 8 and sel.pce.degree == 8
    assert set(sel.loo) == {2, 4, 8}  # degree 30 has more terms than samples: skipped
    assert sel.loo[8] < sel.loo[4] < sel.loo[2]
    with pytest.raises(ValueError, match="no candidate degree"):
        select_degree(x[:10], tf.ishigami(x[:10]), tf.ISHIGAMI_BOUNDS, degrees=(4, 5))


# --- many outputs, shapes, zero variance -----------------------------------------------------


def test_many_outputs_equal_one_at_a_time_and_layouts_of_y():
    rng = np.random.default_rng(12)
    bounds = model.bounds()
    x = uniform(rng, list(bounds.values()), 200)
    y = rng.standard_normal((200, 7)) + x[:, :1] / 1e6
    pce = fit_pce(x, y, bounds, degree=2)
    assert pce.names == model.NAMES
    one = fit_pce(x, y[:, 3], bounds, degree=2)
    assert one.coefficients.shape == (45, 1)
    np.testing.assert_allclose(one.coefficients[:, 0], pce.coefficients[:, 3], rtol=1e-12,
                               atol=1e-14)
    fortran = fit_pce(x, np.asfortranarray(y), bounds, degree=2)
    np.testing.assert_allclose(fortran.coefficients, pce.coefficients, rtol=1e-12, atol=1e-14)
    assert pce.first_order().shape == pce.total_order().shape == (8, 7)
    assert pce.mean.shape == pce.variance.shape == (7,)
    assert pce.predict(x[0]).shape == (7,)
    assert pce.predict(x[:3]).shape == (3, 7)
    # names select and order the columns of a mapping
    order = list(reversed(model.NAMES))
    rev = fit_pce(x[:, ::-1], y, bounds, degree=2, names=order)
    np.testing.assert_allclose(rev.first_order(), pce.first_order()[::-1], atol=1e-10)
    with pytest.raises(ValueError, match="read-only"):
        pce.coefficients[0, 0] = 1.0


def test_zero_variance_outputs_give_nan_without_warnings():
    rng = np.random.default_rng(13)
    x = rng.uniform(-1, 1, (40, 2))
    y = np.column_stack([np.zeros(40), np.full(40, 3.5), x[:, 0] + x[:, 1] ** 2])
    pce = fit_pce(x, y, [(-1, 1)] * 2, degree=2)
    assert pce.constant_outputs.tolist() == [True, True, False]
    first, total = pce.first_order(), pce.total_order()
    assert np.isnan(first[:, :2]).all() and np.isnan(total[:, :2]).all()
    assert np.isfinite(first[:, 2]).all()
    assert pce.mean[1] == pytest.approx(3.5)
    g = pce.generalized(outputs=[0, 1])
    assert np.isnan(g.first).all()
    g = pce.generalized()  # constant points add nothing to the integrals
    np.testing.assert_allclose(g.total.sum(), total[:, 2].sum(), rtol=1e-12)
    loo = pce.loo_error()
    assert np.isnan(loo.relative[:2]).all() and np.isfinite(loo.relative[2])


# --- persistence -------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["pce.npz", "pce_dir"])
def test_save_load_round_trip(tmp_path, name):
    rng = np.random.default_rng(14)
    bounds = model.bounds()
    x = uniform(rng, list(bounds.values()), 100)
    y = np.column_stack([np.sin(x[:, 3] * 10), x[:, 5] * x[:, 6], x[:, 7] * 100, x[:, 0] / 1e6])
    layout = {"P": {"shape": [2, 2], "dims": ["vessel", "time"],
                    "coords": {"vessel": ["MPA", "LPA"]}, "unit": "mmHg"}}
    pce = fit_pce(x, y, bounds, degree=2, output_layout=layout)
    loo = pce.loo_error()
    path = pce.save(tmp_path / name)
    back = load_pce(path)
    np.testing.assert_array_equal(back.coefficients, pce.coefficients)
    np.testing.assert_array_equal(back.multi_indices, pce.multi_indices)
    assert back.bounds == pce.bounds and back.names == pce.names
    assert back.output_layout == layout
    np.testing.assert_array_equal(back.predict(x[:5]), pce.predict(x[:5]))
    np.testing.assert_array_equal(back.total_order(), pce.total_order())
    np.testing.assert_array_equal(back.loo_error().mse, loo.mse)
    assert back.output_indices("P", vessel="MPA").tolist() == [0, 1]
    # without a computed LOO error the loaded PCE cannot give one
    fresh = fit_pce(x, y, bounds, degree=2)
    again = load_pce(fresh.save(tmp_path / ("b" + name)))
    with pytest.raises(ValueError, match="needs the training data"):
        again.loo_error()


def test_load_refuses_other_files(tmp_path):
    np.savez(tmp_path / "x.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="not an array bundle"):
        load_pce(tmp_path / "x.npz")
    with pytest.raises(FileNotFoundError):
        load_pce(tmp_path / "missing.npz")


# --- bad inputs ------------------------------------------------------------------------


def test_bad_inputs_give_clear_errors():
    rng = np.random.default_rng(15)
    bounds = model.bounds()
    x = uniform(rng, list(bounds.values()), 60)
    y = rng.random((60, 2))
    with pytest.raises(ValueError, match=r"underdetermined design: 60 samples for 165 basis"):
        fit_pce(x, y, bounds, degree=3)
    bad = x.copy()
    bad[4, 3] = np.nan
    with pytest.raises(ValueError, match=r"non-finite.*'alpha' in row 4"):
        fit_pce(bad, y, bounds, degree=2)
    ybad = y.copy()
    ybad[7, 1] = np.inf
    with pytest.raises(ValueError, match=r"Y contains 1 non-finite.*sample 7, output 1"):
        fit_pce(x, ybad, bounds, degree=2)
    ybad[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"Y contains 1 non-finite"):
        fit_pce(x, ybad, bounds, degree=2)
    with pytest.raises(ValueError, match=r"Y must have shape \(60,\) or \(60, m\)"):
        fit_pce(x, y[:50], bounds, degree=2)
    with pytest.raises(ValueError, match=r"X must have shape \(n, 8\)"):
        fit_pce(x[:, :7], y, bounds, degree=2)
    out = x.copy()
    out[2, 4] = 0.76
    with pytest.raises(ValueError, match=r"'beta' = 0.76 \(row 2\) is outside its range \[0.6, 0.7\]"):
        fit_pce(out, y, bounds, degree=2)
    with pytest.raises(ValueError, match=r"lower < upper"):
        fit_pce(x[:, :2], y, [(1, 0), (0, 1)], degree=1)
    with pytest.raises(ValueError, match=r"no bounds for input\(s\) \['gamma'\]"):
        fit_pce(x[:, :2], y, bounds, degree=1, names=["K_A", "gamma"])
    with pytest.raises(ValueError, match="rank deficient"):
        fit_pce(np.repeat(x[:15], 4, axis=0), y, bounds, degree=2)
    with pytest.raises(ValueError, match="describes 3 outputs, but there are 2"):
        fit_pce(x, y, bounds, degree=1, output_layout={"a": {"shape": [3]}})
    with pytest.raises(ValueError, match="not JSON-serialisable"):
        fit_pce(x, y, bounds, degree=1, output_layout={"a": {"shape": [2], "f": object()}})
    pce = fit_pce(x, y, bounds, degree=1, output_layout={"a": {"shape": [2]}})
    with pytest.raises(ValueError, match="unknown output group 'b'"):
        pce.generalized("b")
    with pytest.raises(ValueError, match="not a named dimension"):
        pce.generalized("a", axis="time")
    far = x[0].copy()
    far[0] = 2e6
    with pytest.raises(ValueError, match=r"'K_A' = 2e\+06 \(row 0\) is outside its range "
                                         r"\[560000, 1.04e\+06\].*check=False"):
        pce.predict(far)
    assert np.isfinite(pce.predict(far, check=False)).all()
    with pytest.raises(ValueError, match="validation Y has 1 outputs"):
        pce.validation_error(x, y[:, 0])


def test_pce_from_coefficients():
    alpha = total_degree_indices(2, 1)
    pce = PCE(alpha, [[1.0, 2.0], [3.0, 0.0], [4.0, 0.0]], {"a": (0, 1), "b": (2, 4)})
    np.testing.assert_allclose(pce.mean, [1.0, 2.0])
    np.testing.assert_allclose(pce.variance, [25.0, 0.0])
    np.testing.assert_allclose(pce.first_order()[:, 0], [9 / 25, 16 / 25])
    assert np.isnan(pce.first_order()[:, 1]).all()
    np.testing.assert_allclose(pce.predict([1.0, 2.0]), [1 + 3 * math.sqrt(3) - 4 * math.sqrt(3), 2.0])
    with pytest.raises(ValueError, match="distinct"):
        PCE(alpha[[0, 1, 1]], np.zeros(3), {"a": (0, 1), "b": (2, 4)})
