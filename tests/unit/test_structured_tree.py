"""Structured-tree admittance (numerics §4, §11.2): viscosity, Womersley factor, segments, trees."""

import csv
import math
import os
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import scipy.special as sp

from model import cli, preset, validate
from model.params import ParameterError
from model.structured_tree import (
    _phi_exact_array,
    grand_admittance,
    impulse_response,
    node_admittances,
    segment_admittance,
    tree_frequencies,
    tree_nodes,
    viscosity,
    womersley_factor,
)
from model.units import SCALES

DATA = Path(__file__).resolve().parent.parent / "data"
REF = preset("reference")
COR = preset("corrected")
NOMINAL = validate({})


def _summary() -> dict[str, dict[str, str]]:
    with (DATA / "summary.csv").open() as fh:
        return {row["case"]: row for row in csv.DictReader(fh)}


def _case_params(row: dict[str, str]):
    return validate(dict(K_ST=float(row["K_ST"]), alpha=float(row["alpha_b"]),
                         beta=float(row["beta_b"]), lrr_A=float(row["lrrA"]),
                         lrr_V=float(row["lrrV"]), r_min=float(row["rmin"])),
                    allow_outside_prior=True, min_root_radius=None)


def _exact_phi(w):
    # sqrt(1 - 2 J1/(z J0)) = sqrt(-J2(z)/J0(z)) (J0 + J2 = 2 J1/z), free of the
    # cancellation of the first form at small w.
    z = np.asarray(w) * np.exp(0.75j * np.pi)
    return np.sqrt(-sp.jv(2, z) / sp.jv(0, z))


# ------------------------------------------------------------------------------------------
# Viscosity (numerics §4.3)
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("radius, expected", [
    (0.5, 0.0320119), (0.01, 0.0285980), (0.005, 0.0253026), (0.002, 0.0209727),
    (0.001, 0.0210774), (0.0005, 0.0353209)])
@pytest.mark.parametrize("constants", ["float32", "float64"])
def test_viscosity_sample_values_reference_law(radius, expected, constants):
    mu = viscosity(radius, exp_coeff=0.17, constants=constants)
    assert abs(mu - expected) < 6e-8


def test_viscosity_by_hand_and_settings():
    # Pries' law written out for D = 20 um with double constants and Pries' 0.085.
    d = 20.0
    eta = 6 * math.exp(-0.085 * d) + 3.2 - 2.44 * math.exp(-0.06 * d**0.645)
    chi = (d / (d - 1.1)) ** 2
    assert viscosity(0.001) == pytest.approx(0.032 * (1 + (eta - 1) * chi) * chi / 3.2,
                                             rel=1e-15)
    r = np.array([0.3, 0.01, 0.002])
    # float32 constants shift the law by ~1e-8 relative, not more.
    d32 = viscosity(r, exp_coeff=0.17, constants="float32")
    d64 = viscosity(r, exp_coeff=0.17, constants="float64")
    assert np.all(d32 != d64) and np.max(np.abs(d32 / d64 - 1)) < 1e-7
    # Large vessels tend to mu0.
    assert viscosity(10.0) == pytest.approx(0.032, rel=3e-5)
    with pytest.raises(ValueError, match="1.1 um"):
        viscosity(0.5e-4)


@pytest.mark.parametrize("constants, coeff", [("float64", 0.085), ("float32", 0.17)])
def test_viscosity_is_the_array_law_bit_for_bit_in_any_shape(constants, coeff):
    # viscosity() runs the law radius by radius in one compiled pass; the law in the same
    # order, with the C library's exp and pow (which the compiled pass calls), gives the same
    # bits (every tree's viscosities feed the admittances, so a last-bit change would move
    # the solver's records). Not NumPy's array exp: on hosts with AVX-512 it is SIMD code
    # that differs from the C library's in the last bit (10 and 21 of these 2000 radii on a
    # Zen 5 host), and glibc's pow(q, 2) from q * q in one.
    import math

    from model.structured_tree import _pries_constants

    c32, c244, c006, c0645, c11 = _pries_constants(constants)
    r = 10 ** np.random.default_rng(3).uniform(-3.2, 0.5, (40, 50))

    def one(radius: float) -> float:
        d = 2.0 * radius * 1.0e4
        eta = 6.0 * math.exp(-coeff * d) + c32 - c244 * math.exp(-c006 * d**c0645)
        q = d / (d - c11)
        chi = q * q
        return 0.032 * (1.0 + (eta - 1.0) * chi) * chi / c32

    law = np.array([one(float(x)) for x in r.ravel()]).reshape(r.shape)
    got = viscosity(r, exp_coeff=coeff, constants=constants)
    assert got.shape == r.shape
    np.testing.assert_array_equal(got, law)
    assert np.ndim(viscosity(0.01)) == 0
    with pytest.raises(ValueError, match="1.1 um"):
        viscosity(np.array([0.01, np.nan]))


# ------------------------------------------------------------------------------------------
# Womersley factor (numerics §4.5, Q8)
# ------------------------------------------------------------------------------------------


def _bessel_grid():
    return np.concatenate([
        np.geomspace(1e-4, 1.0, 300), np.linspace(1.0, 60.0, 30001)[1:],
        [2.0, 3.0, 21.9999999, 22.0, 22.0000001, 24.9999999, 25.0, 25.0000001],
        np.geomspace(60.0, 300.0, 200)])


def test_bessel_factor_matches_scipy():
    w = _bessel_grid()
    expected = _exact_phi(w)
    got = womersley_factor(w, "bessel")
    rel = np.abs(got - expected) / np.abs(expected)
    assert rel.max() < 5e-14
    # The slow series/asymptotic evaluation the table is fitted to, on both sides of the
    # switch point w = 22.
    exact = np.empty(w.size, dtype=complex)
    _phi_exact_array(w, exact)
    assert (np.abs(exact - expected) / np.abs(expected)).max() < 5e-14


def test_bessel_factor_original_form_and_limits():
    # The defining form sqrt(1 - 2 J1(z)/(z J0(z))) where it does not cancel.
    w = np.linspace(0.5, 30.0, 500)
    z = w * np.exp(0.75j * np.pi)
    expected = np.sqrt(1 - 2 * sp.jv(1, z) / (z * sp.jv(0, z)))
    np.testing.assert_allclose(womersley_factor(w, "bessel"), expected, rtol=1e-12)
    small = 1e-3
    assert womersley_factor(small) == pytest.approx(
        small * np.exp(0.25j * np.pi) / math.sqrt(8), rel=1e-6)
    assert womersley_factor(0.0) == 0
    assert abs(womersley_factor(1e6) - 1) < 2e-6


def test_approx_factor_formulas():
    sqrt_i = np.exp(0.25j * np.pi)

    def phi_s(w):
        return np.sqrt(1j * w**2 / 8 + w**4 / 48)

    def phi_l(w):
        return np.sqrt(1 - (2 / (sqrt_i * w)) * (1 + 1 / (2 * w)))

    for w in (0.1, 1.0, 2.0):
        assert womersley_factor(w, "approx") == pytest.approx(phi_s(w), rel=1e-14)
    for w in (2.2, 2.5, 3.0):
        assert womersley_factor(w, "approx") == pytest.approx(
            (3 - w) * phi_s(w) + (w - 2) * phi_l(w), rel=1e-14)
    for w in (3.0001, 7.0, 400.0):
        assert womersley_factor(w, "approx") == pytest.approx(phi_l(w), rel=1e-14)
    assert womersley_factor(0.0, "approx") == 0
    with pytest.raises(ValueError, match="womersley"):
        womersley_factor(1.0, "exact")
    with pytest.raises(ValueError, match="non-negative"):
        womersley_factor(-1.0)


# ------------------------------------------------------------------------------------------
# Segments (numerics §4.4, §4.6)
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_segment_zero_frequency_limit_is_poiseuille(settings):
    r, length, k = np.array([0.2, 0.01, 0.003]), np.array([5.0, 0.26, 0.05]), 2e5
    y_dc = segment_admittance([0.0], r, length, k, settings=settings)[0]
    mu = viscosity(r, exp_coeff=settings.viscosity_exp_coeff,
                   constants=settings.viscosity_constants)
    g = np.pi * r**4 / (8 * mu * length)
    np.testing.assert_allclose(y_dc[:, 0, 0], g, rtol=1e-15)
    np.testing.assert_allclose(y_dc[:, 0, 1], -g, rtol=1e-15)
    # The oscillatory formula tends to it.
    y_small = segment_admittance([1e-9], r, length, k, settings=settings)[0]
    np.testing.assert_allclose(y_small[:, 0, 0], g, rtol=1e-7)
    np.testing.assert_allclose(y_small[:, 0, 1], -g, rtol=1e-7)


def test_segment_formula_and_symmetry():
    omega = np.array([0.7, 7.0, 300.0, 3000.0])
    r, length, k, rho = 0.05, 1.3, 3e5, 1.055
    y = segment_admittance(omega, [r], [length], k, settings=COR)[:, 0]
    mu = viscosity(r)
    area = np.pi * r**2
    c = 1.5 * area / k
    phi = _exact_phi(r * np.sqrt(omega * rho / mu))
    g = np.sqrt(c * area / rho) * phi
    kappa = omega * length / (np.sqrt(area / (c * rho)) * phi)
    expected11 = 1j * g / np.sin(kappa) * -np.cos(kappa)
    expected12 = 1j * g / np.sin(kappa)
    np.testing.assert_allclose(y[:, 0, 0], expected11, rtol=1e-12)
    np.testing.assert_allclose(y[:, 0, 1], expected12, rtol=1e-12)
    np.testing.assert_array_equal(y[:, 0, 1], y[:, 1, 0])
    np.testing.assert_array_equal(y[:, 0, 0], y[:, 1, 1])


def test_segment_bad_input():
    with pytest.raises(ParameterError, match="radius"):
        segment_admittance([1.0], [-0.1], [1.0], 2e5)
    with pytest.raises(ParameterError, match="stiffness"):
        segment_admittance([1.0], [0.1], [1.0], 0.0)


# ------------------------------------------------------------------------------------------
# Tree topology
# ------------------------------------------------------------------------------------------


def test_tree_nodes_spec_case():
    t = tree_nodes(0.829, 0.83, 0.67, 0.0085)
    assert (t.count, t.max_n, t.max_m) == (185, 25, 12)
    # Parents come before children; terminal nodes are exactly those below r_min.
    idx = np.arange(t.count)
    interior = ~t.terminal
    assert np.all(t.child_alpha[interior] > idx[interior])
    assert np.all(t.child_beta[interior] > idx[interior])
    np.testing.assert_array_equal(t.terminal, t.radius < 0.0085)
    assert t.index(0, 0) == 0
    # Pathways end at the first node below r_min.
    a = t.pathway("alpha")
    assert t.n[a].tolist() == list(range(26)) and t.radius[a[-2]] >= 0.0085 > t.radius[a[-1]]


@pytest.mark.parametrize("case", ["T0", "T1", "T2"])
def test_tree_nodes_match_reference_counts(case):
    row = _summary()[case]
    t = tree_nodes(float(row["r_root"]), float(row["alpha_b"]), float(row["beta_b"]),
                   float(row["rmin"]))
    assert t.count == int(row["count_DC_vessels"])
    assert int(t.terminal.sum()) == int(row["endbranch_DC"])
    assert (t.max_n, t.max_m) == (int(row["alphamax"]), int(row["betamax"]))


# ------------------------------------------------------------------------------------------
# Grand admittance and impulse response
# ------------------------------------------------------------------------------------------


def _poiseuille_resistance(root_radius, p, settings):
    """Independent DC resistance of the tree by plain recursion. [dyn s/cm^5]"""

    def mu(r):
        d = 2e4 * r
        c = [float(np.float32(x)) if settings.viscosity_constants == "float32" else x
             for x in (3.2, 2.44, 0.06, 0.645, 1.1)]
        eta = 6 * math.exp(-settings.viscosity_exp_coeff * d) + c[0] - c[1] * math.exp(
            -c[2] * d ** c[3])
        chi = (d / (d - c[4])) ** 2
        return 0.032 * (1 + (eta - 1) * chi) * chi / c[0]

    @cache
    def res(n, m):
        r = root_radius * p.alpha**n * p.beta**m
        seg = 8 * mu(r) / (math.pi * r**4)
        own = seg * (p.lrr_A * r) + seg * (p.lrr_V * r)
        if r < p.r_min:
            return own
        return own + 1.0 / (1.0 / res(n + 1, m) + 1.0 / res(n, m + 1))

    return res(0, 0)


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
@pytest.mark.parametrize("root_radius", [0.829, 0.293])
def test_dc_admittance_is_recursive_poiseuille(settings, root_radius):
    omega, Y = grand_admittance(root_radius, NOMINAL, settings)
    g = 1.0 / _poiseuille_resistance(root_radius, NOMINAL, settings)
    assert omega[0] == 0
    np.testing.assert_allclose(Y[0].real, g * np.array([[1, -1], [-1, 1]]), rtol=1e-12)
    assert np.all(Y[0].imag == 0)


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_grand_admittance_shape_symmetry_and_frequencies(settings):
    omega, Y = grand_admittance(0.829, NOMINAL, settings)
    assert omega.shape == (4097,) and Y.shape == (4097, 2, 2)
    np.testing.assert_array_equal(Y[:, 0, 1], Y[:, 1, 0])
    assert np.all(np.isfinite(Y))
    assert not np.allclose(Y[1:, 0, 0], Y[1:, 1, 1])  # lrr_A != lrr_V
    period = 8.5 if settings.tree_omega == "nondimensional" else 0.85
    np.testing.assert_allclose(omega, 2 * np.pi * np.arange(4097) / period, rtol=1e-15)
    # Passive network: the real part of the input admittance is positive.
    assert np.all(Y[:, 0, 0].real > 0)


def test_corrected_preset_evaluates_physical_harmonics(monkeypatch):
    # Q1: the corrected tree at harmonic k equals the tree evaluated at 2 pi k/0.85 rad/s,
    # i.e. the reference-convention tree at harmonic 10 k. Whole trees: pruning skips other
    # nodes in the two runs' blocks, which changes the tiny transfer admittances of the
    # highest harmonics relatively (see test_pruned_tree_equals_the_whole_tree_to_rounding).
    import model.structured_tree as st

    monkeypatch.setattr(st, "TREE_PRUNE_EXPONENT", np.inf)
    omega_c, y_c = grand_admittance(0.5, NOMINAL, COR)
    np.testing.assert_allclose(omega_c[1], 2 * np.pi / 0.85)
    s = COR.replace(tree_omega="nondimensional", steps_per_period=8192 * 10)
    omega_n, y_n = grand_admittance(0.5, NOMINAL, s)
    np.testing.assert_allclose(omega_n[10 * np.arange(4097)], omega_c, rtol=1e-14)
    np.testing.assert_allclose(y_n[10 * np.arange(4097)], y_c, rtol=1e-10, atol=0)


def test_stiffness_override_and_n_samples():
    _, y_default = grand_admittance(0.5, NOMINAL, REF, n_samples=512)
    _, y_kst = grand_admittance(0.5, NOMINAL, REF, n_samples=512, stiffness=NOMINAL.K_ST)
    _, y_kv = grand_admittance(0.5, NOMINAL, REF, n_samples=512, stiffness=NOMINAL.K_V)
    assert y_default.shape == (257, 2, 2)
    np.testing.assert_array_equal(y_default, y_kst)
    np.testing.assert_array_equal(y_default[0], y_kv[0])  # DC does not see the wall
    assert not np.allclose(y_default[1:], y_kv[1:])


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_tree_equals_explicit_nodal_solve(settings):
    # A root whose two children are terminal: 6 segments, 6 nodes. Eliminate the 4 inner
    # nodes of the nodal admittance matrix and compare with the series/parallel recursion.
    p = validate(dict(r_min=0.0085), allow_outside_prior=True, min_root_radius=None)
    root = 0.0086
    omega, Y = grand_admittance(root, p, settings, n_samples=64)
    radii = np.array([root, root * p.alpha, root * p.beta])
    seg_a = segment_admittance(omega, radii, p.lrr_A * radii, p.K_ST, settings=settings)
    seg_v = segment_admittance(omega, radii, p.lrr_V * radii, p.K_ST, settings=settings)
    # Nodes: 0 art root, 1 ven root, 2 root art/children junction, 3 children/ven junction,
    # 4 and 5 the capillary joints of children alpha and beta.
    edges = [(0, 2, seg_a[:, 0]), (3, 1, seg_v[:, 0]), (2, 4, seg_a[:, 1]),
             (4, 3, seg_v[:, 1]), (2, 5, seg_a[:, 2]), (5, 3, seg_v[:, 2])]
    for j in range(omega.size):
        m = np.zeros((6, 6), dtype=complex)
        for a, b, ys in edges:
            idx = [a, b]
            m[np.ix_(idx, idx)] += ys[j]
        outer, inner = [0, 1], [2, 3, 4, 5]
        schur = m[np.ix_(outer, outer)] - m[np.ix_(outer, inner)] @ np.linalg.solve(
            m[np.ix_(inner, inner)], m[np.ix_(inner, outer)])
        np.testing.assert_allclose(Y[j], schur, rtol=1e-10)


def test_spec_11_2_values():
    # The Y table of numerics §11.2 comes from a double-precision evaluation of section 4; its y table
    # from the reference code (float32 viscosity constants).
    s64 = REF.replace(viscosity_constants="float64")
    _, Y = grand_admittance(0.829, NOMINAL, s64)
    y = Y / SCALES.admittance
    table = {0: (0.2326000159, -0.2326000159, 0.2326000159),
             1: (0.2469328758 + 0.1408175820j, -0.2373180864 + 0.0429870569j,
                 0.2356204698 + 0.0840281751j),
             10: (0.4491224563 - 0.3515138910j, 0.0299800388 - 0.2578877778j,
                  1.3531146392 - 0.2516182832j)}
    for j, (y11, y12, y22) in table.items():
        assert abs(y[j, 0, 0] - y11) < 1e-9
        assert abs(y[j, 0, 1] - y12) < 1e-9
        assert abs(y[j, 1, 1] - y22) < 1e-9
    assert abs(y[100, 0, 0] - (0.4897363632 + 0.0016708573j)) < 1e-9
    assert abs(y[100, 1, 1] - (0.5788793240 + 0.0627446803j)) < 1e-9
    imp = impulse_response(0.829, NOMINAL, REF)
    rows = {0: (571.04271493, -0.0097303511, 570.87380594),
            1: (-2.7109369881, -0.0097643506, -2.5338114248),
            2: (-1.3399438246, -0.0097991517, -1.5138262409),
            100: (-0.470636506, -0.0147995326, -0.058844368),
            8191: (0.4458494611, -0.0096971579, 0.6173944403)}
    for m, (y11, y12, y22) in rows.items():
        # to the printed digits (8 to 10 decimals)
        assert imp[0, m] == pytest.approx(y11, abs=6e-9)
        assert imp[1, m] == pytest.approx(y12, abs=6e-11)
        assert imp[2, m] == imp[1, m]
        assert imp[3, m] == pytest.approx(y22, abs=6e-9)


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_impulse_response_sums_to_dc_admittance(settings):
    y = impulse_response(0.829, NOMINAL, settings)
    _, Y = grand_admittance(0.829, NOMINAL, settings)
    k = 8.5 / 8192
    assert y.shape == (4, 8192)
    np.testing.assert_allclose(k * y.sum(axis=1), Y[0].ravel().real / SCALES.admittance,
                               rtol=1e-12)


@pytest.mark.reference
@pytest.mark.parametrize("case", ["T0", "T1"])
def test_reference_trees_every_harmonic(case):
    row = _summary()[case]
    p = _case_params(row)
    r_root = float(row["r_root"])
    freq = np.loadtxt(DATA / f"{case}_freq.csv.gz", delimiter=",", skiprows=1)
    omega, Y = grand_admittance(r_root, p, REF)
    np.testing.assert_allclose(omega, freq[:, 1], rtol=1e-14, atol=1e-14)
    ref = (freq[:, 2::2] + 1j * freq[:, 3::2]).reshape(-1, 2, 2)
    got = Y / SCALES.admittance
    rel = np.abs(got - ref) / np.abs(ref)
    assert rel.max() < 1e-10  # the port agrees to ~4e-12; the task asks 1e-6
    time = np.loadtxt(DATA / f"{case}_time.csv.gz", delimiter=",", skiprows=1)
    y = impulse_response(r_root, p, REF)
    scale = np.abs(time[:, 2:]).max(axis=0)
    err = np.abs(y.T - time[:, 2:]).max(axis=0) / scale
    assert err.max() < 1e-10


@pytest.mark.parametrize("case", ["T0", "T1", "T2"])
def test_reference_dc_values_from_summary(case):
    row = _summary()[case]
    p = _case_params(row)
    _, Y = grand_admittance(float(row["r_root"]), p, REF, n_samples=16)
    got = Y[0].real.ravel() / SCALES.admittance
    expected = [float(row[f"Y{c}_0_re"]) for c in ("11", "12", "21", "22")]
    np.testing.assert_allclose(got, expected, rtol=1e-10)


# ------------------------------------------------------------------------------------------
# Node admittances (for the distal march)
# ------------------------------------------------------------------------------------------


def test_node_admittances_consistent_with_grand():
    na = node_admittances(0.514, NOMINAL, REF, n_samples=512)
    _, Y = grand_admittance(0.514, NOMINAL, REF, n_samples=512)
    np.testing.assert_array_equal(na.node[0], Y)
    np.testing.assert_allclose(na.omega, tree_frequencies(REF, 512))
    radius = na.nodes.radius
    seg = segment_admittance(na.omega, radius, NOMINAL.lrr_A * radius, NOMINAL.K_ST,
                             settings=REF)
    np.testing.assert_allclose(np.moveaxis(na.arterial, 0, 1), seg, rtol=1e-13)


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_pathway_storage_equals_full_storage(settings):
    # Keeping only the alpha and beta pathways must not change a single value stored.
    full = node_admittances(0.514, NOMINAL, settings, n_samples=512)
    part = node_admittances(0.514, NOMINAL, settings, n_samples=512, store="pathways")
    want = np.union1d(full.nodes.pathway("alpha"), full.nodes.pathway("beta"))
    np.testing.assert_array_equal(part.stored, want)
    assert part.stored.size < full.nodes.count / 2
    for name in ("node", "arterial", "venous"):
        np.testing.assert_array_equal(getattr(part, name), getattr(full, name)[want])
    np.testing.assert_array_equal(part.position(want[::-1]), np.arange(want.size)[::-1])
    with pytest.raises(KeyError, match="not stored"):
        part.position([int(np.setdiff1d(np.arange(full.nodes.count), want)[0])])
    with pytest.raises(ValueError, match="store"):
        node_admittances(0.514, NOMINAL, settings, n_samples=512, store="root")


def _root_and_work(root_radius, params, settings, prune):
    import model.structured_tree as st

    old = st.TREE_PRUNE_EXPONENT
    st.TREE_PRUNE_EXPONENT = prune
    try:
        omega = tree_frequencies(settings)
        _, _, out, _, evaluated = st._evaluate(root_radius, params, settings, omega, None,
                                               "root", st.DEFAULT_BLOOD)
    finally:
        st.TREE_PRUNE_EXPONENT = old
    return out[0], evaluated


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_impulse_response_and_pathways_equal_the_separate_evaluations(settings):
    # One evaluation gives the impulse responses and the distal march's pathway admittances:
    # both bit for bit what the separate functions give (the records' harmonics are
    # evaluated whole either way).
    from model.structured_tree import impulse_response_and_pathways
    from model.units import SAMPLES_PER_PERIOD

    p = validate(dict(alpha=0.9, lrr_A=45.0, lrr_V=40.0, r_min=0.002))
    y, paths = impulse_response_and_pathways(0.514, p, settings)
    np.testing.assert_array_equal(y, impulse_response(0.514, p, settings))
    alone = node_admittances(0.514, p, settings, n_samples=SAMPLES_PER_PERIOD,
                             store="pathways")
    np.testing.assert_array_equal(paths.stored, alone.stored)
    np.testing.assert_array_equal(paths.omega, alone.omega)
    for name in ("node", "arterial", "venous"):
        np.testing.assert_array_equal(getattr(paths, name), getattr(alone, name))


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_a_reused_workspace_changes_no_result(settings):
    # One scratch for many trees (the solver's eight, the linear model's per thread): each
    # tree's admittances are bit for bit those of a fresh evaluation, whatever an earlier,
    # larger tree left in it, with pruning (which reads zeros for skipped nodes) and
    # without; and it grows to the largest tree only.
    import model.structured_tree as st
    from model.structured_tree import tree_work_size
    from model.workspace import Workspace

    work = Workspace()
    big = validate(dict(alpha=0.9, beta=0.7, r_min=0.002))
    small = validate(dict(alpha=0.8, beta=0.6, r_min=0.01))
    # a tree whose root admittance skips 3/4 of its work in the corrected preset
    pruned = validate(dict(alpha=0.9, beta=0.67, lrr_A=44.0, lrr_V=47.0, r_min=0.0012))
    omega = tree_frequencies(settings)
    nodes, _, _, _, evaluated = st._evaluate(0.514, pruned, settings, omega, None, "root",
                                             st.DEFAULT_BLOOD)
    assert evaluated < (0.3 if settings is COR else 0.95) * nodes.count * (omega.size - 1)
    grand_admittance(0.829, big, settings, workspace=work)
    held = work.nbytes
    assert held == 8 * tree_work_size(tree_nodes(0.829, 0.9, 0.7, 0.002), omega, prune=True)
    for r0, p in ((0.514, small), (0.514, pruned), (0.293, big), (0.757, small)):
        for n in (None, 130):
            work.array("tree", (held // 8,))[:] = np.nan  # nothing left may reach a result
            np.testing.assert_array_equal(
                grand_admittance(r0, p, settings, n_samples=n, workspace=work)[1],
                grand_admittance(r0, p, settings, n_samples=n)[1])
            with_work = node_admittances(r0, p, settings, n_samples=n or 512,
                                         store="pathways", workspace=work)
            alone = node_admittances(r0, p, settings, n_samples=n or 512, store="pathways")
            for name in ("node", "arterial", "venous"):
                np.testing.assert_array_equal(getattr(with_work, name), getattr(alone, name))
        np.testing.assert_array_equal(impulse_response(r0, p, settings, workspace=work),
                                      impulse_response(r0, p, settings))
    assert work.nbytes == held


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_pathways_and_grand_admittance_in_one_pass_equal_the_separate_ones(settings):
    # The reference preset marches its trees at K_V and solves the network with them at
    # K_ST: one pass shares the tree's set-up and Womersley factors, and gives the pathways
    # bit for bit, and the grand admittance bit for bit unpruned and to rounding pruned
    # (here 3/4 of the corrected preset's work is pruned at the default harmonics)
    import model.structured_tree as st
    from model.structured_tree import pathways_and_grand_admittance
    from model.workspace import Workspace

    p = validate(dict(alpha=0.9, beta=0.67, lrr_A=44.0, lrr_V=47.0, r_min=0.0012))
    work = Workspace()
    for n in (130, None):
        paths, Y = pathways_and_grand_admittance(0.514, p, settings, stiffness=p.K_V,
                                                 n_samples=n, workspace=work)
        alone = node_admittances(0.514, p, settings, stiffness=p.K_V, n_samples=n,
                                 store="pathways")
        np.testing.assert_array_equal(paths.stored, alone.stored)
        for name in ("node", "arterial", "venous"):
            np.testing.assert_array_equal(getattr(paths, name), getattr(alone, name))
        omega = tree_frequencies(settings, n)
        _, _, whole, _, _ = st._evaluate(0.514, p, settings, omega, None, "root",
                                         st.DEFAULT_BLOOD, prune=False)
        np.testing.assert_array_equal(Y, st._as_matrix(whole[0]))
        pruned = grand_admittance(0.514, p, settings, n_samples=n)[1]
        np.testing.assert_allclose(Y, pruned, rtol=0, atol=1e-14 * np.abs(pruned).max())
        assert not np.allclose(Y, paths.node[0], rtol=1e-3)  # K_ST's, not the march's K_V


def _kernel_pass(settings, nodes, p, omega, prune, work):
    # every node's admittances and segments at K_ST and K_V in one kernel pass
    import model.structured_tree as st

    mu = st.settings_viscosity(nodes.radius, settings)
    stiffness = np.array([p.K_ST, p.K_V])
    slot = np.tile(np.arange(nodes.count), (2, 1))
    out_node = np.empty((2, nodes.count, omega.size, 3), dtype=complex)
    out_seg = np.empty((2, nodes.count, omega.size, 4), dtype=complex)
    tab_re, tab_im = st._phi_tables(settings.womersley)
    evaluated = st._tree_kernel(
        omega, nodes.radius, p.lrr_A * nodes.radius, p.lrr_V * nodes.radius, mu, stiffness,
        nodes.child_alpha, nodes.child_beta, nodes.generation_start, st.DEFAULT_BLOOD.rho,
        st._method_code(settings.womersley), tab_re, tab_im, st.TREE_BLOCK, prune, slot,
        out_node, out_seg, work)
    return out_node, out_seg, evaluated


@pytest.mark.parametrize("method", ["approx", "bessel"])
def test_a_generations_womersley_factors_region_by_region_are_each_nodes_own(method):
    # The kernel evaluates a generation's factors region by region (gathered from all its
    # nodes, so each region is one long loop): node by node, each is the factor of its w,
    # bit for bit, nodes not needed (pruned) are left as they were, and the scratch's
    # earlier contents reach nothing. w spans every region here (0.01 to 150).
    import model.structured_tree as st

    rng = np.random.default_rng(7)
    n, nodes = 64, 60
    sq = np.sqrt(2 * np.pi * np.arange(1, n + 1) / 0.85)
    wfac = rng.permutation(np.geomspace(0.004, 3.2, nodes))
    need = rng.random(nodes) < 0.8
    tab_re, tab_im = st._phi_tables(method)
    regions = 3 if method == "approx" else tab_re.shape[0]
    lo, hi = 3, nodes  # a generation that starts past node 0
    width = hi - lo
    bounds = np.full((width, regions + 3), -7, dtype=np.int64)
    starts = np.full((2, regions + 1), -7, dtype=np.int64)
    flat = [np.full(width * n, np.nan) for _ in range(3)]
    out_re, out_im = np.full((width, n), -1.0), np.full((width, n), -2.0)
    st._phi_generation(wfac, sq, n, lo, hi, need, st._method_code(method), tab_re, tab_im,
                       bounds, starts, *flat, out_re, out_im)
    seen = set()
    for i in range(lo, hi):
        got = out_re[i - lo] + 1j * out_im[i - lo]
        if need[i]:
            w = wfac[i] * sq
            np.testing.assert_array_equal(got, womersley_factor(w, method))
            seen.update(int(st._phi_region(x, st._method_code(method), regions - 1))
                        for x in w)
        else:
            assert np.all(got == -1.0 - 2.0j)
    assert seen == set(range(regions))


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_two_generations_of_rows_give_the_results_of_a_row_per_node(settings):
    # Unpruned, the kernel keeps two generations' node buffers and reuses them in turn; a
    # pruning pass keeps a row per node. With a pruning exponent that skips nothing, both
    # evaluate the same nodes with the same arithmetic: every node's and segment's
    # admittance bit for bit, in blocks of harmonics (the solver's) or one (the linear
    # model's), at two stiffnesses, whatever the scratch held before.
    from model.structured_tree import tree_work_size

    p = validate(dict(alpha=0.9, beta=0.7, r_min=0.002))
    nodes = tree_nodes(0.829, p.alpha, p.beta, p.r_min)
    assert np.all(np.diff(nodes.n + nodes.m) >= 0)  # by generation
    gen = nodes.generation_start
    assert gen[0] == 0 and gen[-1] == nodes.count and gen.size == (nodes.n + nodes.m)[-1] + 2
    for n in (None, 128):
        omega = tree_frequencies(settings, n)
        results = []
        for prune in (np.inf, 1e300):
            size = tree_work_size(nodes, omega, stiffnesses=2, prune=prune < np.inf)
            work = np.full(size, np.nan)
            results.append(_kernel_pass(settings, nodes, p, omega, prune, work))
        (node, seg, done), (node_p, seg_p, done_p) = results
        assert done == done_p == nodes.count * (omega.size - 1)
        np.testing.assert_array_equal(node, node_p)
        np.testing.assert_array_equal(seg, seg_p)
        assert np.all(np.isfinite(node)) and not np.allclose(node[0], node[1], rtol=1e-3)


def test_an_unpruned_pass_over_the_largest_tree_fits_in_a_cache():
    # The prior's largest tree (891 nodes) at the linear model's 64 harmonics and two
    # stiffnesses: two generations of rows take well under 1 MB (a core's L2 cache here is
    # 2 MB), where a row per node takes 5.5 MB
    from model.params import bounds
    from model.structured_tree import tree_work_size

    b = bounds()
    nodes = tree_nodes(0.829, b["alpha"][1], b["beta"][1], b["r_min"][0])
    omega = tree_frequencies(COR, 128)
    ring = 8 * tree_work_size(nodes, omega, stiffnesses=2)
    per_node = 8 * tree_work_size(nodes, omega, stiffnesses=2, prune=True)
    assert nodes.count == 891
    assert ring < 0.4e6 and per_node > 5e6


def test_damping_of_a_segment_grows_with_frequency():
    # The pruning takes a block's attenuation exponents at its lowest harmonic as a bound
    # over the block: |Im kappa| = omega l |Im(1/phi(w))| / c0 with w ~ sqrt(omega), so
    # w^2 |Im(1/phi(w))| must grow with w (exactly for the Bessel factor; the blended
    # approximation dips, by 0.6 %, less than PRUNE_MARGIN allows).
    from model.structured_tree import PRUNE_MARGIN

    w = np.geomspace(1e-4, 1e5, 100001)
    for method in ("bessel", "approx"):
        g = w**2 * np.abs((1.0 / womersley_factor(w, method)).imag)
        after = np.minimum.accumulate(g[::-1])[::-1]  # least value at or above each w
        dip = np.min(after / g)
        if method == "bessel":
            assert np.all(np.diff(g) > 0)
        else:
            assert 0.99 < dip < 1.0
        assert dip > PRUNE_MARGIN


def test_pruned_tree_equals_the_whole_tree_to_rounding():
    # Skipping the nodes whose reflections reach the root damped by more than
    # exp(-TREE_PRUNE_EXPONENT) leaves the root's admittance within rounding of the whole
    # tree's, at points where a good part of the work is skipped; a much smaller exponent
    # skips more and shows the error it would make.
    from model.params import bounds
    from model.structured_tree import TREE_PRUNE_EXPONENT

    rng = np.random.default_rng(3)
    points = [validate({k: rng.uniform(*v) for k, v in bounds().items()}) for _ in range(4)]
    worst, worst_coarse, saved = 0.0, 0.0, []
    for p in points:
        for r0 in (0.829, 0.1):
            full, work_full = _root_and_work(r0, p, COR, np.inf)
            pruned, work = _root_and_work(r0, p, COR, TREE_PRUNE_EXPONENT)
            coarse, work_coarse = _root_and_work(r0, p, COR, 12.0)
            scale = np.abs(full[:, 0]).max()
            worst = max(worst, np.abs(pruned - full).max() / scale)
            worst_coarse = max(worst_coarse, np.abs(coarse - full).max() / scale)
            saved.append(1.0 - work / work_full)
            assert work_coarse < work <= work_full
    assert worst < 3e-15
    assert worst_coarse > 1e-10
    assert max(saved) > 0.3 and np.mean(saved) > 0.15


def test_pruning_leaves_the_nominal_reference_tree_whole():
    # The reference evaluates its trees at the nondimensional harmonics: too little damping
    # to skip anything, so its trees are bit for bit the unpruned ones.
    from model.structured_tree import TREE_PRUNE_EXPONENT

    full, work_full = _root_and_work(0.829, NOMINAL, REF, np.inf)
    pruned, work = _root_and_work(0.829, NOMINAL, REF, TREE_PRUNE_EXPONENT)
    assert work == work_full
    np.testing.assert_array_equal(pruned, full)


# ------------------------------------------------------------------------------------------
# Validation and the command line
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("change, name", [
    (dict(alpha=1.2), "alpha"), (dict(beta=0.0), "beta"), (dict(r_min=-1.0), "r_min"),
    (dict(lrr_A=-2.0), "lrr_A"), (dict(lrr_V=float("nan")), "lrr_V")])
def test_bad_parameters_are_refused(change, name):
    bad = NOMINAL.replace(**change)  # bypasses validate()
    with pytest.raises(ParameterError, match=name):
        grand_admittance(0.5, bad, REF)


def test_bad_root_radius_stiffness_and_huge_trees():
    with pytest.raises(ParameterError, match="r_min"):
        grand_admittance(0.005, NOMINAL, REF)
    with pytest.raises(ParameterError, match="root radius"):
        grand_admittance(-1.0, NOMINAL, REF)
    with pytest.raises(ParameterError, match="stiffness"):
        grand_admittance(0.5, NOMINAL, REF, stiffness=-3.0)
    with pytest.raises(ParameterError, match="alpha = 0.999"):
        grand_admittance(0.5, NOMINAL.replace(alpha=0.999, beta=0.999), REF)
    with pytest.raises(ParameterError, match="r_min"):
        grand_admittance(0.5, NOMINAL.replace(r_min=5e-5), REF)


def test_cli_tree_writes_columns_and_rows(tmp_path, capsys):
    out = tmp_path / "tree.csv"
    rc = cli.main(["tree", "--root-radius", "0.757", "--preset", "reference",
                   "--output", str(out)])
    assert rc == 0
    with out.open() as fh:
        header = fh.readline().strip().split(",")
    assert header == ["k", "omega_rad_s", "Y11_re", "Y11_im", "Y12_re", "Y12_im", "Y21_re",
                      "Y21_im", "Y22_re", "Y22_im"]
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (4097, 10)
    np.testing.assert_array_equal(data[:, 0], np.arange(4097))
    ref = np.loadtxt(DATA / "T0_freq.csv.gz", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 1], ref[:, 1], rtol=1e-14)
    np.testing.assert_allclose(data[:, 2:] / SCALES.admittance, ref[:, 2:], rtol=1e-8,
                               atol=1e-12)
    rc = cli.main(["tree", "--root-radius", "0.757", "alpha=2", "--output", str(out)])
    assert rc == 2 and "alpha" in capsys.readouterr().err


def test_kernels_without_jit_agree(tmp_path):
    # JIT parity (STYLE 6.3): the same kernels run as plain Python.
    code = """if True:
        import sys
        import numpy as np
        from model import preset, validate
        from model.structured_tree import grand_admittance, womersley_factor
        p = validate(dict(r_min=0.0085), allow_outside_prior=True, min_root_radius=None)
        parts = [grand_admittance(0.02, p, preset(n), n_samples=64)[1].ravel()
                 for n in ("reference", "corrected")]
        w = np.linspace(0.0, 40.0, 81)
        parts += [womersley_factor(w, "bessel"), womersley_factor(w, "approx")]
        np.save(sys.argv[1], np.concatenate(parts))
    """
    results = []
    for flag in ("1", "0"):
        path = tmp_path / f"jit{flag}.npy"
        env = {**os.environ, "NUMBA_DISABLE_JIT": flag}
        subprocess.run([sys.executable, "-W", "error", "-c", code, str(path)], env=env,
                       check=True)
        results.append(np.load(path))
    np.testing.assert_allclose(results[0], results[1], rtol=1e-13, atol=0)


def _nodes_by_enumeration(r0, alpha, beta, r_min):
    # The definition, node by node: (n, m) is interior iff r0 alpha^n beta^m >= r_min; the
    # tree is the interior nodes and their children, ordered by generation n + m, then n.
    interior = {(n, m) for m in range(200) for n in range(200)
                if r0 * alpha**n * beta**m >= r_min}
    nodes = interior | {(n + 1, m) for n, m in interior} | {(n, m + 1) for n, m in interior}
    order = sorted(nodes, key=lambda nm: (nm[0] + nm[1], nm[0]))
    index = {nm: i for i, nm in enumerate(order)}
    ca = [index[(n + 1, m)] if (n, m) in interior else -1 for n, m in order]
    cb = [index[(n, m + 1)] if (n, m) in interior else -1 for n, m in order]
    return order, ca, cb


def test_tree_nodes_equal_the_enumeration_of_the_definition():
    from model.structured_tree import tree_nodes

    rng = np.random.default_rng(5)
    cases = [(0.829, 0.83, 0.67, 0.0085)]
    for _ in range(40):
        cases.append((10 ** rng.uniform(-1.3, -0.3), rng.uniform(0.75, 0.92),
                      rng.uniform(0.5, 0.75), 10 ** rng.uniform(-2.7, -2.0)))
    for _ in range(20):  # r_min exactly at a node's radius: that node is interior
        r0, a, b = 10 ** rng.uniform(-1.0, -0.3), rng.uniform(0.75, 0.92), rng.uniform(0.5, 0.75)
        n, m = int(rng.integers(1, 10)), int(rng.integers(0, 4))
        cases.append((r0, a, b, r0 * a**n * b**m))
    for case in cases:
        t = tree_nodes(*case)
        order, ca, cb = _nodes_by_enumeration(*case)
        assert list(zip(t.n.tolist(), t.m.tolist(), strict=True)) == order, case
        assert t.child_alpha.tolist() == ca and t.child_beta.tolist() == cb, case
        np.testing.assert_allclose(t.radius, case[0] * case[1] ** t.n * case[2] ** t.m,
                                   rtol=1e-14)
