"""Distal pathways (numerics §6, §11.3): reproduction of the stored micro files and invariants."""

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from model import preset, validate
from model.distal import (
    PROFILE_POINTS,
    PROFILE_QUANTITIES,
    area_law,
    march_pathways,
    march_profiles,
    micro_stiffness,
    normalised_profile,
)
from model.structured_tree import viscosity
from model.units import DYN_PER_MMHG

MICRO = Path(__file__).resolve().parent.parent / "data" / "micro"
REF = preset("reference")
COR = preset("corrected")
ROOT = 0.514  # pair 2, LIA D2 / LIV D2
# numerics §11.3: the fitted stiffness 1.0442e6 is K_V here (Q19); K_V's prior contains it.
PARAMS = validate(dict(alpha=0.84272, beta=0.65167, lrr_A=41.62, lrr_V=24.255, r_min=0.0026,
                       K_V=1.0442e6), allow_outside_prior=True, min_root_radius=None)


@cache
def _stored(name: str, j: int) -> np.ndarray:
    return np.loadtxt(MICRO / f"{name}_{j}.2d")


@cache
def _result(settings=REF):
    root = _stored("alpha", 0)
    return march_pathways(root[:, 0], root[:, 1], ROOT, PARAMS, settings)


@pytest.mark.reference
@pytest.mark.parametrize("name, nodes", [("alpha", 32), ("beta", 14)])
def test_stored_micro_files_reproduced(name, nodes):
    pw = _result().pathway(name)
    assert pw.n_nodes == nodes
    worst = np.zeros(4)
    for j in range(nodes):
        ref = _stored(name, j)
        got = np.stack([pw.p_art_mmhg[j], pw.p_ven_mmhg[j], pw.q_art[j], pw.q_ven[j]], axis=1)
        assert got.shape == ref.shape == (512, 4)
        worst = np.maximum(worst, np.abs(got - ref).max(axis=0))
    # P_A, P_V [mmHg], Q_A, Q_V [mL/s]; the port agrees to < 6e-7 (numerics §11.3: 4e-7).
    assert worst.max() < 1e-5, worst


def test_micro_fit_prefers_double_precision_viscosity_constants():
    # The micro program's source is missing (Q15). Its mean root flow matches the double-
    # precision viscosity law to 2e-9 relative, the float32 constants of the macro tree
    # code only to 3e-8: the micro code used double constants.
    root = _stored("alpha", 0)
    s64 = REF.replace(viscosity_constants="float64")
    q32 = _result().alpha.q_art[0].mean()
    q64 = march_pathways(root[:, 0], root[:, 1], ROOT, PARAMS, s64).alpha.q_art[0].mean()
    stored = root[:, 2].mean()
    assert abs(q64 / stored - 1) < 1e-8 < abs(q32 / stored - 1) < 1e-7


def test_sanity_values_spec_11_3():
    res = _result()
    a = res.alpha
    assert a.mean_p_art_mmhg[0] == pytest.approx(31.1073, abs=1e-4)
    assert a.mean_p_ven_mmhg[0] == pytest.approx(5.88534, abs=1e-5)
    assert a.mean_q_art[0] == pytest.approx(8.44213, abs=1e-5)
    assert a.mean_p_art_mmhg[31] == pytest.approx(15.7503, abs=1e-4)
    assert a.mean_p_ven_mmhg[31] == pytest.approx(14.835, abs=1e-3)
    assert a.mean_q_art[31] == pytest.approx(5.50878e-6, rel=1e-5)
    assert a.radius[-1] == pytest.approx(0.0025536, abs=1e-7)
    assert res.beta.radius[-1] == pytest.approx(0.0019648, abs=1e-7)
    assert res.stiffness == 1.0442e6 and res.area_law == "legacy"
    np.testing.assert_allclose(res.omega_rad_s, 2 * np.pi * np.arange(257) / 8.5)


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_pathway_invariants(settings):
    res = _result(settings)
    a, b = res.alpha, res.beta
    # Root node identical on both pathways; node 1's arterial inlet pressure is shared.
    for field in ("p_art_mmhg", "p_ven_mmhg", "q_art", "q_ven"):
        np.testing.assert_array_equal(getattr(a, field)[0], getattr(b, field)[0])
    np.testing.assert_allclose(a.p_art_mmhg[1], b.p_art_mmhg[1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.p_ven_mmhg[1], b.p_ven_mmhg[1], rtol=1e-12, atol=1e-12)
    # Mean flow in = mean flow out at every node (the DC tree is a resistor network).
    for pw in (a, b):
        np.testing.assert_allclose(pw.q_art.mean(axis=1), -pw.q_ven.mean(axis=1), rtol=1e-10)
        np.testing.assert_allclose(pw.mean_q_art, pw.mean_q_ven, rtol=1e-10)
        # Mean arterial pressure falls and mean venous pressure rises towards the capillaries.
        assert np.all(np.diff(pw.mean_p_art_mmhg) <= 1e-12)
        assert np.all(np.diff(pw.mean_p_ven_mmhg) >= -1e-12)
        assert np.all(pw.mean_p_art_mmhg >= pw.mean_p_ven_mmhg)
        assert np.all(pw.mean_q_art > 0)
        assert np.all(np.diff(pw.mean_q_art) < 0)
        assert np.all(pw.cs_art_pct > 0) and np.all(pw.wss_art > 0) and np.all(pw.wss_ven > 0)
    # The mean root flow splits over the two children (alpha node 1 + beta node 1).
    assert a.mean_q_art[1] + b.mean_q_art[1] == pytest.approx(a.mean_q_art[0], rel=1e-10)


def test_corrected_settings_switches():
    res = _result(COR)
    assert micro_stiffness(PARAMS, COR) == PARAMS.K_ST == res.stiffness
    assert micro_stiffness(PARAMS, REF) == PARAMS.K_V
    assert area_law(COR) == res.area_law == "linear" and area_law(REF) == "legacy"
    np.testing.assert_allclose(res.omega_rad_s, 2 * np.pi * np.arange(257) / 0.85)
    # Frequencies and stiffness leave the DC tree alone: the same mean root flow, other
    # waveforms.
    other = _result(COR.replace(tree_omega="nondimensional", micro_tree_K="K_V"))
    assert res.alpha.mean_q_art[0] == pytest.approx(other.alpha.mean_q_art[0], rel=1e-12)
    assert not np.allclose(res.alpha.q_art[0], other.alpha.q_art[0], rtol=1e-3)


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_cyclic_stretch_and_wss_by_hand(settings):
    res = _result(settings)
    pw = res.beta
    j = 3
    r0 = pw.radius[j]
    k43 = 4.0 / 3.0 * res.stiffness
    for p, q, cs, wss in ((pw.p_art_mmhg[j], pw.q_art[j], pw.cs_art_pct[j], pw.wss_art[j]),
                          (pw.p_ven_mmhg[j], -pw.q_ven[j], pw.cs_ven_pct[j], pw.wss_ven[j])):
        a0 = np.pi * r0**2
        ratio = p * DYN_PER_MMHG / k43
        area = a0 / (1 - ratio) ** 2 if res.area_law == "legacy" else a0 * (1 + ratio) ** 2
        r = np.sqrt(area / np.pi)
        assert cs == pytest.approx(100 * (r.max() - r.min()) / r.min(), rel=1e-10)
        mu = viscosity(r0, exp_coeff=settings.viscosity_exp_coeff,
                       constants=settings.viscosity_constants)
        q_bar = np.sum((q[1:] + q[:-1]) / 2) / 511
        assert wss == pytest.approx(4 * mu * q_bar / (np.pi * r.mean() ** 3), rel=1e-10)


def test_profiles():
    pw = _result().alpha
    prof = pw.profile("pressure")
    assert prof.shape == (2 * PROFILE_POINTS,)
    assert prof[0] == pw.mean_p_art_mmhg[0]  # arterial root first
    assert prof[-1] == pw.mean_p_ven_mmhg[0]  # venous root last
    assert prof[PROFILE_POINTS - 1] == pw.mean_p_art_mmhg[-1]  # capillary ends meet
    assert prof[PROFILE_POINTS] == pw.mean_p_ven_mmhg[-1]
    assert np.all(np.diff(prof[:PROFILE_POINTS]) <= 1e-12)
    for q in ("flow", "cs", "wss"):
        assert pw.profile(q).shape == (100,)
    with pytest.raises(ValueError, match="quantity"):
        pw.profile("area")
    np.testing.assert_allclose(normalised_profile([0.0, 1.0, 4.0], 5), [0, 0.5, 1, 2.5, 4])


def test_bad_input():
    p = np.full(512, 10.0)
    with pytest.raises(ValueError, match="differ in length"):
        march_pathways(p, p[:256], ROOT, PARAMS, REF)
    with pytest.raises(ValueError, match="even"):
        march_pathways(p[:511], p[:511], ROOT, PARAMS, REF)
    with pytest.raises(ValueError, match="non-finite"):
        march_pathways(np.full(512, np.nan), p, ROOT, PARAMS, REF)
    from model.params import ParameterError
    with pytest.raises(ParameterError, match="r_min"):
        march_pathways(p, p, 0.002, PARAMS, REF)


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_march_profiles_are_the_pathway_profiles_bit_for_bit(settings):
    # Several trees marched together (tree by tree through one scratch, reused whatever
    # an earlier call left in it, and a pass for all their profiles) give each tree's
    # Pathway.profile exactly; no trees, no profiles.
    from model.structured_tree import node_admittances
    from model.workspace import Workspace

    rng = np.random.default_rng(4)
    n = 130
    t = np.arange(n) / n
    p = np.stack([18 + 6 * np.sin(2 * np.pi * (t + rng.random())) + rng.normal(0, 0.3, n)
                  for _ in range(6)], axis=1)
    p[:, 3:] -= 10.0  # the "veins"
    pairs = [(0, 3, 0.514), (1, 4, 0.29), (2, 5, 0.757)]
    k = micro_stiffness(PARAMS, settings)
    given = node_admittances(0.29, PARAMS, settings, stiffness=k, n_samples=n,
                             store="pathways")
    work = Workspace()
    work.array("march_spectra", (10 ** 5,), complex).fill(np.nan)
    work.array("march_series", (10 ** 5,)).fill(np.nan)
    got = march_profiles(p, pairs, PARAMS, settings, trees=[None, given, None],
                         workspace=work)
    assert got.shape == (3, 2, 2, 4, PROFILE_POINTS)
    assert march_profiles(p, [], PARAMS, settings).shape == (0, 2, 2, 4, PROFILE_POINTS)
    for i, (a, v, root) in enumerate(pairs):
        res = march_pathways(p[:, a], p[:, v], root, PARAMS, settings)
        for w, name in enumerate(("alpha", "beta")):
            for q, quantity in enumerate(PROFILE_QUANTITIES):
                prof = res.pathway(name).profile(quantity)
                np.testing.assert_array_equal(got[i, w, 0, q], prof[:PROFILE_POINTS])
                np.testing.assert_array_equal(got[i, w, 1, q], prof[PROFILE_POINTS:])
    with pytest.raises(ValueError, match="non-finite"):
        bad = p.copy()
        bad[5, 4] = np.nan
        march_profiles(bad, pairs, PARAMS, settings)
    with pytest.raises(ValueError, match="harmonics"):
        march_profiles(p[:128], pairs, PARAMS, settings, trees=[None, given, None])


@pytest.mark.parametrize("settings", [REF, COR], ids=["reference", "corrected"])
def test_march_without_the_nyquist_harmonic_for_series_that_have_none(settings):
    # The linear model's distal pressures have harmonics 0..K at 2 (K + 1) samples: none
    # at the Nyquist one. Its trees are evaluated at 0..K only, and the march leaves the
    # Nyquist harmonic out: the same profiles as with it, to rounding.
    from model.structured_tree import node_admittances

    rng = np.random.default_rng(5)
    n, K = 130, 64
    spec = np.zeros((6, n // 2 + 1), dtype=complex)
    spec[:, 0] = [20.0, 18.0, 24.0, 9.0, 8.0, 10.0]
    spec[:, 1:K + 1] = (rng.normal(size=(6, K)) + 1j * rng.normal(size=(6, K))) / (
        1.0 + np.arange(1, K + 1)) ** 2
    p = np.fft.irfft(spec * n, n=n, axis=-1).T  # (n, 6), no Nyquist component
    pairs = [(0, 3, 0.514), (1, 4, 0.29), (2, 5, 0.757)]
    k = micro_stiffness(PARAMS, settings)

    def trees(samples):
        return [node_admittances(r, PARAMS, settings, stiffness=k, n_samples=samples,
                                 store="pathways") for _, _, r in pairs]

    whole = march_profiles(p, pairs, PARAMS, settings, trees=trees(n))
    short = march_profiles(p, pairs, PARAMS, settings, trees=trees(2 * K))
    np.testing.assert_allclose(short, whole, rtol=1e-12, atol=1e-12 * np.abs(whole).max())
    with pytest.raises(ValueError, match="harmonics"):
        march_profiles(p, pairs, PARAMS, settings, trees=trees(2 * K - 2))


def test_a_reused_march_scratch_changes_no_profile():
    # the spectra and series of a march live in a reusable scratch: whatever an earlier,
    # larger march left there (NaN here), the profiles are those of a fresh one, bit for bit
    from model.workspace import Workspace

    rng = np.random.default_rng(6)
    n = 130
    t = np.arange(n) / n
    p = np.stack([18 + 6 * np.sin(2 * np.pi * (t + rng.random())) for _ in range(6)], axis=1)
    p[:, 3:] -= 10.0
    pairs = [(0, 3, 0.514), (1, 4, 0.29), (2, 5, 0.757)]
    work = Workspace()
    march_profiles(p, pairs, PARAMS, REF, workspace=work)
    used = work.nbytes
    work.array("march_spectra", (used,), complex)[:] = np.nan  # grown, all NaN
    work.array("march_series", (used,))[:] = np.nan
    for sub in (pairs[:1], pairs):
        np.testing.assert_array_equal(march_profiles(p, sub, PARAMS, REF, workspace=work),
                                      march_profiles(p, sub, PARAMS, REF))
