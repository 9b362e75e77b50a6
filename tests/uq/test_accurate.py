"""Accurate surrogates: transformed-input bases, output transforms, per-mode degrees, error bands.

Checked against exact answers: orthonormality of the mapped polynomials under the uniform
prior, the Ishigami indices through a log-mapped input, sampled indices of a log-transformed
group against the same group fitted untransformed, exact recovery of polynomial records, and
the error band's coverage on held-out points of a non-polynomial function.
"""

from __future__ import annotations

import numpy as np
import pytest

from model.params import NAMES, bounds
from model.uq.accurate import build_accurate, group_measures, holdout_report
from model.uq.marginals import Marginal, TensorBasis, hyperbolic_indices
from model.uq.pce import PCE
from model.uq.surrogate import OutputTransform, load_surrogate
from model.uq.test_functions import ishigami, ishigami_indices

BOUNDS = bounds()
LO = np.array([BOUNDS[k][0] for k in NAMES])
HI = np.array([BOUNDS[k][1] for k in NAMES])


# --------------------------------------------------------------------------- marginals


@pytest.mark.parametrize("kind", ["linear", "log", "reciprocal"])
def test_mapped_polynomials_are_orthonormal_under_the_uniform_prior(kind):
    m = Marginal.build(kind, 1e-3, 1e-2, 8)
    t, w = np.polynomial.legendre.leggauss(600)  # a finer rule than the one that built them
    x = 1e-3 + 9e-3 * 0.5 * (t + 1.0)
    table = m.table(x)
    gram = (table.T * (0.5 * w)) @ table
    np.testing.assert_allclose(gram, np.eye(9), atol=1e-11)


def test_linear_map_is_the_legendre_basis():
    from model.uq.basis import evaluate_basis, to_reference, total_degree_indices

    alpha = total_degree_indices(8, 3)
    x = LO + (HI - LO) * np.random.default_rng(0).random((50, 8))
    legacy = evaluate_basis(to_reference(x, LO, HI), alpha)
    np.testing.assert_allclose(TensorBasis.from_maps({}, BOUNDS, alpha).evaluate(x), legacy,
                               rtol=1e-12, atol=1e-12)


def test_hyperbolic_sets_are_nested_prefixes():
    big = hyperbolic_indices(8, 7, 0.75)
    for p in range(1, 7):
        small = hyperbolic_indices(8, p, 0.75)
        assert np.array_equal(big[:len(small)], small)
    assert len(hyperbolic_indices(8, 4, 1.0)) == 495


def test_ishigami_indices_through_a_log_mapped_input():
    # x1 = log(v) with v ~ U[e^-pi, e^pi] is not uniform; instead map the *basis variable*:
    # the input v = x1 + 5 lives on [5 - pi, 5 + pi] uniformly and the basis uses log(v).
    lo = np.array([5 - np.pi, -np.pi, -np.pi])
    hi = np.array([5 + np.pi, np.pi, np.pi])
    b = {"v": (lo[0], hi[0]), "x2": (lo[1], hi[1]), "x3": (lo[2], hi[2])}
    alpha = hyperbolic_indices(3, 14, 1.0)
    basis = TensorBasis.from_maps({"v": "log"}, b, alpha)
    t, w = np.polynomial.legendre.leggauss(40)  # tensor Gauss rule: projection to round-off
    pts = [lo[i] + (hi[i] - lo[i]) * 0.5 * (t + 1) for i in range(3)]
    grid = np.stack(np.meshgrid(*pts, indexing="ij"), -1).reshape(-1, 3)
    wt = np.einsum("i,j,k->ijk", *(0.5 * w,) * 3).ravel()
    f = ishigami(grid - np.array([5.0, 0.0, 0.0]))
    coef = basis.evaluate(grid).T @ (wt * f)
    pce = PCE(alpha, coef[:, None], np.column_stack([lo, hi]), ("v", "x2", "x3"), None)
    ref = ishigami_indices()
    assert float(pce.mean[0]) == pytest.approx(ref.mean, abs=1e-6)
    assert float(pce.variance[0]) == pytest.approx(ref.variance, rel=2e-3)
    np.testing.assert_allclose(pce.first_order()[:, 0], ref.first, atol=3e-3)
    np.testing.assert_allclose(pce.total_order()[:, 0], ref.total, atol=3e-3)


def test_one_point_basis_evaluation_is_the_batch_one_bit_for_bit():
    # A prediction evaluates its basis at one point through a compiled pass (the tables'
    # recurrences, then each term's product in input order): the same values as the rows
    # of a batch evaluation, bit for bit, log-mapped inputs and unequal degrees included.
    b = dict(BOUNDS)
    alpha = hyperbolic_indices(len(b), 6, 0.75)
    alpha[:, 2] = np.minimum(alpha[:, 2], 2)  # an input of lower degree
    basis = TensorBasis.from_maps({NAMES[-1]: "log", NAMES[0]: "log"}, b, alpha)
    lo = np.array([v[0] for v in b.values()])
    hi = np.array([v[1] for v in b.values()])
    x = lo + np.random.default_rng(5).random((40, lo.size)) * (hi - lo)
    batch = basis.evaluate(x)
    one = np.concatenate([basis.evaluate(row[None]) for row in x])
    np.testing.assert_array_equal(one, batch)
    assert np.abs(batch).max() > 1.5  # higher-degree terms, not only the constant


# --------------------------------------------------------------------------- surrogates

LAYOUT = {
    "wave": {"dims": ["vessel", "time"], "shape": [2, 16], "unit": "mmHg",
             "coords": {"vessel": ["A", "B"], "time": list(np.linspace(0, 1, 16))}},
    "level": {"dims": ["k"], "shape": [3], "unit": "mmHg", "coords": {}},
}


def _u(x):
    return 2.0 * (x - LO) / (HI - LO) - 1.0


def _smooth_records(x):
    """Positive outputs, analytic but not polynomial: exp of a low-order polynomial."""
    u = _u(x)
    t = np.linspace(0, 1, 16)
    base = 0.6 * u[:, 0] - 0.4 * u[:, 3] * u[:, 7] + 0.3 * u[:, 5] ** 2
    wave = np.stack([20 * np.exp(base)[:, None] * (1 + 0.3 * np.sin(2 * np.pi * t))[None],
                     8 * np.exp(0.5 * base)[:, None] * (1 + 0.2 * np.cos(2 * np.pi * t))[None]],
                    axis=1)
    level = np.stack([5 + np.exp(u[:, 1]), 3 + u[:, 2] ** 3, 1 + 0.1 * u[:, 4]], axis=1)
    return {"wave": wave, "level": level}


@pytest.fixture(scope="module")
def design():
    rng = np.random.default_rng(11)
    x = LO + (HI - LO) * rng.random((600, 8))
    xt = LO + (HI - LO) * rng.random((300, 8))
    return x, _smooth_records(x), xt, _smooth_records(xt)


@pytest.fixture(scope="module")
def accurate(design):
    x, rec, _, _ = design
    # r_min log-mapped (the default) although the records are polynomial in r_min itself:
    # only 'level' (free of r_min) and the transformed 'wave' are then exactly representable
    return build_accurate(x, rec, layout=LAYOUT, max_degree=6, input_maps={"K_V": "log"},
                          output_transforms={"wave": OutputTransform("log", 0.0)},
                          metadata={"preset": "test"})


def test_log_transform_recovers_an_exponential_exactly(accurate, design):
    # log(wave) is a degree-2 polynomial: the transformed fit is exact to round-off
    _, _, xt, rec_t = design
    pred = accurate.predict(xt)
    np.testing.assert_allclose(pred["wave"], rec_t["wave"], rtol=2e-4)
    assert accurate.metadata["selection"]["wave"]["transform"] == {"kind": "log", "shift": 0.0}


def test_per_mode_degree_is_chosen_by_leave_one_out():
    from model.uq.accurate import _candidate_sets, _loo_select

    rng = np.random.default_rng(2)
    x = LO + (HI - LO) * rng.random((400, 8))
    u = _u(x)
    noise = 1e-3 * rng.standard_normal(400)
    z = np.stack([u[:, 4] + noise, u[:, 2] ** 3 - u[:, 2] + noise, np.exp(u[:, 1])], axis=1)
    alpha, sizes, degrees = _candidate_sets(8, 1.0, 400, 6)
    q, _ = np.linalg.qr(TensorBasis.from_maps({}, BOUNDS, alpha).evaluate(x))
    choice, loo, mse = _loo_select(q, z, sizes)
    chosen = [degrees[c] for c in choice]
    assert chosen[0] == 1 and chosen[1] == 3 and chosen[2] >= 3, chosen
    # the LOO residual of the linear mode is the noise, inflated by 1 / (1 - h) only
    assert np.sqrt(np.mean(loo[:, 0] ** 2)) == pytest.approx(1e-3, rel=0.15)


def _wave_a_exact():
    """Exact mean, variance and indices of f = exp(0.6 u0) exp(-0.4 u3 u7) exp(0.3 u5^2)
    (vessel A of 'wave', up to its time factor): a product of independent factors."""
    t, w = np.polynomial.legendre.leggauss(60)
    w = 0.5 * w
    g0, k5 = np.exp(0.6 * t), np.exp(0.3 * t ** 2)
    h = np.exp(-0.4 * t[:, None] * t[None, :])  # (u3, u7)
    ww = w[:, None] * w[None, :]
    m = {"g": w @ g0, "k": w @ k5, "h": np.sum(ww * h)}
    m2 = {"g": w @ g0 ** 2, "k": w @ k5 ** 2, "h": np.sum(ww * h ** 2)}
    mean = m["g"] * m["k"] * m["h"]
    var = m2["g"] * m2["k"] * m2["h"] - mean ** 2
    first, total = np.zeros(8), np.zeros(8)
    first[0] = (m2["g"] - m["g"] ** 2) * m["k"] ** 2 * m["h"] ** 2 / var
    total[0] = (m2["g"] - m["g"] ** 2) * m2["k"] * m2["h"] / var
    first[5] = (m2["k"] - m["k"] ** 2) * m["g"] ** 2 * m["h"] ** 2 / var
    total[5] = (m2["k"] - m["k"] ** 2) * m2["g"] * m2["h"] / var
    h3 = h @ w  # E[h | u3]
    first[3] = first[7] = (w @ h3 ** 2 - m["h"] ** 2) * m["g"] ** 2 * m["k"] ** 2 / var
    inner = (w @ h ** 2) - (w @ h) ** 2  # Var over u3 of h, per u7
    total[3] = total[7] = (w @ inner) * m2["g"] * m2["k"] / var
    return mean, var, first, total


def test_sampled_statistics_of_a_transformed_group_are_exact(accurate):
    mean, var, first, total = _wave_a_exact()
    factor = 20 * (1 + 0.3 * np.sin(2 * np.pi * np.linspace(0, 1, 16)))
    np.testing.assert_allclose(accurate.mean["wave"][0], mean * factor, rtol=1e-3)
    np.testing.assert_allclose(accurate.sd["wave"][0], np.sqrt(var) * factor, rtol=5e-3)
    s1, st = accurate.sobol("wave", vessel="A")
    np.testing.assert_allclose(s1, np.repeat(first[:, None], 16, 1), atol=0.01)
    np.testing.assert_allclose(st, np.repeat(total[:, None], 16, 1), atol=0.01)
    g = accurate.generalized("wave", vessel="A")
    np.testing.assert_allclose(g.first, first, atol=0.01)
    np.testing.assert_allclose(g.total, total, atol=0.01)
    with pytest.raises(ValueError, match="has no PCE in its own units"):
        accurate.pce("wave")


def test_sampled_indices_equal_coefficient_indices_on_an_untransformed_group(accurate):
    # the pick-freeze estimator behind transformed groups, applied to a polynomial group,
    # must give the indices its coefficients give exactly
    first, total, var = accurate._pick_freeze_partials("level", np.arange(3))
    p1, pt = accurate.sobol("level")
    np.testing.assert_allclose(first / var, p1, atol=0.01)
    np.testing.assert_allclose(total / var, pt, atol=0.01)
    np.testing.assert_allclose(np.sqrt(var), accurate.sd["level"], rtol=5e-3)


def test_error_band_covers_held_out_points(design):
    rng = np.random.default_rng(5)
    x = LO + (HI - LO) * rng.random((500, 8))
    xt = LO + (HI - LO) * rng.random((400, 8))

    def rough(z):  # not polynomial, with an error that varies over the prior
        u = _u(z)
        level = np.stack([np.abs(u[:, 0]) ** 1.5 + np.tanh(4 * u[:, 1]),
                          np.sin(3 * u[:, 2]) * (1 + u[:, 3] ** 2), u[:, 4] + 0.0 * u[:, 5]], 1)
        return {"level": level}

    sur = build_accurate(x, rough(x), layout={"level": LAYOUT["level"]}, max_degree=5,
                         output_transforms={})
    pred = sur.predict(xt, error=True)
    m = group_measures(pred["level"], pred.error["level"], rough(xt)["level"])
    assert 0.85 <= m["coverage90"] <= 0.97
    assert pred.error["level"].shape == pred["level"].shape
    one = sur.predict(xt[0], error=True)
    np.testing.assert_allclose(one.error["level"], pred.error["level"][0], rtol=1e-5)


def test_save_load_round_trip_keeps_transforms_errors_and_statistics(accurate, design,
                                                                     tmp_path):
    _, _, xt, rec_t = design
    accurate.save(tmp_path / "acc")
    back = load_surrogate(tmp_path / "acc")
    a, b = accurate.predict(xt[:5], error=True), back.predict(xt[:5], error=True)
    for g in LAYOUT:
        np.testing.assert_allclose(b[g], a[g], rtol=2e-3)
        np.testing.assert_allclose(b.error[g], a.error[g], rtol=1e-3)
        np.testing.assert_allclose(back.mean[g], accurate.mean[g], rtol=1e-5)
    assert back.input_maps["K_V"] == "log" and back.input_maps["r_min"] == "linear"
    assert back.transform("wave").kind == "log"
    report = holdout_report(back, xt, rec_t)
    assert report["groups"]["wave"]["a"] < 1e-3


def test_paper_surrogate_refuses_error_bands():
    from model.uq.surrogate import build_surrogate

    rng = np.random.default_rng(1)
    x = LO + (HI - LO) * rng.random((60, 8))
    sur = build_surrogate(x, {"level": _smooth_records(x)["level"]}, 1,
                          layout={"level": LAYOUT["level"]})
    with pytest.raises(ValueError, match="no error model"):
        sur.predict(x[0], error=True)


def test_log_transform_above_a_base_input_is_exact_with_exact_indices(tmp_path):
    # y = lrr_A + 30 exp(0.6 u_KA) f(t): fitted as log(y - lrr_A), the input enters additively
    # (as the mean left-atrial pressure does for pressure) and the fit is exact
    rng = np.random.default_rng(3)
    x, xt = (LO + (HI - LO) * rng.random((m, 8)) for m in (300, 100))
    j = NAMES.index("lrr_A")
    t = np.linspace(0, 1, 16)
    f = 1 + 0.3 * np.sin(2 * np.pi * t)

    def records(z):
        u = _u(z)
        a = z[:, j, None] + 30 * np.exp(0.6 * u[:, 0])[:, None] * f[None]
        b = z[:, j, None] + 8 * np.exp(0.3 * u[:, 1])[:, None] * np.ones(16)[None]
        return {"wave": np.stack([a, b], axis=1)}

    transform = OutputTransform("log", 0.0, "lrr_A")
    sur = build_accurate(x, records(x), layout={"wave": LAYOUT["wave"]}, max_degree=3,
                         output_transforms={"wave": transform})
    np.testing.assert_allclose(sur.predict(xt)["wave"], records(xt)["wave"], rtol=1e-6)
    # exact moments: E[e^{cu}] = sinh(c)/c for u ~ U[-1, 1]; lrr_A ~ U[10, 50]
    m1, m2 = np.sinh(0.6) / 0.6, np.sinh(1.2) / 1.2
    var_g = 900 * (m2 - m1 ** 2) * f ** 2
    var_b = 40.0 ** 2 / 12
    np.testing.assert_allclose(sur.mean["wave"][0], 30 + 30 * m1 * f, rtol=1e-3)
    np.testing.assert_allclose(sur.sd["wave"][0], np.sqrt(var_b + var_g), rtol=5e-3)
    s1, st = sur.sobol("wave", vessel="A")
    np.testing.assert_allclose(s1[j], var_b / (var_b + var_g), atol=0.01)
    np.testing.assert_allclose(s1[0], var_g / (var_b + var_g), atol=0.01)
    np.testing.assert_allclose(st[j], s1[j], atol=0.01)
    # the base survives a round trip; outputs below base - shift are refused by name
    sur.save(tmp_path / "based")
    back = load_surrogate(tmp_path / "based")
    assert back.transform("wave") == transform
    np.testing.assert_allclose(back.predict(xt[:4])["wave"], records(xt[:4])["wave"],
                               rtol=1e-5)
    low = records(x)["wave"].reshape(len(x), -1) - 200.0
    with pytest.raises(ValueError, match="outputs - lrr_A reach"):
        transform.forward(low, x[:, j])


def test_ten_input_surrogate_takes_the_eight_parameters_alone():
    # a ten-input surrogate evaluated at the eight parameters uses the shipped waveforms'
    # cardiac output and left-atrial pressure, as a solve without them does
    from model.boundary import BOUNDARY_SPECS, nominal_boundary

    b10 = {**BOUNDS, **{k: (s.lower, s.upper) for k, s in BOUNDARY_SPECS.items()}}
    lo10 = np.array([v[0] for v in b10.values()])
    hi10 = np.array([v[1] for v in b10.values()])
    rng = np.random.default_rng(4)
    x = lo10 + (hi10 - lo10) * rng.random((200, 10))

    def rec(z):
        return {"level": np.stack([z[:, 8] + z[:, 3], z[:, 9] * z[:, 4], z[:, 5]], 1)}

    sur = build_accurate(x, rec(x), bounds=b10, layout={"level": LAYOUT["level"]},
                         max_degree=2, output_transforms={}, pod_tol=1e-12)
    nb = nominal_boundary()
    x8 = LO + (HI - LO) * rng.random((5, 8))
    full = np.hstack([x8, np.tile([nb["cardiac_output"], nb["la_mean_pressure"]], (5, 1))])
    np.testing.assert_allclose(sur.predict(x8)["level"], sur.predict(full)["level"])
    np.testing.assert_allclose(sur.predict(x8)["level"], rec(full)["level"], rtol=1e-6)  # float32 modes
    point = dict(zip(NAMES, x8[0], strict=True))
    np.testing.assert_allclose(sur.predict(point)["level"], rec(full[:1])["level"][0],
                               rtol=1e-6)
    with pytest.raises(ValueError, match=r"points must have shape \(k, 10\)"):
        sur.predict(x8[:, :7])
    with pytest.raises(ValueError, match="missing: alpha"):
        sur.predict({k: v for k, v in point.items() if k != "alpha"})


def test_build_refuses_to_fit_on_an_ensemble_left_incomplete(tmp_path, monkeypatch):
    """A lost Dask cluster leaves samples pending: the build stops before any fit or ship."""
    from model.uq import accurate, ensemble

    calls = []

    def stopped(store, n, **kwargs):
        calls.append(store)
        return ensemble.RunReport(str(store), n, 7, 1, n - 8, 8, 1, 1.0, 0.1, (), (), [],
                                  "")

    monkeypatch.setattr(ensemble, "run_ensemble", stopped)
    out = tmp_path / "surrogate"
    with pytest.raises(RuntimeError, match=r"stopped with 24 of 32 samples not run"):
        accurate.run_build("corrected", n_train=64, n_test=32, train_store=tmp_path / "tr",
                           test_store=tmp_path / "te", output=out, ship=True,
                           progress=False)
    assert len(calls) == 1 and not out.exists()
