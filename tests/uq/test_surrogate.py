"""POD-compressed PCE surrogates: exactness on polynomials, statistics, Sobol' indices, I/O.

The synthetic records are polynomials of degree <= 2 in the eight parameters with a known
low-rank structure, so a degree-2 surrogate must reproduce them to round-off and its mean,
standard deviation and Sobol' indices must equal the analytic values.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from model.params import NAMES, bounds, nominal
from model.uq.surrogate import (
    Surrogate,
    build_surrogate,
    group_errors,
    load_surrogate,
    pod_errors,
    record_output_layout,
    surrogate_dir,
)

LO = np.array([bounds()[k][0] for k in NAMES])
HI = np.array([bounds()[k][1] for k in NAMES])


def _u(x):
    """Parameters mapped to [-1, 1]."""
    return 2.0 * (x - LO) / (HI - LO) - 1.0


def _records(x):
    """Two groups: a (3, 5) 'curve' of rank 2 in (u0, u3 u4) and a (4,) group in u7^2."""
    u = _u(x)
    t = np.linspace(0.0, 1.0, 5)
    a = np.array([1.0, 2.0, 3.0])
    curve = (10.0 + 2.0 * u[:, 0, None, None] * a[None, :, None] * np.sin(3 * t)[None, None]
             + 0.5 * (u[:, 3] * u[:, 4])[:, None, None] * np.ones((3, 5))[None])
    flat = 1.0 + (u[:, 7] ** 2)[:, None] * np.array([1.0, -1.0, 0.5, 2.0])[None]
    return {"curve": curve, "flat": flat}


LAYOUT = {
    "curve": {"dims": ["vessel", "time"], "shape": [3, 5], "unit": "mmHg",
              "coords": {"vessel": ["A", "B", "C"], "time": [0.0, 0.25, 0.5, 0.75, 1.0]}},
    "flat": {"dims": ["k"], "shape": [4], "unit": "%", "coords": {}},
}


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(3)
    x = LO + (HI - LO) * rng.random((120, 8))
    return build_surrogate(x, _records(x), 2, layout=LAYOUT, metadata={"preset": "test"}), rng


def test_reproduces_polynomials_and_low_rank(fitted):
    sur, rng = fitted
    assert sur.ranks == {"curve": 2, "flat": 1}
    x = LO + (HI - LO) * rng.random((7, 8))
    exact = _records(x)
    pred = sur.predict(x)
    # predictions use single-precision modes: 1e-7 relative
    for k in exact:
        np.testing.assert_allclose(pred[k], exact[k], rtol=1e-6, atol=1e-6)
    one = sur.predict({k: float(v) for k, v in zip(NAMES, x[0])})
    np.testing.assert_allclose(one["curve"], exact["curve"][0], rtol=1e-6)
    err = group_errors(sur, x, exact)
    assert err["curve"]["relative"] < 1e-10 and err["flat"]["rmse"] < 1e-6
    assert pod_errors(sur, exact)["curve"] < 1e-10


def test_mean_sd_and_sobol_are_analytic(fitted):
    sur, _ = fitted
    # curve = 10 + 2 u0 a_v sin(3t) + 0.5 u3 u4; E[u^2] = 1/3 for u ~ U(-1, 1)
    t = np.linspace(0.0, 1.0, 5)
    a = np.array([1.0, 2.0, 3.0])[:, None]
    v0 = (2.0 * a * np.sin(3 * t)) ** 2 / 3.0
    v34 = 0.25 / 9.0
    np.testing.assert_allclose(sur.mean["curve"], 10.0, atol=1e-9)
    np.testing.assert_allclose(sur.sd["curve"], np.sqrt(v0 + v34), rtol=1e-9)
    first, total = sur.sobol("curve", vessel="B")
    assert first.shape == (8, 5)
    s0 = v0[1] / (v0[1] + v34)
    np.testing.assert_allclose(first[0, 1:], s0[1:], rtol=1e-8)
    np.testing.assert_allclose(first[3, 1:], 0.0, atol=1e-10)  # u3 acts only with u4
    np.testing.assert_allclose(total[3, 1:], 1 - s0[1:], rtol=1e-8)
    # flat = 1 + c u7^2: Var(u7^2) = 1/5 - 1/9, all of it u7's
    np.testing.assert_allclose(sur.sd["flat"], np.abs([1, -1, 0.5, 2]) * np.sqrt(1 / 5 - 1 / 9),
                               rtol=1e-9)
    f, tt = sur.sobol("flat")
    np.testing.assert_allclose(f[7], 1.0, rtol=1e-9)
    g = sur.generalized("curve", axis="time")
    # generalized index of u0 over time: integrated partial variance over integrated variance
    assert g.total.shape == (8, 3)
    assert np.all((g.first[0] > 0.9) & (g.first[0] < 1.0))


def test_save_load_round_trip(fitted, tmp_path):
    sur, rng = fitted
    sur.save(tmp_path / "s")
    back = load_surrogate(tmp_path / "s")
    x = LO + (HI - LO) * rng.random((3, 8))
    for k in ("curve", "flat"):  # float16 modes: 5e-4 of the deviation from the mean
        a, b = back.predict(x)[k], sur.predict(x)[k]
        scale = np.abs(b - sur.mean[k]).max()
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-3 * scale)
    assert back.metadata["preset"] == "test" and back.metadata["ranks"] == sur.ranks
    assert back.predict(back.nominal()).to_xarray()["curve"].dims == ("vessel", "time")


def test_bad_input_is_refused_with_names(fitted):
    sur, _ = fitted
    point = nominal()
    with pytest.raises(ValueError, match=r"r_min = 0\.02 is outside .*\[0\.001, 0\.01\]"):
        sur.predict({**point, "r_min": 0.02})
    with pytest.raises(ValueError, match="unknown: bogus"):
        sur.predict({**point, "bogus": 1.0})
    with pytest.raises(ValueError, match="missing: K_A"):
        sur.predict({k: v for k, v in point.items() if k != "K_A"})
    with pytest.raises(ValueError, match="finite"):
        sur.predict({**point, "alpha": float("nan")})
    with pytest.raises(FileNotFoundError, match="no surrogate"):
        load_surrogate("no-such-preset")


def test_record_layout_matches_records():
    from model.records import RECORD_LAYOUT

    layout = record_output_layout()
    assert list(layout) == list(RECORD_LAYOUT)
    assert layout["pressure"]["coords"]["vessel"][0] == "MPA"
    assert len(layout["distal_cs"]["coords"]["tree"]) == 8


SHIPPED = ("paper-corrected", "paper-reference")
ALL_SHIPPED = ("corrected", "reference", *SHIPPED)


@pytest.mark.parametrize("preset", SHIPPED)
def test_shipped_surrogate(preset):
    """Metadata, size and the nominal prediction of a shipped paper-study surrogate."""
    sur = load_surrogate(preset)
    assert isinstance(sur, Surrogate)
    meta = json.loads((surrogate_dir(preset) / "metadata.json").read_text())
    for key in ("preset", "n_train", "n_validation", "degree", "validation", "settings",
                "created", "code_version"):
        assert key in meta, key
    assert f"paper-{meta['preset']}" == preset
    assert meta["settings"]["geometry"] in ("code", "paper")
    # built from the paper's full design: 1900 + 100 runs, failures recorded, not dropped
    assert meta["planned"] == {"n_train": 1900, "n_validation": 100}
    assert meta["n_train"] + len([i for i in meta["failed"]["ids"] if i < 1900]) == 1900
    assert meta["n_validation"] == 100 and meta["degree"] == 4
    for group, v in meta["validation"].items():
        assert {"mse", "relative"} <= set(v), group
    # every file of every shipped surrogate (boundary-* too), subfolders included
    total = sum(f.stat().st_size for f in surrogate_dir("").rglob("*") if f.is_file())
    assert total <= 60e6
    out = sur.predict(sur.nominal())
    mpa = out["pressure"][sur.index("vessel", "MPA"), 0]
    assert 5.0 < mpa.min() < mpa.max() < 60.0  # a pulmonary, not systemic, pressure [mmHg]
    start = time.perf_counter()
    sur.predict(sur.nominal())
    assert time.perf_counter() - start < 0.5  # generous: the goal (10 ms) is benchmarked


def test_no_machine_paths_in_shipped_metadata():
    for preset in ALL_SHIPPED:
        text = (surrogate_dir(preset) / "metadata.json").read_text()
        for marker in ("/work/", "/home/", "/root/", "/tmp/", "C:\\\\"):
            assert marker not in text, (preset, marker)
