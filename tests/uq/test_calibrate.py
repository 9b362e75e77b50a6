"""Calibration: data checks, the forward map, the likelihood, and a solver-made case."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from model.units import PERIOD_S
from model.uq.calibrate import (
    CalibrationError,
    ForwardMap,
    Measurements,
    Posterior,
    Series,
    parse_noise,
    read_measurements,
    series_times,
    spline_matrix,
)
from model.uq.surrogate import load_surrogate


@pytest.fixture(scope="module")
def sur():
    return load_surrogate("corrected", fidelity="direct")


def _write_csv(path, header, rows):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def _mpa_rows(n=16, value=lambda t: 20 + 5 * np.sin(2 * np.pi * t / PERIOD_S)):
    t = (np.arange(n) + 1) * PERIOD_S / n
    return [[f"{x:.6f}", "MPA", "proximal", f"{value(x):.6f}"] for x in t]


HEADER = ["time_in_cycle_s", "vessel_name", "location", "pressure_mmHg"]


# ------------------------------------------------------------------ reading and checking data


def test_csv_subset_is_read_per_vessel_and_location(tmp_path):
    rows = _mpa_rows() + [[r[0], "LPA", "mid", r[3]] for r in _mpa_rows(8)]
    m = read_measurements(_write_csv(tmp_path / "d.csv", HEADER, rows))
    assert [(s.group, s.vessel, s.location, s.values.size) for s in m.series] == [
        ("pressure", "MPA", "proximal", 16), ("pressure", "LPA", "mid", 8)]
    assert m.n_values == 24


def test_csv_with_area_column_ignores_it_with_a_note(tmp_path):
    rows = [r + ["1.0", "2.0"] for r in _mpa_rows()]
    m = read_measurements(_write_csv(tmp_path / "d.csv", HEADER + ["flow_ml_s", "area_cm2"],
                                     rows))
    assert {s.group for s in m.series} == {"pressure", "flow"}
    assert any("area_cm2" in n for n in m.notes)


@pytest.mark.parametrize("mutate, message", [
    (lambda rows: rows.__setitem__(3, [rows[3][0], "XPA", "proximal", "1"]), "unknown vessel 'XPA'"),
    (lambda rows: rows.__setitem__(3, [rows[3][0], "MPA", "middle", "1"]), "unknown location"),
    (lambda rows: rows.__setitem__(3, [rows[3][0], "MPA", "proximal", "nan"]), "not finite"),
    (lambda rows: rows.__setitem__(3, [rows[3][0], "MPA", "proximal", "abc"]), "not a number"),
    (lambda rows: rows.__setitem__(3, [rows[1][0], "MPA", "proximal", "1"]),
     "not strictly increasing"),
    (lambda rows: [r.__setitem__(0, f"{2 * float(r[0]):.6f}") for r in rows], "wrong period"),
])
def test_bad_csv_is_refused_naming_the_problem(tmp_path, mutate, message):
    rows = _mpa_rows()
    mutate(rows)
    with pytest.raises(CalibrationError, match=message):
        read_measurements(_write_csv(tmp_path / "d.csv", HEADER, rows))


def test_unknown_csv_column_is_refused_by_name(tmp_path):
    rows = [r + ["3"] for r in _mpa_rows()]
    with pytest.raises(CalibrationError, match="unknown column.*velocity"):
        read_measurements(_write_csv(tmp_path / "d.csv", HEADER + ["velocity"], rows))


def test_json_summaries_and_boundary_values(tmp_path):
    p = tmp_path / "rhc.json"
    p.write_text(json.dumps({"MPA": {"systolic_mmHg": 32, "diastolic_mmHg": 12, "mean_mmHg": 19},
                             "cardiac_output_l_min": 4.9, "wedge_mmHg": 9}))
    m = read_measurements(p)
    (s,) = m.series
    assert s.stats == ("max", "min", "mean") and s.values.tolist() == [32, 12, 19]
    assert m.boundary["cardiac_output"] == pytest.approx((4.9, 0.49))
    assert m.boundary["la_mean_pressure"] == (9.0, 2.0)


@pytest.mark.parametrize("payload, message", [
    ({"MPA": {"systolic_mmHg": 30}, "heart_rate": 70}, "unknown key.*heart_rate"),
    ({"MPA": {"sys": 30}}, "unknown key.*'sys'"),
    ({"Aorta": {"mean_mmHg": 90}}, "unknown key.*Aorta"),
    ({"MPA": {"systolic_mmHg": 10, "diastolic_mmHg": 20}}, "not above diastolic"),
    ({"MPA": {"mean_mmHg": None}}, "not a number"),
    ({"wedge_sd_mmHg": 1}, "without wedge_mmHg"),
])
def test_bad_json_is_refused(tmp_path, payload, message):
    p = tmp_path / "rhc.json"
    p.write_text(json.dumps(payload))
    with pytest.raises(CalibrationError, match=message):
        read_measurements(p)


def test_noise_option_parsing():
    assert parse_noise(None) is None
    assert parse_noise(["1.5"])["pressure"] == 1.5
    assert parse_noise(["pressure=2", "flow=3"]) == {"pressure": 2.0, "flow": 3.0}
    with pytest.raises(CalibrationError, match="unknown group 'area'"):
        parse_noise(["area=1"])
    with pytest.raises(CalibrationError, match="positive"):
        parse_noise(["-1"])


def test_bad_data_writes_nothing(tmp_path):
    from model.cli import main
    from model.uq.cli import register  # noqa: F401  (the command exists)

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"MPA": {"mean_mmHg": 20}, "pulse": 3}))
    out = tmp_path / "out"
    assert main(["calibrate", "--data", str(bad), "--output", str(out)]) == 2
    assert not out.exists()


# ------------------------------------------------------------------ the forward map


def test_series_times_are_the_solvers_every_fourth_sample():
    t = series_times()
    assert t.size == 128
    assert t[0] == pytest.approx(PERIOD_S / 512) and t[1] - t[0] == pytest.approx(PERIOD_S / 128)


def test_periodic_spline_is_exact_on_the_knots_and_on_smooth_periodic_series():
    knots = series_times()
    W = spline_matrix(knots)
    np.testing.assert_allclose(W, np.eye(128), atol=1e-12)
    f = lambda t: np.sin(2 * np.pi * t / PERIOD_S) + 0.3 * np.cos(6 * np.pi * t / PERIOD_S)  # noqa: E731
    t = np.linspace(0, PERIOD_S, 333)
    np.testing.assert_allclose(spline_matrix(t) @ f(knots), f(t), atol=2e-5)


def test_prefix_tree_basis_equals_the_tensor_basis(sur):
    # the likelihood's design matrix (prefix tree) against TensorBasis.evaluate, on the
    # shipped basis (a log-mapped input among them) and a small one with all three maps
    from model.uq.calibrate import _PrefixBasis
    from model.uq.marginals import TensorBasis, hyperbolic_indices

    rng = np.random.default_rng(3)
    lo = np.array([b[0] for b in sur.bounds.values()])
    hi = np.array([b[1] for b in sur.bounds.values()])
    x = lo + rng.random((37, len(lo))) * (hi - lo)
    fast = _PrefixBasis(sur.basis)
    np.testing.assert_allclose(fast.evaluate(x), sur.basis.evaluate(x), rtol=1e-13, atol=1e-13)
    coef = rng.normal(size=(len(sur.basis.multi_indices), 3))
    np.testing.assert_allclose(fast.leaves(x) @ fast.rows(coef), sur.basis.evaluate(x) @ coef,
                               rtol=1e-11, atol=1e-11)
    # 37 points run in blocks (a partial one last), one point alone point by point: the
    # same products, bit for bit
    from model.uq.calibrate import PREFIX_POINTS

    assert 1 < PREFIX_POINTS <= 37
    np.testing.assert_array_equal(fast.leaves(x), np.vstack([fast.leaves(v) for v in x]))
    small = TensorBasis.from_maps({"a": "log", "b": "reciprocal"},
                                  {"a": (1.0, 5.0), "b": (0.5, 2.0), "c": (-1.0, 3.0)},
                                  hyperbolic_indices(3, 5, 0.8))
    y = np.column_stack([rng.uniform(1, 5, 11), rng.uniform(0.5, 2, 11), rng.uniform(-1, 3, 11)])
    np.testing.assert_allclose(_PrefixBasis(small).evaluate(y), small.evaluate(y), rtol=1e-13,
                               atol=1e-13)


@pytest.mark.parametrize("moves", [(("SnookerMove", 1.0),), (("KDEMove", 1.0),), None],
                         ids=["snooker", "kde", "mixture"])
def test_mcmc_moves_sample_a_correlated_gaussian(moves):
    # The sampler's moves must leave the target invariant: on an 8-d Gaussian with unequal,
    # correlated axes the draws' covariance is the target's. (emcee 3.1.6's own
    # DESnookerMove fails this: variances 0.64 of the target's, <r^2> 5.2 instead of 8.)
    import emcee

    from model.uq.calibrate import MIN_WALKERS, MOVES, make_moves

    d = 8
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(d, d)))
    cov = q @ np.diag(np.geomspace(0.05, 4.0, d)) @ q.T
    prec = np.linalg.inv(cov)

    def log_prob(x):
        return -0.5 * np.einsum("ki,ij,kj->k", x, prec, x)

    walkers = MIN_WALKERS  # as the calibration runs them
    sampler = emcee.EnsembleSampler(walkers, d, log_prob, vectorize=True,
                                    moves=make_moves(moves or MOVES))
    sampler.random_state = np.random.RandomState(11).get_state()
    sampler.run_mcmc(rng.multivariate_normal(np.zeros(d), cov, walkers), 4000, progress=False)
    draws = sampler.get_chain(discard=500, flat=True)
    r2 = np.einsum("ki,ij,kj->k", draws, prec, draws)
    assert np.mean(r2) == pytest.approx(d, rel=0.04)
    np.testing.assert_allclose(np.var(draws, axis=0) / np.diag(cov), 1.0, atol=0.1)


def test_vectorised_acceptance_gives_emcees_chains():
    # the one-comparison Metropolis test draws the same numbers as emcee's loop over the
    # walkers, and the log-probabilities taken as one array are the same: the same chain,
    # bit for bit, from the same seed
    import emcee

    from model.uq.moves import DEMove, VectorisedSampler

    def log_prob(x):
        return -0.5 * np.sum(x * x * np.arange(1.0, 5.0), axis=1)

    chains = []
    for move, kind in ((emcee.moves.DEMove(), emcee.EnsembleSampler),
                       (DEMove(), VectorisedSampler)):
        sampler = kind(16, 4, log_prob, vectorize=True, moves=[(move, 1.0)])
        sampler.random_state = np.random.RandomState(3).get_state()
        sampler.run_mcmc(np.random.default_rng(0).normal(size=(16, 4)), 300, progress=False)
        chains.append(sampler.get_chain())
    assert 0.1 < np.mean(chains[0][1:] != chains[0][:-1]) < 0.9  # moves and rejections
    np.testing.assert_array_equal(chains[1], chains[0])
    # and emcee's checks stay
    start = np.random.default_rng(0).normal(size=(16, 4))
    with pytest.raises(ValueError, match="returned NaN"):
        VectorisedSampler(16, 4, lambda x: np.full(len(x), np.nan),
                          vectorize=True).run_mcmc(start, 2, progress=False)
    with pytest.raises(ValueError, match="one value per walker"):
        VectorisedSampler(16, 4, lambda x: np.zeros(3), vectorize=True).run_mcmc(
            start, 2, progress=False)


def test_kde_move_is_scipys_kernel_density_with_scotts_bandwidth():
    # the proposal's density ratio is that of scipy.stats.gaussian_kde (as emcee's KDEMove)
    from scipy.stats import gaussian_kde

    from model.uq.moves import KDEMove

    rng = np.random.default_rng(2)
    c = rng.normal(size=(48, 8)) @ rng.normal(size=(8, 8))
    s = rng.normal(size=(48, 8))
    q, factor = KDEMove().get_proposal(s, [c], np.random.RandomState(0))
    kde = gaussian_kde(c.T)
    np.testing.assert_allclose(factor, kde.logpdf(s.T) - kde.logpdf(q.T), rtol=1e-9,
                               atol=1e-9)
    # and its draws come from that density: mean and covariance of many draws
    q, _ = KDEMove().get_proposal(np.zeros((20000, 8)), [c], np.random.RandomState(1))
    np.testing.assert_allclose(q.mean(axis=0), c.mean(axis=0), atol=0.1 * c.std())
    np.testing.assert_allclose(np.cov(q.T), kde.covariance + np.cov(c.T, bias=True),
                               atol=0.05 * np.abs(np.cov(c.T)).max())


def test_a_walker_that_never_moved_makes_the_autocorrelation_time_infinite():
    # emcee divides by a zero autocorrelation there (a warning, and NaN); a chain with a
    # stuck walker has not mixed, so the convergence test must fail, not pass on NaN
    from model.uq.calibrate import _integrated_time

    rng = np.random.default_rng(0)
    chain = rng.normal(size=(400, 6, 2))
    assert np.all(np.isfinite(_integrated_time(chain)))
    chain[:, 3, 1] = 0.5
    tau = _integrated_time(chain)
    assert np.isfinite(tau[0]) and tau[1] == np.inf


@pytest.mark.parametrize("steps", [999, 4096, 6001])
def test_autocorrelation_time_is_emcees_estimator_and_the_ar1_value(steps):
    # AR(1) chains x_t = phi x_{t-1} + e_t have tau = (1 + phi)/(1 - phi) = 19 for phi 0.9
    import emcee

    from model.uq.calibrate import _integrated_time

    rng = np.random.default_rng(steps)
    phi = np.array([0.0, 0.5, 0.9])
    e = rng.normal(size=(steps, 12, 3))
    chain = np.empty_like(e)
    chain[0] = e[0] / np.sqrt(1 - phi**2)
    for t in range(1, steps):
        chain[t] = phi * chain[t - 1] + e[t]
    tau = _integrated_time(chain)
    np.testing.assert_allclose(tau, emcee.autocorr.integrated_time(chain, tol=0), rtol=1e-10)
    if steps > 100 * 19:  # long enough for the estimator to be within 15 %
        np.testing.assert_allclose(tau, (1 + phi) / (1 - phi), rtol=0.15)


class _BoxGaussian:
    """A posterior-like target for ``_ensemble``: a Gaussian of sd ``sd`` at the centre of
    the unit box, with correlation ``rho`` between its first two axes."""

    def __init__(self, dim=3, sd=0.05, rho=0.0):
        self.dim, self.sd = dim, sd
        cov = np.eye(dim)
        cov[0, 1] = cov[1, 0] = rho
        self.prec = np.linalg.inv(cov)

    def from_z(self, z):
        return 0.5 + self.sd * np.asarray(z)

    def log_posterior(self, theta):
        theta = np.atleast_2d(theta)
        z = (theta - 0.5) / self.sd
        ok = np.all((theta > 0) & (theta < 1), axis=1)
        return np.where(ok, -0.5 * np.einsum("ki,ij,kj->k", z, self.prec, z), -np.inf)


class _BoxBend(_BoxGaussian):
    """A thin bent ridge across the unit box, ``theta_1 = 0.2 + 0.6 (theta_0 - 0.5)^2`` with
    a Gaussian spread of 0.001 across it: theta_0 is uniform on (0, 1) and
    ``theta_1 - f(theta_0)`` is N(0, 0.001^2), exactly."""

    width = 1e-3

    def __init__(self):
        super().__init__(dim=2)

    @staticmethod
    def ridge(t):
        return 0.2 + 0.6 * (t - 0.5) ** 2

    def log_posterior(self, theta):
        theta = np.atleast_2d(theta)
        ok = np.all((theta > 0) & (theta < 1), axis=1)
        z = (theta[:, 1] - self.ridge(theta[:, 0])) / self.width
        return np.where(ok, -0.5 * z * z, -np.inf)


class _BoxWave(_BoxGaussian):
    """A thin ridge that waves across the unit box, ``theta_1 = 0.5 + 0.3 sin(3 pi
    theta_0)``: no quadratic straightens it, and differential-evolution moves need far more
    steps than a test has."""

    def __init__(self):
        super().__init__(dim=2)

    def log_posterior(self, theta):
        theta = np.atleast_2d(theta)
        ok = np.all((theta > 0) & (theta < 1), axis=1)
        z = (theta[:, 1] - 0.5 - 0.3 * np.sin(3 * np.pi * theta[:, 0])) / 1e-4
        return np.where(ok, -0.5 * z * z, -np.inf)


def test_ensemble_tests_convergence_as_its_chain_grows_and_keeps_to_its_time(monkeypatch):
    import math

    from model.uq import calibrate as cal

    sizes = []
    real = cal._integrated_time
    monkeypatch.setattr(cal, "_integrated_time", lambda ch: sizes.append(len(ch)) or real(ch))
    kept, info, shear = cal._ensemble(_BoxGaussian(), np.zeros(3), np.eye(3), 12, 1,
                                      max_steps=10**6, chunk=250, steps_per_tau=50.0,
                                      seconds=120.0)
    assert info["autocorrelation_converged"]
    assert kept.shape[1] * info["thin"] >= 50.0 * max(info["autocorrelation_time"])
    # tested after each 10 % of growth, not every 250 steps
    steps = info["steps"]
    assert len(sizes) <= 2 + math.log(steps / 250) / math.log(1 + cal.CHECK_GROWTH)
    # a Gaussian is not a curved ridge: no shear, whether or not the pilot was reached
    assert shear is None and info["sheared_directions"] == 0 and info["pilot_steps"] == 0
    # a target it cannot converge on in the time given: stopped on time, reported as such
    sizes.clear()
    _, info, _ = cal._ensemble(_BoxWave(), np.zeros(2), np.eye(2), 12, 2, max_steps=10**7,
                               chunk=250, steps_per_tau=50.0, seconds=2.0)
    assert not info["autocorrelation_converged"]
    assert 2.0 <= info["seconds"] < 3.0


def test_quadratic_shear_is_one_to_one_with_unit_jacobian_and_straightens_a_bent_ridge():
    from model.uq.moves import QuadraticShear

    rng = np.random.default_rng(4)
    n, d = 20000, 5
    x = rng.normal(size=(n, d)) * [1.0, 0.7, 0.5, 0.3, 1.0]
    x[:, 4] = 0.3 * x[:, 0] ** 2 - 0.2 * x[:, 0] * x[:, 1] + 0.02 * rng.normal(size=n)
    shear = QuadraticShear.fit(x)
    assert shear.k == 1  # the bent direction; the others are Gaussian
    w = shear.from_theta(x)
    np.testing.assert_allclose(shear.to_theta(w), x, atol=1e-12)
    # what is left across the ridge is its own width (0.02), not the bend (sd ~0.45)
    assert np.std(w[:, 0]) == pytest.approx(0.02, rel=0.05)
    assert np.std(x[:, 4]) > 0.4
    # Jacobian 1 everywhere (central differences, far from the draws too)
    for w0 in (w[0], w[1] + 3.0):
        h = 1e-6
        jac = np.stack([(shear.to_theta(w0 + h * e) - shear.to_theta(w0 - h * e)) / (2 * h)
                        for e in np.eye(d)], axis=1)
        assert np.linalg.det(jac) == pytest.approx(1.0, abs=1e-6)
    # two bent directions: both straightened, or the most bent one only when asked
    x2 = x.copy()
    x2[:, 3] = 0.2 * x[:, 1] ** 2 + 0.01 * rng.normal(size=n)
    both = QuadraticShear.fit(x2)
    assert both.k == 2 and min(both.shares) > 0.9
    one = QuadraticShear.fit(x2, most=1)
    assert one.k == 1 and one.shares == both.shares[:1]
    # a Gaussian, however correlated, is left straight (k = 0: the rotation only)
    g = rng.normal(size=(n, d)) @ rng.normal(size=(d, d))
    assert QuadraticShear.fit(g).k == 0
    # too few draws for the quadratic terms, or a direction with no spread: no shear
    assert QuadraticShear.fit(x[:50]) is None
    stuck = x.copy()
    stuck[:, 2] = 0.1
    assert QuadraticShear.fit(stuck) is None


def test_a_bent_ridge_converges_once_the_pilot_straightens_it():
    # in theta the ensemble's autocorrelation time on the bent ridge is 130-160 steps; after
    # the pilot it goes on in sheared coordinates, where the ridge is straight, and its kept
    # draws (mapped back) have the target's exact law
    from model.uq import calibrate as cal

    target = _BoxBend()
    kept, info, shear = cal._ensemble(target, np.zeros(2), np.eye(2), 24, 3, max_steps=10**6,
                                      chunk=250, steps_per_tau=50.0, seconds=60.0)
    assert shear is not None and info["sheared_directions"] == 1
    assert info["pilot_steps"] >= cal.PILOT_STEPS
    assert info["burn_in"] >= info["pilot_steps"]  # the pilot's draws are not kept
    assert info["autocorrelation_converged"] and max(info["autocorrelation_time"]) < 20
    flat = kept.reshape(-1, 2)
    assert np.mean(flat[:, 0]) == pytest.approx(0.5, abs=0.02)
    assert np.std(flat[:, 0]) == pytest.approx(math.sqrt(1 / 12), rel=0.05)
    across = flat[:, 1] - target.ridge(flat[:, 0])
    assert abs(np.mean(across)) < 1e-4
    assert np.std(across) == pytest.approx(target.width, rel=0.05)
    # without the shear, the same moves from walkers already on the ridge mix 5x slower
    rng = np.random.default_rng(0)
    sampler = cal._sampler(target, 24, 3)
    start = rng.uniform(0.1, 0.9, 24)
    sampler.run_mcmc(np.c_[start, target.ridge(start)], 6000, progress=False)
    tau = cal._integrated_time(sampler.get_chain()[3000:])
    assert np.max(tau) > 5 * max(info["autocorrelation_time"])


def test_ensembles_that_stopped_apart_are_joined_and_continued_to_the_joint_criterion():
    from model.uq import calibrate as cal

    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(4, 700, 2)), rng.normal(size=(4, 500, 2))
    joined = cal._joined([a, b])
    assert joined.shape == (8, 500, 2)
    np.testing.assert_array_equal(joined[:4], a[:, 200:])  # the last draws of the longer
    # AR(1) draws of tau 19: 1.1 x 50 x 19 = 1045 draws are needed
    e = rng.normal(size=(1200, 8, 1))
    x = np.empty_like(e)
    x[0] = e[0] / np.sqrt(1 - 0.81)
    for t in range(1, len(e)):
        x[t] = 0.9 * x[t - 1] + e[t]
    chains = np.swapaxes(x, 0, 1)
    tau = float(cal._integrated_time(x)[0])
    assert cal._missing_draws(chains[:, :400]) == pytest.approx(
        math.ceil(55 * float(cal._integrated_time(x[:400])[0])) - 400, abs=0)
    assert cal._missing_draws(chains) == max(0, math.ceil(55 * tau) - 1200)
    # the continuation: the same walkers, from where they stopped, for the draws asked
    target = _BoxGaussian()
    start = target.from_z(rng.normal(size=(12, 3)))
    more = cal._extend(target, start, seed=1, draws=300, seconds=60.0)
    assert more.shape == (12, 300, 3)
    assert np.max(np.abs(more[:, 0] - start)) < 0.5  # one THIN-step block from the start
    np.testing.assert_allclose(more.reshape(-1, 3).std(axis=0), 0.05, rtol=0.15)
    # an ensemble that went on in sheared coordinates is continued in them, its draws
    # returned in theta
    from model.uq.moves import QuadraticShear

    shear = QuadraticShear(np.full(3, 0.5), np.eye(3), 1, rng.normal(size=(6, 1)) * 0.01)
    more = cal._extend(target, start, seed=1, draws=300, seconds=60.0, shear=shear)
    assert more.shape == (12, 300, 3)
    np.testing.assert_allclose(more.reshape(-1, 3).std(axis=0), 0.05, rtol=0.15)


def test_ensembles_stopping_rhat_is_arviz_rank_normalised_split_rhat():
    # the ensembles' own stopping test must be the criterion the result is judged by: equal
    # to arviz.rhat (walkers as chains), with the ties of rejected moves and an odd length
    import arviz as az

    from model.uq.calibrate import _rhat

    rng = np.random.default_rng(8)
    for walkers, draws in ((96, 400), (12, 301)):
        x = np.round(np.cumsum(rng.normal(size=(walkers, draws, 3)), axis=1) * 0.1, 1)
        x[:, :, 2] = rng.normal(size=(walkers, draws))  # a well-mixed one
        expected = [float(az.rhat(x[:, :, j])) for j in range(3)]
        np.testing.assert_allclose(_rhat(x), expected, rtol=1e-12)
        assert _rhat(x)[2] < 1.02 < _rhat(x)[0]
    x[3, :, 1] = 0.5  # a walker that never moved: no finite value, never converged
    assert _rhat(x)[1] > 1.05


def test_burn_in_follows_the_autocorrelation_time_and_keeps_half_at_least():
    from model.uq.calibrate import _burn_in

    assert _burn_in(10000, 50.0) == 1000  # a tenth of the chain
    assert _burn_in(10000, 300.0) == 1500  # five autocorrelation times
    assert _burn_in(10000, 1500.0) == 5000  # never more than half
    assert _burn_in(1000, float("inf")) == 500


def test_forward_map_matches_the_surrogates_prediction(sur):
    t = series_times()
    data = Measurements((Series("pressure", "LPA", "mid", np.zeros(128), times=t),
                         Series("pressure", "MPA", "proximal", np.zeros(3),
                                stats=("max", "min", "mean"))))
    fmap = ForwardMap(sur, data)
    x = np.array([list(sur.nominal().values())])
    (y1, e1), (y2, _e2) = fmap.observe(x)
    pred = sur.predict(sur.nominal(), error=True)
    i, j = sur.index("vessel", "LPA"), 1
    np.testing.assert_allclose(y1[0], pred["pressure"][i, j], rtol=1e-5)
    # the 1-sigma error is the error modes' (fitted to the test runs' residuals), and the
    # surrogate's 90 % band (leave-one-out residuals) says the same within 25 %
    assert sur.error_modes, "the shipped surrogate carries its error modes"
    np.testing.assert_allclose(e1[0] * 1.6448536269514722 / pred.error["pressure"][i, j],
                               1.0, atol=0.25)
    mpa = pred["pressure"][sur.index("vessel", "MPA"), 0]
    assert y2[0, 0] >= mpa.max() - 1e-6 and y2[0, 1] <= mpa.min() + 1e-6
    assert y2[0, 2] == pytest.approx(mpa.mean(), abs=0.05)


@pytest.mark.parametrize("points", [3, 12])  # per-point kernel; matrix products
def test_likelihood_equals_the_dense_gaussian(sur, points):
    # The Woodbury form against log N(obs; y, s^2 I + F^T F + diag(e^2 - diag F^T F)) done
    # densely, for a waveform and for summaries.
    from model.uq.calibrate import GEMM_POINTS

    assert (points >= GEMM_POINTS) == (points == 12)
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, PERIOD_S, 20))
    obs = 20 + rng.normal(size=20)
    data = Measurements((Series("pressure", "MPA", "proximal", obs, times=t),
                         Series("pressure", "LPA", "proximal", np.array([30.0, 9.0, 17.0]),
                                stats=("max", "min", "mean"))))
    post = Posterior(ForwardMap(sur, data), {"pressure": 0.7})
    theta = rng.uniform(0.1, 0.9, size=(points, post.dim))
    ll = post.log_likelihood(theta)
    pred = post.fmap.observe_correlated(post.to_x(theta))
    assert pred[0][2].shape[1] >= 2  # several correlated modes
    for k in range(points):
        dense = 0.0
        for (y, e, f), o in zip(pred, (obs, data.series[1].values), strict=True):
            fk = f[k]
            cov = (0.49 * np.eye(len(o)) + fk.T @ fk
                   + np.diag(np.maximum(e[k] ** 2 - np.sum(fk ** 2, axis=0), 0.0)))
            r = o - y[k]
            sign, logdet = np.linalg.slogdet(cov)
            dense += -0.5 * (r @ np.linalg.solve(cov, r) + logdet
                             + len(o) * math.log(2 * math.pi))
        assert ll[k] == pytest.approx(dense, rel=1e-10)
    assert np.all(post.log_likelihood(np.full((1, post.dim), 1.2)) == -np.inf)


def test_fast_exp_is_numpys_to_an_ulp_or_two():
    from model.uq.kernels import FAST_EXP_LIMIT, fast_exp

    rng = np.random.default_rng(8)
    x = np.concatenate([rng.uniform(-30.0, 30.0, 20000), rng.uniform(1.0, 7.0, 20000),
                        [0.0, -0.0, 1e-300, 0.5 * math.log(2.0), -0.5 * math.log(2.0),
                         math.log(2.0), 699.0, -699.0]])
    got, want = fast_exp(x), np.exp(x)
    assert np.max(np.abs(got - want) / want) < 5e-16
    assert fast_exp(np.zeros((3, 4))).shape == (3, 4) and np.all(fast_exp(np.zeros(3)) == 1.0)
    # beyond the limit, and non-finite values, numpy's own
    edge = np.array([FAST_EXP_LIMIT + 5.0, -800.0, np.inf, -np.inf, np.nan])
    np.testing.assert_array_equal(fast_exp(edge), np.exp(edge))


@pytest.mark.parametrize("is_log", [True, False], ids=["log", "identity"])
@pytest.mark.parametrize("n, s2", [(512, 1.0), (37, 1.0), (37, 1e80), (16, 1e-90)])
def test_likelihood_kernels_agree(n, s2, is_log):
    # the matrix-product kernel on a transformed-space prediction against the per-point one
    # on the prediction and slope in output units, at data counts that are and are not
    # multiples of its log block, and at variances whose block products over- or underflow
    # (then it takes the logarithms one by one)
    # (the same exp on both sides: at a noise of 1e-45 an ulp of the prediction is the
    # whole residual; fast_exp against numpy's: test_fast_exp_is_numpys_to_an_ulp_or_two)
    from model.uq.kernels import fast_exp, modal_pairs
    from model.uq.kernels import gaussian_low_rank_separable as per_point_kernel
    from model.uq.kernels import gaussian_low_rank_transformed as transformed_kernel

    rng = np.random.default_rng(5)
    k, m = 10, 7
    t = rng.uniform(2.5, 3.5, (k, n)) if is_log else rng.normal(size=(k, n))
    sb = rng.uniform(5.0, 10.0, k)
    y = fast_exp(t) - sb[:, None] if is_log else t
    slope = fast_exp(t) if is_log else np.ones((k, n))
    obs = y[0] + rng.normal(size=n) * math.sqrt(s2)
    rest = rng.uniform(0.01, 0.5, n) * s2
    s2v = rng.uniform(0.5, 2.0, k) * s2
    scale = rng.uniform(0.5, 2.0, k)
    modal = rng.normal(size=(m, n)) * 0.02 * math.sqrt(s2)
    independent = (scale[:, None] * slope) ** 2 * rest[None, :]
    per_point, gemm = np.zeros(k), np.zeros(k)
    per_point_kernel(obs[None, :] - y, independent, s2v, scale, slope, modal, True, per_point)
    transformed_kernel(obs, t, sb, is_log, scale, rest, s2v, modal, modal_pairs(modal), gemm)
    assert np.all(np.isfinite(gemm))
    np.testing.assert_allclose(gemm, per_point, rtol=1e-11)


def test_modal_error_factors_recover_mode_variances_and_the_marginal_sd():
    # errors made along orthonormal modes with known variances: the fit gives them back,
    # and the factors' marginal variance on any block of columns equals sigma^2 there
    from model.uq.calibrate import modal_error_factors

    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(400, 5)))
    modes = q.T  # (5, 400), orthonormal rows
    v = np.array([4.0, 1.0, 0.25, 0.0, 0.01])
    sigma = np.sqrt((modes ** 2).T @ v)
    cols = np.arange(100, 228)
    f = modal_error_factors(modes, sigma, cols, energy=1.0)
    np.testing.assert_allclose(np.sum(f ** 2, axis=0), sigma[cols] ** 2, rtol=1e-6)
    # the covariance along the modes, not only its diagonal
    cov = modes[:, cols].T @ np.diag(v) @ modes[:, cols]
    np.testing.assert_allclose(f.T @ f, cov, atol=1e-8 * cov.max())
    assert len(modal_error_factors(modes, sigma, cols, energy=0.5)) < len(f)


def test_solver_error_of_a_waveform_lies_along_the_modal_factors(sur):
    # At a solver point, the surrogate's MPA-pressure error is mostly in the span of the
    # correlated factors (which the old rank-one "level" model missed: 3 % along it).
    from model.records import sample_record
    from model.solver import simulate

    truth = {"K_A": 9.0e5, "K_ST": 3.0e5, "K_V": 8.0e5, "alpha": 0.84, "beta": 0.66,
             "lrr_A": 30.0, "lrr_V": 20.0, "r_min": 0.01}
    truth = {k: truth.get(k, v) for k, v in sur.nominal().items()}
    rec = sample_record(simulate(truth, preset="corrected"))
    data = Measurements((Series("pressure", "MPA", "proximal", np.zeros(128),
                                times=series_times()),))
    fmap = ForwardMap(sur, data)
    [(y, e, f)] = fmap.observe_correlated(np.array([list(truth.values())]))
    delta = rec["pressure"][sur.index("vessel", "MPA"), 0] - y[0]
    q, _ = np.linalg.qr(f[0].T)
    along = np.sum((q.T @ delta) ** 2) / np.sum(delta ** 2)
    assert along > 0.7, along
    # and its size is within what the factors allow
    assert np.sum(delta ** 2) < 4 * np.sum(f[0] ** 2)


def test_boundary_data_needs_a_ten_input_surrogate(sur):
    data = Measurements((), {"cardiac_output": (5.0, 0.5)})
    if "cardiac_output" in sur.names:
        post = Posterior(ForwardMap(sur, data))
        assert post.boundary and post.boundary[0][1:] == (5.0, 0.5)
    else:
        with pytest.raises(CalibrationError, match="ten-input surrogate"):
            Posterior(ForwardMap(sur, data))


def test_measured_boundary_values_pick_the_ten_input_surrogate(tmp_path):
    from model.uq.calibrate import choose_surrogate
    from model.uq.surrogate import load_surrogate

    p = tmp_path / "rhc.json"
    p.write_text(json.dumps({"MPA": {"mean_mmHg": 19}, "wedge_mmHg": 9}))
    assert choose_surrogate(read_measurements(p), "corrected") == "boundary-corrected"
    # and the likelihood then takes the wedge pressure as the left-atrial input's datum
    sur = load_surrogate("boundary-corrected")
    post = Posterior(ForwardMap(sur, read_measurements(p)))
    assert [b[0] for b in post.boundary] == [sur.names.index("la_mean_pressure")]
    p.write_text(json.dumps({"MPA": {"mean_mmHg": 19}}))
    assert choose_surrogate(read_measurements(p), "corrected") == "corrected"
    # the reference preset's ten-input surrogate too
    p.write_text(json.dumps({"MPA": {"mean_mmHg": 19}, "cardiac_output_l_min": 5.0}))
    assert choose_surrogate(read_measurements(p), "reference") == "boundary-reference"
    sur = load_surrogate("boundary-reference")
    post = Posterior(ForwardMap(sur, read_measurements(p)))  # its direct part
    assert [b[0] for b in post.boundary] == [sur.names.index("cardiac_output")]


# ------------------------------------------------------------------ a case made by the solver


@pytest.fixture(scope="module")
def solver_case():
    # Synthetic data from the full solver (not the surrogate) at a prior point, 1 mmHg noise.
    from model.solver import simulate

    truth = {"K_A": 9.0e5, "K_ST": 3.0e5, "K_V": 8.0e5, "alpha": 0.84, "beta": 0.66,
             "lrr_A": 30.0, "lrr_V": 20.0, "r_min": 0.01}
    sol = simulate(truth, preset="corrected")
    rng = np.random.default_rng(7)
    idx = np.arange(0, 512, 8)
    t = sol.time_in_cycle_s[idx]
    p = sol.pressure_mmhg[idx, 0, 0] + rng.normal(0.0, 1.0, idx.size)
    return truth, Measurements((Series("pressure", "MPA", "proximal", p, times=t),))


def test_calibration_on_solver_data_fits_within_the_noise(sur, solver_case, tmp_path):
    from model.uq.calibrate import calibrate, write_outputs

    truth, data = solver_case
    res = calibrate(data, sur, noise_sd={"pressure": 1.0}, samples=500, seed=2,
                    max_steps=600, mcmc_seconds=60, profile_points=5, verify_draws=1,
                    workers=1)
    # the MAP survives the real model: solver-vs-data RMS at the noise level
    rms = res.verify["pressure_rms_mmHg"]
    assert 0.7 < rms < 1.5, rms
    assert res.verify["pressure_solver_vs_surrogate_rms_mmHg"] < 1.0
    # every true value lies inside the posterior's range and the profile interval
    for name, value in truth.items():
        p = res.parameters[name]
        lo, hi = p["ci95_profile"]
        assert lo - 1e-9 * abs(lo) <= value <= hi + 1e-9 * abs(hi) or not p["identifiable"], name
    # one pressure waveform cannot fix all eight: some are reported as not identifiable,
    # with intervals that reach a prior bound rather than spuriously tight ones
    verdicts = {k: v["verdict"] for k, v in res.parameters.items()}
    loose = [k for k, v in verdicts.items() if v != "identifiable"]
    assert loose, verdicts
    for k in loose:
        lo, hi = res.parameters[k]["ci95_profile"]
        plo, phi = res.parameters[k]["prior"]
        assert lo <= plo + 1e-9 * abs(plo) or hi >= phi - 1e-9 * abs(phi)
    d = res.diagnostics
    assert set(d) >= {"rhat", "ess_bulk", "autocorrelation_time", "converged"}
    assert d["converged"] == (d["rhat_max"] < 1.05 and d["ess_min"] >= 400
                              and d["autocorrelation_converged"])
    files = write_outputs(res, tmp_path / "out")
    names = {f.name for f in files}
    assert {"posterior.csv", "summary.json", "posterior.nc", "corner.png", "predictive.png",
            "profiles.png"} <= names
    post = np.genfromtxt(tmp_path / "out" / "posterior.csv", delimiter=",", names=True)
    assert post.shape == (500,) and set(post.dtype.names) == set(sur.names)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert set(summary["parameters"]["alpha"]) >= {"mean", "sd", "q05", "q50", "q95", "map",
                                                   "identifiable"}


def test_profile_is_the_maximum_over_starts(sur, solver_case):
    # The profile at each grid point is a maximum over the other inputs: no start of the
    # optimiser (random points of the box, the input held at the grid value) does better.
    # A profile from one warm start missed it by enough to move the lrr_A interval's end
    # across the true value when the data changed in their 13th digit.
    from model.uq.calibrate import CHI2_1_95, _maximise, _profile

    truth, data = solver_case
    post = Posterior(ForwardMap(sur, data), {"pressure": 1.0})
    box = post.box()
    x = np.array([truth[k] for k in post.names])
    start = (x - post.lower) / (post.upper - post.lower)
    map_theta, ll_max = _maximise(post.log_likelihood, start, box)
    rng = np.random.default_rng(3)
    draws = rng.random((400, post.dim))
    prof = _profile(post, map_theta, ll_max, 5, draws=draws)
    for name in ("alpha", "lrr_A"):
        i = post.names.index(name)
        lo, hi = post.lower[i], post.upper[i]
        for g, val in zip(prof[name]["grid"], prof[name]["log_likelihood"], strict=True):
            u = (g - lo) / (hi - lo)
            for s in rng.random((4, post.dim)):
                _, other = _maximise(post.log_likelihood, s, box, {i: u}, maxiter=200)
                # where the interval is decided: deviance up to three times the threshold
                if 2.0 * (ll_max - max(other, val)) <= 3 * CHI2_1_95:
                    assert other <= val + 0.2, (name, g, other, val)


@pytest.mark.slow
def test_posterior_intervals_cover_the_truth_at_the_calibrated_rate(sur):
    # A batch of solver-made cases at random prior points (catheter summaries with 1 mmHg
    # noise): the 90 % intervals should hold the true values about 90 % of the time.
    from model.solver import simulate
    from model.uq.calibrate import calibrate

    rng = np.random.default_rng(20261215)
    hits = []
    for _case in range(8):
        truth = {k: float(lo + (hi - lo) * rng.random()) for k, (lo, hi) in sur.bounds.items()}
        sol = simulate(truth, preset="corrected")
        series = []
        for v, name in ((0, "MPA"), (1, "LPA"), (2, "RPA")):
            p = sol.pressure_mmhg[:, 0, v]
            vals = np.array([p.max(), p.min(), p.mean()]) + rng.normal(0.0, 1.0, 3)
            series.append(Series("pressure", name, "proximal", vals, stats=("max", "min", "mean")))
        res = calibrate(Measurements(tuple(series)), sur, noise_sd={"pressure": 1.0},
                        samples=1000, seed=1, mcmc_seconds=60, profile_points=3, verify=False,
                        workers=2)
        hits += [res.parameters[k]["q05"] <= v <= res.parameters[k]["q95"]
                 for k, v in truth.items()]
    rate = float(np.mean(hits))
    print(f"90 % interval coverage over {len(hits)} parameter values: {rate:.2f}")
    assert 0.75 <= rate <= 1.0
