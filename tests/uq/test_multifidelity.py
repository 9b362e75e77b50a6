"""Multi-fidelity surrogates: the linear model's jumps, and linear model + delta plumbing."""

from __future__ import annotations

import numpy as np
import pytest

from model.linear_model import LinearModel
from model.params import bounds, nominal
from model.solver import simulate
from model.uq.accurate import build_accurate, build_delta
from model.uq.multifidelity import (
    LOW_FIDELITY_DIR,
    MultiFidelitySurrogate,
    low_fidelity_records,
)
from model.uq.surrogate import Surrogate, load_surrogate

SPEC = {"model": "linear", "preset": "corrected", "n_harmonics": 64,
        "inflow": "reconstructed"}


def test_linear_model_follows_the_jumps_of_the_flow_split():
    # The trees' vessel counts are integer functions of alpha: between these five alpha
    # values (0.0005 apart, near nominal) the mean flows of the 27 vessels jump by up to
    # 0.46 mL/s, up and down, which no polynomial in alpha follows. The linear model, with
    # the same trees, jumps with the solver: the steps agree to 1 % of the largest.
    alphas = nominal()["alpha"] + np.linspace(-0.0015, 0.0005, 5)
    lm = LinearModel("corrected")
    q_sol, q_lin = [], []
    for a in alphas:
        q_sol.append(simulate({"alpha": float(a)}, preset="corrected")
                     .blood_flow_ml_s[:, 1].mean(axis=0))
        q_lin.append(lm.solution({"alpha": float(a)}).blood_flow_ml_s[:, 1].mean(axis=0))
    d_sol, d_lin = np.diff(q_sol, axis=0), np.diff(q_lin, axis=0)
    largest = np.abs(d_sol).max()
    assert largest > 0.3  # mL/s: a jump, not a smooth trend (0.46 measured)
    assert np.any(d_sol > 0.1) and np.any(d_sol < -0.1)  # of both signs
    assert np.abs(d_lin - d_sol).max() < 0.01 * largest


def test_low_fidelity_records_in_processes_equal_serial():
    rng = np.random.default_rng(5)
    box = bounds()
    X = np.array([[lo + (hi - lo) * rng.random() for lo, hi in box.values()]
                  for _ in range(3)])
    serial = low_fidelity_records(SPEC, list(box), X)
    parallel = low_fidelity_records(SPEC, list(box), X, workers=2, chunk=1)
    assert set(serial) == set(parallel)
    for k in serial:
        np.testing.assert_array_equal(serial[k], parallel[k])
    lm = LinearModel("corrected")
    one = lm.record(dict(zip(box, X[1], strict=True)))
    for k in serial:
        np.testing.assert_array_equal(serial[k][1], one[k])


@pytest.fixture(scope="module")
def toy_multifidelity(tmp_path_factory):
    """A multi-fidelity surrogate of a known 'solver': the linear model plus a linear
    function of K_A (0.02 of the output's scale per unit of the prior's width)."""
    box = bounds()
    rng = np.random.default_rng(11)
    X = np.array([[lo + (hi - lo) * rng.random() for lo, hi in box.values()]
                  for _ in range(20)])
    lf = low_fidelity_records(SPEC, list(box), X)
    u = (X[:, 0] - box["K_A"][0]) / (box["K_A"][1] - box["K_A"][0])

    scale = {k: 0.02 * float(np.abs(v).mean()) for k, v in lf.items()}

    def solver(lf_rec, u):
        return {k: v + scale[k] * u.reshape((-1,) + (1,) * (v.ndim - 1))
                for k, v in lf_rec.items()}

    records = solver(lf, u)
    direct = build_accurate(X, records, max_degree=1, output_transforms={},
                            metadata={"preset": "corrected"})
    delta = build_delta(X, records, lf, SPEC, metadata={"preset": "corrected"})
    path = tmp_path_factory.mktemp("mf")
    MultiFidelitySurrogate(delta, direct).save(path)
    return path, box, solver


def test_multifidelity_predicts_linear_model_plus_delta(toy_multifidelity):
    path, box, solver = toy_multifidelity
    mf = load_surrogate(path)
    assert isinstance(mf, MultiFidelitySurrogate)
    assert isinstance(load_surrogate(path, fidelity="direct"), Surrogate)
    rng = np.random.default_rng(12)
    X = np.array([[lo + (hi - lo) * rng.random() for lo, hi in box.values()]
                  for _ in range(2)])
    lf = low_fidelity_records(SPEC, list(box), X)
    truth = solver(lf, (X[:, 0] - box["K_A"][0]) / (box["K_A"][1] - box["K_A"][0]))
    pred = mf.predict(X, error=True)
    for k in truth:
        scale = np.abs(truth[k]).max()
        np.testing.assert_allclose(pred[k], truth[k], atol=1e-4 * scale, err_msg=k)
        assert pred.error[k].shape == truth[k].shape
    # one point as a mapping; the precomputed linear records give the same answer
    one = mf.predict(dict(zip(box, X[0], strict=True)))
    again = mf.predict(X[:1], low_fidelity={k: v[:1] for k, v in lf.items()})
    for k in truth:
        np.testing.assert_allclose(one[k], pred[k][0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(again[k][0], pred[k][0], rtol=1e-12, atol=1e-12)
    # some columns at one point: the same values
    values, errors = mf.predict_columns(X[0], {"pressure": [(0, 10), (200, 260)],
                                               "distal_cs": [(5, 9)]}, error=True)
    flat = pred["pressure"][0].ravel()
    np.testing.assert_allclose(values["pressure"], np.r_[flat[:10], flat[200:260]],
                               rtol=1e-6)
    np.testing.assert_allclose(values["distal_cs"], pred["distal_cs"][0].ravel()[5:9],
                               rtol=1e-6)
    assert errors is not None and errors["pressure"].shape == (70,)


def test_multifidelity_statistics_are_the_direct_surrogates(toy_multifidelity):
    path, _, _ = toy_multifidelity
    mf = load_surrogate(path, fidelity="multi")
    direct = load_surrogate(path, fidelity="direct")
    np.testing.assert_array_equal(mf.mean["flow"], direct.mean["flow"])
    np.testing.assert_array_equal(mf.sobol("cs", vessel="MPA")[1],
                                  direct.sobol("cs", vessel="MPA")[1])
    assert mf.metadata["low_fidelity"]["model"] == "linear"
    assert mf.metadata["direct"]["n_train"] == 20


def test_fidelity_choices(tmp_path, toy_multifidelity):
    path, _, _ = toy_multifidelity
    with pytest.raises(ValueError, match="fidelity"):
        load_surrogate(path, fidelity="best")
    plain = tmp_path / "plain"
    load_surrogate(path, fidelity="direct").save(plain)
    assert not (plain / LOW_FIDELITY_DIR).exists()
    assert isinstance(load_surrogate(plain), Surrogate)
    with pytest.raises(FileNotFoundError, match="multi-fidelity"):
        load_surrogate(plain, fidelity="multi")
