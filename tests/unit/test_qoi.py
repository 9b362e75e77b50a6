"""Proximal QoIs (WSS, CS, QoI time grid) and wave-intensity analysis: hand cases, invariants."""

import math

import numpy as np
import pytest

from model.params import validate
from model.qoi import (
    QOI_TIME_POINTS,
    cyclic_stretch,
    cyclic_stretch_percent,
    physiological_flow,
    qoi_times,
    subsample,
    wall_shear_stress,
)
from model.wave_intensity import (
    WaveIntensity,
    matlab_smooth,
    wave_classes,
    wave_intensity,
    wave_speed,
    wia_stiffness,
)

RHO = 1.055
MMHG = 1333.22


# ---------------------------------------------------------------- wall shear stress, stretch


def test_wss_poiseuille_hand_case():
    # gamma = 2 is the parabola: tau = 4 mu Q / (pi R^3); Q = 10 mL/s, R = 0.5 cm.
    tau = wall_shear_stress(10.0, math.pi * 0.25, mu=0.032, gamma=2.0)
    assert tau == pytest.approx(4 * 0.032 * 10.0 / (math.pi * 0.125), rel=1e-14)
    assert tau == pytest.approx(3.259493234522017, rel=1e-12)


def test_wss_default_blunt_profile_and_sign():
    # gamma = 9: tau = mu * 11 * U / r, U = Q/A.
    U = 10.0 / (math.pi * 0.25)
    expected = 0.032 * 11.0 * U / 0.5
    assert wall_shear_stress(10.0, math.pi * 0.25) == pytest.approx(expected, rel=1e-14)
    assert wall_shear_stress(-10.0, math.pi * 0.25) == pytest.approx(-expected, rel=1e-14)


def test_wss_broadcasts_and_propagates_nan():
    q = np.array([[[1.0, 2.0, np.nan]]]) * np.ones((2, 3, 1))
    A = np.array([1.0, 2.0, 3.0])
    tau = wall_shear_stress(q, A)
    assert tau.shape == (2, 3, 3)
    assert np.isnan(tau[..., 2]).all()
    r = np.sqrt(A[:2] / np.pi)
    np.testing.assert_allclose(tau[1, 2, :2], 0.032 * 11 * (q[1, 2, :2] / A[:2]) / r, rtol=1e-14)


def test_cyclic_stretch_of_a_sinusoidal_radius():
    k = np.arange(128)
    a = np.array([0.05, 0.1, 0.2])[:, None]
    r = 0.8 * (1.0 + a * np.sin(2 * np.pi * k / 128))  # samples hit the max and min exactly
    cs = cyclic_stretch(np.pi * r**2)
    np.testing.assert_allclose(cs, (2 * a / (1 - a)).ravel(), rtol=1e-12)
    np.testing.assert_allclose(cyclic_stretch_percent(np.pi * r**2), 100 * cs, rtol=1e-15)
    np.testing.assert_allclose(cyclic_stretch(np.pi * r.T**2, axis=0), cs, rtol=1e-15)
    assert cyclic_stretch(np.full(10, 2.0)) == 0.0


def test_physiological_flow_negates_veins_only():
    q = np.arange(12.0).reshape(2, 3, 2)  # (location, vessel, time)
    out = physiological_flow(q, [False, True, False])
    np.testing.assert_array_equal(out[:, 1], -q[:, 1])
    np.testing.assert_array_equal(out[:, [0, 2]], q[:, [0, 2]])


def test_subsample_keeps_every_fourth_of_512():
    x = np.arange(512.0)
    s = subsample(x)
    assert s.shape == (QOI_TIME_POINTS,) == (128,)
    np.testing.assert_array_equal(s, np.arange(0, 509, 4))  # MATLAB 1, 5, ..., 509
    stacked = np.stack([x, 2 * x])
    assert subsample(stacked).shape == (2, 128)
    assert subsample(stacked.T, axis=0).shape == (128, 2)
    assert subsample(x, step=8).shape == (64,)
    with pytest.raises(ValueError, match="positive integer"):
        subsample(x, step=0)


def test_qoi_times_reference_labels():
    t = qoi_times()
    assert t.shape == (128,)
    assert t[0] == 0.0 and t[-1] == 0.85
    assert t[1] - t[0] == pytest.approx(0.85 / 127, rel=1e-13)


# ---------------------------------------------------------------- MATLAB smooth


def smooth_loop(y, span):
    """Explicit re-statement of MATLAB smooth(y, span) for a 1-D list."""
    n = len(y)
    span = min(span, n)
    width = span if span % 2 else span - 1
    h = (width - 1) // 2
    out = []
    for i in range(n):
        k = min(h, i, n - 1 - i)
        window = y[i - k : i + k + 1]
        out.append(sum(window) / len(window))
    return np.array(out)


def test_matlab_smooth_hand_values():
    y = [1.0, 2.0, 6.0, 4.0, 5.0]
    np.testing.assert_allclose(matlab_smooth(y, 3), [1, 3, 4, 5, 5], rtol=1e-15)
    np.testing.assert_allclose(matlab_smooth(y, 4), [1, 3, 4, 5, 5], rtol=1e-15)  # 4 -> 3
    np.testing.assert_allclose(matlab_smooth(y, 5), [1, 3, 3.6, 5, 5], rtol=1e-15)
    np.testing.assert_allclose(matlab_smooth(y, 20), [1, 3, 3.6, 5, 5], rtol=1e-15)  # clipped
    np.testing.assert_array_equal(matlab_smooth(y, 1), y)
    np.testing.assert_array_equal(matlab_smooth(y, 2), y)


@pytest.mark.parametrize("span", [19, 20, 21, 2, 3])
@pytest.mark.parametrize("n", [1, 2, 3, 7, 18, 19, 20, 40, 256])
def test_matlab_smooth_matches_explicit_loop(span, n):
    y = np.random.default_rng(n * 100 + span).normal(size=n)
    np.testing.assert_allclose(matlab_smooth(y, span), smooth_loop(list(y), span), rtol=1e-13,
                               atol=1e-14)


def test_matlab_smooth_span_19_and_20_agree_and_ends_shrink():
    y = np.random.default_rng(0).normal(size=60)
    s19, s20 = matlab_smooth(y, 19), matlab_smooth(y, 20)
    np.testing.assert_array_equal(s19, s20)
    assert s20[0] == y[0] and s20[-1] == y[-1]
    assert s20[1] == pytest.approx(y[:3].mean(), rel=1e-14)
    assert s20[-2] == pytest.approx(y[-3:].mean(), rel=1e-14)
    assert s20[9] == pytest.approx(y[:19].mean(), rel=1e-14)
    assert s20[30] == pytest.approx(y[21:40].mean(), rel=1e-14)


def test_matlab_smooth_vectorised_over_leading_axes():
    y = np.random.default_rng(1).normal(size=(2, 3, 50))
    s = matlab_smooth(y, 20)
    assert s.shape == y.shape
    for idx in np.ndindex(2, 3):
        np.testing.assert_allclose(s[idx], smooth_loop(list(y[idx]), 20), rtol=1e-13)
    np.testing.assert_allclose(matlab_smooth(np.moveaxis(y, -1, 0), 20, axis=0),
                               np.moveaxis(s, -1, 0), rtol=1e-15)
    with pytest.raises(ValueError, match="span"):
        matlab_smooth(y, 0)


# ---------------------------------------------------------------- wave speed, stiffness


def test_wave_speed_law():
    K, r0 = 7.0e5, 1.2
    A0 = math.pi * r0**2
    assert wave_speed(A0, r0, K) == pytest.approx(math.sqrt(2 * K / (3 * RHO)), rel=1e-14)
    # c^4 is proportional to A/A0.
    assert wave_speed(16 * A0, r0, K) == pytest.approx(2 * wave_speed(A0, r0, K), rel=1e-14)
    c = wave_speed(np.full((3, 4), A0), r0, np.array([1.0, 4.0, 9.0, 16.0]) * 1e5)
    assert c.shape == (3, 4)
    np.testing.assert_allclose(c[0] / c[0, 0], [1, 2, 3, 4], rtol=1e-14)


def test_wia_stiffness_per_preset():
    params = validate()  # K_A 7e5, K_ST 2e5, K_V 6e5
    is_vein = np.array([False, False, True])
    np.testing.assert_array_equal(wia_stiffness(params, is_vein, "reference"), [7e5, 7e5, 2e5])
    np.testing.assert_array_equal(wia_stiffness(params, is_vein, "corrected"), [7e5, 7e5, 6e5])
    draws = {"K_A": np.array([6e5, 8e5]), "K_ST": np.array([2e5, 3e5]), "K_V": np.array([7e5, 9e5])}
    k = wia_stiffness(draws, is_vein, "corrected")
    np.testing.assert_array_equal(k, [[6e5, 6e5, 7e5], [8e5, 8e5, 9e5]])


# ---------------------------------------------------------------- wave intensity


def wia_loop(t, p, q, A, r_ref, K, span=20, rho=RHO):
    """Scalar re-statement of numerics §7.3 for one series (literal dp+ du+ products)."""
    n = len(p)
    ps = smooth_loop(list(p) * 2, span)[n:] * MMHG
    qs = smooth_loop(list(q) * 2, span)[n:]
    As = smooth_loop(list(A) * 2, span)[n:]
    dt = t[1] - t[0]
    out = {k: np.zeros(n - 1) for k in ("fcw", "fdw", "bcw", "bdw")}
    for j in range(n - 1):
        dp = ps[j + 1] - ps[j]
        du = qs[j + 1] / As[j + 1] - qs[j] / As[j]
        c = math.sqrt(2 / 3 * K * math.sqrt(As[j] / (math.pi * r_ref**2)) / rho)
        Z = rho * c
        dpp, dpm = 0.5 * (dp + Z * du), 0.5 * (dp - Z * du)
        dup, dum = 0.5 * (du + dp / Z), 0.5 * (du - dp / Z)
        wip, wim = 0.001 * dpp * dup / dt**2, 0.001 * dpm * dum / dt**2
        out["fcw" if dpp > 0 else "fdw"][j] = wip
        out["bcw" if dpm > 0 else "bdw"][j] = wim
    return out


def waveform(t, period=0.85):
    x = 2 * np.pi * t / period
    return 30.0 * (1 - np.cos(x)) + 8.0 * np.sin(2 * x) - 3.0 * np.cos(3 * x)


def random_series(rng, shape, n=128):
    t = np.linspace(0.0, 0.85, n)
    p = 15 + 10 * rng.normal(size=shape + (n,))
    q = 50 * rng.normal(size=shape + (n,))
    A = 3.0 + rng.uniform(0.0, 1.0, size=shape + (n,))
    return t, p, q, A


def test_wave_intensity_matches_scalar_restatement_with_leading_axes():
    rng = np.random.default_rng(7)
    t, p, q, A = random_series(rng, (2, 3))
    r_ref = np.array([0.9, 1.0, 1.1])  # per vessel, broadcast over the draw axis
    K = np.array([[6e5], [8e5]])  # per draw
    res = wave_intensity(t, p, q, A, r_ref, K)
    assert isinstance(res, WaveIntensity)
    for name in ("fcw", "fdw", "bcw", "bdw", "dp_plus", "du_minus", "wave_speed"):
        assert getattr(res, name).shape == (2, 3, 127)
    assert res.pressure.shape == (2, 3, 128)
    assert res.dt == pytest.approx(0.85 / 127)
    for d, v in np.ndindex(2, 3):
        ref = wia_loop(t, p[d, v], q[d, v], A[d, v], r_ref[v], K[d, 0])
        for name, expected in ref.items():
            scale = np.abs(expected).max()
            np.testing.assert_allclose(getattr(res, name)[d, v], expected, rtol=1e-9,
                                       atol=1e-12 * scale, err_msg=name)


def test_smoothing_is_periodic_stack_second_copy():
    rng = np.random.default_rng(3)
    t, p, q, A = random_series(rng, ())
    res = wave_intensity(t, p, q, A, 1.0, 7e5)
    np.testing.assert_allclose(res.pressure, MMHG * smooth_loop(list(p) * 2, 19)[128:], rtol=1e-13)
    np.testing.assert_allclose(res.area, smooth_loop(list(A) * 2, 19)[128:], rtol=1e-13)
    flat = wave_intensity(t, p, q, A, 1.0, 7e5, periodic_stack=False)
    np.testing.assert_allclose(flat.pressure, MMHG * smooth_loop(list(p), 19), rtol=1e-13)
    assert flat.pressure[0] == pytest.approx(MMHG * p[0], rel=1e-14)
    assert not np.isclose(res.pressure[0], flat.pressure[0])
    raw = wave_intensity(t, p, q, A, 1.0, 7e5, smooth_span=1)
    np.testing.assert_allclose(raw.pressure, MMHG * p, rtol=1e-15)


@pytest.mark.parametrize("n", [3, 9, 10, 17, 64, 128])
@pytest.mark.parametrize("span", [2, 3, 9, 10, 17, 19, 20, 21, 40, 131])
def test_compiled_periodic_smoother_is_matlab_smooth_of_the_stack_bit_for_bit(n, span):
    # The wave intensity smooths each period through a compiled kernel that forms only the
    # kept half of the stacked series: the same sums in the same order (the full windows
    # left to right, the shrinking end windows as numpy's pairwise sum), so the same bits.
    rng = np.random.default_rng(10 * n + span)
    y = rng.normal(size=(5, n)) * 10.0 ** rng.uniform(-3, 3, (5, 1)) + 40.0
    stacked = matlab_smooth(np.concatenate([y, y], axis=-1), span)[..., n:]
    t = np.arange(n) * 0.01
    res = wave_intensity(t, y, y, np.abs(y) + 1.0, 1.0, 7e5, smooth_span=span)
    np.testing.assert_array_equal(res.pressure, stacked * MMHG)
    # a last-bit change of one sample shows: the comparison can fail
    z = y.copy()
    z[0, n // 2] = np.nextafter(z[0, n // 2], np.inf) * (1 + 1e-12)
    moved = wave_intensity(t, z, z, np.abs(z) + 1.0, 1.0, 7e5, smooth_span=span)
    assert not np.array_equal(moved.pressure, res.pressure)


@pytest.mark.parametrize("span", [20, 5, 300, 1])
def test_wave_classes_are_wave_intensitys_bit_for_bit(span):
    # The records take the four classes from one compiled pass: the same arithmetic in the
    # same order as wave_intensity, so the same bits, radius and stiffness broadcast per
    # series; spans it does not compile (1: no smoothing) go through wave_intensity itself.
    rng = np.random.default_rng(span)
    t = np.linspace(0.0, 0.85, 128)
    shape = (5, 3, 128)
    p = 15 + 10 * rng.random(shape)
    q = 50 * rng.standard_normal(shape)
    A = 1 + rng.random(shape)
    r = 0.2 + rng.random((5, 1))
    K = 5e5 + 1e5 * rng.random((5, 1))
    ref = wave_intensity(t, p, q, A, r, K, smooth_span=span)
    got = wave_classes(t, p, q, A, r, K, smooth_span=span)
    for name, value in zip(("fcw", "fdw", "bcw", "bdw"), got, strict=True):
        np.testing.assert_array_equal(value, getattr(ref, name), err_msg=name)
        assert value.shape == (5, 3, 127)
    assert np.all(got[0] >= 0) and np.all(got[2] <= 0) and np.any(got[0] > 0)
    bad = A.copy()
    bad[1, 2, 3] = 0.0
    with pytest.raises(ValueError, match="area must be positive"):
        wave_classes(t, p, q, bad, r, K, smooth_span=span)


@pytest.mark.parametrize("periodic_stack", [True, False])
@pytest.mark.parametrize("direction", [+1, -1])
def test_pure_wave_has_no_counter_running_intensity(direction, periodic_stack):
    t = qoi_times()
    K, r_ref, A = np.array([5.6e5, 7e5, 1.04e6]), 1.1, 3.5  # constant area: c constant
    c = wave_speed(A, r_ref, K)[:, None]
    u = waveform(t) * np.ones((3, 1))
    p_mmhg = 9.0 + direction * RHO * c * u / MMHG  # water hammer p = +-rho c u
    res = wave_intensity(t, p_mmhg, u * A, A, r_ref, K, periodic_stack=periodic_stack)
    along = np.abs(res.forward) if direction > 0 else np.abs(res.backward)
    against = np.abs(res.backward) if direction > 0 else np.abs(res.forward)
    assert along.sum(axis=-1).min() > 0
    assert np.all(against.sum(axis=-1) < 1e-6 * along.sum(axis=-1))
    # Both compression and decompression parts of the wave are seen.
    if direction > 0:
        assert res.fcw.max() > 0 and res.fdw.max() > 0
    else:
        assert res.bcw.min() < 0 and res.bdw.min() < 0


def test_superposed_waves_are_recovered():
    # Without smoothing and at constant area, p = p+ + p-, u = (p+ - p-)/Z separates exactly.
    t = qoi_times()
    K, r_ref, A = 7e5, 1.0, math.pi
    Z = RHO * float(wave_speed(A, r_ref, K))
    x = 2 * np.pi * t / 0.85
    p_f, p_b = 3000 * np.sin(x) ** 2, -800 * np.sin(2 * x + 0.3)
    res = wave_intensity(t, (p_f + p_b) / MMHG, (p_f - p_b) / Z * A, A, r_ref, K, smooth_span=1)
    scale = 3000.0
    np.testing.assert_allclose(res.dp_plus, np.diff(p_f), atol=1e-10 * scale)
    np.testing.assert_allclose(res.dp_minus, np.diff(p_b), atol=1e-10 * scale)
    np.testing.assert_allclose(res.du_plus, np.diff(p_f) / Z, atol=1e-10 * scale / Z)
    np.testing.assert_allclose(res.du_minus, -np.diff(p_b) / Z, atol=1e-10 * scale / Z)


def test_sign_and_classification_identities():
    rng = np.random.default_rng(11)
    t, p, q, A = random_series(rng, (4, 5))
    res = wave_intensity(t, p, q, A, 1.0, 7e5)
    assert (res.fcw >= 0).all() and (res.fdw >= 0).all()
    assert (res.bcw <= 0).all() and (res.bdw <= 0).all()
    # Exactly one class per interval, chosen by the sign of dp+ (resp. dp-), not of WI.
    assert np.all((res.fcw != 0) ^ (res.fdw != 0))
    assert np.all((res.bcw != 0) ^ (res.bdw != 0))
    np.testing.assert_array_equal(res.fcw != 0, res.dp_plus > 0)
    np.testing.assert_array_equal(res.bcw != 0, res.dp_minus > 0)
    # Separation adds up.
    dp, du = np.diff(res.pressure), np.diff(res.velocity)
    np.testing.assert_allclose(res.dp_plus + res.dp_minus, dp, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(res.du_plus + res.du_minus, du, rtol=1e-12, atol=1e-12)


def test_net_intensity_identity():
    # dp+ du+ + dp- du- = 1/4 [(dp + Z du)(du + dp/Z) + (dp - Z du)(du - dp/Z)] = dp du,
    # so WI+ + WI- = 0.001 dp du / dt^2.
    rng = np.random.default_rng(5)
    dp, du, Z = rng.normal(size=100), rng.normal(size=100), rng.uniform(0.5, 2.0, size=100)
    lhs = 0.25 * ((dp + Z * du) * (du + dp / Z) + (dp - Z * du) * (du - dp / Z))
    np.testing.assert_allclose(lhs, dp * du, rtol=1e-12, atol=1e-14)

    t, p, q, A = random_series(rng, (3,))
    res = wave_intensity(t, p, q, A, np.array([0.8, 1.0, 1.3]), np.array([6e5, 7e5, 9e5]))
    dp, du = np.diff(res.pressure), np.diff(res.velocity)
    net = 0.001 * dp * du / res.dt**2
    scale = np.abs(res.forward).max()
    np.testing.assert_allclose(res.forward + res.backward, net, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(res.dp_plus * res.du_plus + res.dp_minus * res.du_minus, dp * du,
                               rtol=1e-9, atol=1e-12 * np.abs(dp * du).max())


def test_wave_intensity_input_errors():
    t = qoi_times(8)
    ok = np.ones(8)
    with pytest.raises(ValueError, match="shape"):
        wave_intensity(t[:7], ok, ok, ok, 1.0, 7e5)
    with pytest.raises(ValueError, match="area"):
        wave_intensity(t, ok, ok, -ok, 1.0, 7e5)
    with pytest.raises(ValueError, match="stiffness"):
        wave_intensity(t, ok, ok, ok, 1.0, 0.0)
    with pytest.raises(ValueError, match="increase"):
        wave_intensity(t[::-1], ok, ok, ok, 1.0, 7e5)
    with pytest.raises(ValueError, match="two samples"):
        wave_intensity([0.0], [1.0], [1.0], [1.0], 1.0, 7e5)
