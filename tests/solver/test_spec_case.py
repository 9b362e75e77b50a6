"""numerics §11.1: the reference implementation's regression case with a synthetic inflow."""

import numpy as np
import pytest

from model.solver import simulate


@pytest.fixture(scope="module")
def case():
    t = np.arange(8193) * 0.85 / 8192
    q = np.where(t <= 0.3, 350.0 * np.sin(np.pi * t / 0.3), 0.0)
    return simulate(preset="reference", inflow=q)


@pytest.mark.reference
def test_convergence_history_and_outputs(case):
    np.testing.assert_allclose(case.sse_history, [88025.9, 1079.76, 5.0103, 0.022803],
                               rtol=2e-4)
    assert case.periods == 6
    assert case.time_s[0] == pytest.approx(4.2516601562)
    p = case.pressure_mmhg[:, 0, 0]
    np.testing.assert_allclose([p.mean(), p.max(), p.min()], [13.6671, 33.7858, 5.3316],
                               atol=1e-3)
    np.testing.assert_allclose(p[[0, 63, 127, 255, 511]],
                               [7.38302661, 24.72009546, 32.96362052, 7.81365316, 6.77568461],
                               atol=1e-5)
    q_liv = case.flow_ml_s[:, 0, 15]
    np.testing.assert_allclose(q_liv[[0, 63, 127, 255, 511]],
                               [12.60891976, -0.89164662, -125.59148399, -12.24310326,
                                14.64640435], atol=1e-5)
    assert case.pressure_mmhg[:, 1, 0].mean() == pytest.approx(13.664, abs=1e-3)


@pytest.mark.reference
def test_post_processing_values(case):
    """Midpoint, 128-point subsampling (numerics §7), MPA and LIV (flow negated, K_ST per Q22)."""
    cs = case.cyclic_stretch_percent() / 100.0
    assert cs[1, 0] == pytest.approx(0.0408665, rel=1e-4)
    assert cs[1, 15] == pytest.approx(0.0183277, rel=1e-4)
    wss = case.wall_shear_stress()[::4, 1]
    assert wss[:, 0].mean() == pytest.approx(3.19513, rel=1e-4)
    assert wss[:, 0].max() == pytest.approx(13.8681, rel=1e-4)
    assert wss[:, 15].mean() == pytest.approx(10.4301, rel=1e-4)
    assert wss[:, 15].max() == pytest.approx(52.1739, rel=1e-4)
    wia = case.wave_intensity()
    mpa, liv = (1, 0), (1, 15)
    assert wia.fcw[mpa].max() == pytest.approx(94363.3, rel=1e-4)
    assert int(np.argmax(wia.fcw[mpa])) == 9
    assert wia.fdw[mpa].max() == pytest.approx(74859.8, rel=1e-4)
    assert wia.bcw[mpa].min() == pytest.approx(-9188.35, rel=1e-4)
    assert wia.bdw[mpa].min() == pytest.approx(-5652.85, rel=1e-4)
    assert wia.fcw[liv].max() == pytest.approx(36053.5, rel=1e-4)
    assert wia.fdw[liv].max() == pytest.approx(25363.2, rel=1e-4)
    assert wia.bcw[liv].min() == pytest.approx(-26367.2, rel=1e-4)
    assert wia.bdw[liv].min() == pytest.approx(-91130.0, rel=1e-4)
