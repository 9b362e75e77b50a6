"""The per-sample record: layout, units, signs, and agreement with the QoI functions."""

import math

import numpy as np
import pytest

from model.io import load_network
from model.params import validate
from model.qoi import cyclic_stretch_percent, qoi_times, wall_shear_stress
from model.records import (
    DISTAL_FIELDS,
    RECORD_BYTES,
    RECORD_LAYOUT,
    check_record,
    record_coords,
    sample_record,
)
from model.settings import preset
from model.solver import Solution
from model.units import DYN_PER_MMHG
from model.wave_intensity import wave_intensity


@pytest.fixture(scope="module")
def solution():
    """A synthetic 'converged' solution with the solver's layout and sign conventions."""
    settings = preset("corrected")
    net = load_network(settings.network)
    point = validate({})
    t = np.arange(1, 513) * 0.85 / 512
    V = net.n_vessels
    phase = np.linspace(0, 1, 3)[:, None] * 0.1 + np.linspace(0, 0.5, V)[None, :]
    wave = np.sin(np.pi * (t[:, None, None] / 0.85 - phase[None])) ** 2  # (512, 3, V)
    p = 8.0 + 12.0 * wave
    K = np.where(net.is_vein, point.K_V, point.K_A)
    A0 = math.pi * net.radius**2
    A = A0 * (1.0 + 3.0 * p * DYN_PER_MMHG / (4.0 * K)) ** 2
    sign = np.where(net.is_vein, -1.0, 1.0)  # solver: venous flow runs towards -x
    q = sign * (5.0 + 40.0 * wave)
    x = np.zeros((3, V))
    return Solution(point, settings, net, t, p, q, A, x, 6, (1.0, 0.1), 0.0)


def test_layout_size_and_dtypes(solution):
    assert RECORD_BYTES == 314_932
    record = sample_record(solution, include_distal=False)
    assert set(record) == set(RECORD_LAYOUT) - set(DISTAL_FIELDS)
    for name, value in record.items():
        assert value.shape == RECORD_LAYOUT[name].shape and value.dtype == np.float32
    check_record(record, require_distal=False)
    with pytest.raises(ValueError, match="missing"):
        check_record(record)
    coords = record_coords(solution.network)
    assert coords["time"].size == 128 and coords["tree"].size == 8 and coords["point"][-1] == 1


def test_series_are_subsampled_blood_direction_and_match_qoi(solution):
    r = sample_record(solution, include_distal=False)
    v = solution.network.index("LPA")
    vein = int(np.flatnonzero(solution.network.is_vein)[0])
    np.testing.assert_allclose(r["pressure"][v, 1], solution.pressure_mmhg[::4, 1, v],
                               rtol=1e-6)
    assert np.all(r["flow"][vein] > 0)  # veins negated: towards the heart is positive
    A = np.transpose(solution.area_cm2, (2, 1, 0))[..., ::4]
    q = np.transpose(solution.blood_flow_ml_s, (2, 1, 0))[..., ::4]
    np.testing.assert_allclose(r["wss"], wall_shear_stress(q, A), rtol=1e-6)
    np.testing.assert_allclose(r["cs"], cyclic_stretch_percent(A), rtol=1e-6)
    assert np.all(r["cs"] > 1)  # percent, not a fraction


def test_wave_intensity_signs_and_vein_stiffness(solution):
    r = sample_record(solution, include_distal=False)
    assert np.all(r["fcw"] >= 0) and np.all(r["fdw"] >= 0)
    assert np.all(r["bcw"] <= 0) and np.all(r["bdw"] <= 0)
    net, point = solution.network, solution.params
    vein = int(np.flatnonzero(net.is_vein)[0])
    p = solution.pressure_mmhg[::4, 2, vein]
    q = solution.blood_flow_ml_s[::4, 2, vein]
    A = solution.area_cm2[::4, 2, vein]
    direct = wave_intensity(qoi_times(), p, q, A, net.radius[vein], point.K_V)  # corrected: K_V
    np.testing.assert_allclose(r["fcw"][vein, 2], direct.fcw, rtol=2e-6, atol=1e-30)
    np.testing.assert_allclose(r["bdw"][vein, 2], direct.bdw, rtol=2e-6, atol=1e-30)


def test_distal_profiles_start_at_the_tree_roots(solution):
    r = sample_record(solution)
    check_record(r)
    net = solution.network
    for t, artery in enumerate(net.terminal_arteries):
        vein = net.paired_vein[artery]
        p_art = solution.pressure_mmhg[:, 2, artery].mean()  # distal end drives the tree
        p_ven = solution.pressure_mmhg[:, 2, vein].mean()
        for w in range(2):  # alpha, beta share the root node
            assert r["distal_pressure"][t, 0, w, 0] == pytest.approx(p_art, rel=1e-5)
            assert r["distal_pressure"][t, 1, w, -1] == pytest.approx(p_ven, rel=1e-5)
            # Mass balance at the root: what enters the arterial tree leaves the venous one.
            assert r["distal_flow"][t, 1, w, -1] == pytest.approx(r["distal_flow"][t, 0, w, 0],
                                                                  rel=1e-4)
    assert np.all(r["distal_cs"] >= 0)
