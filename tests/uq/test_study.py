"""``python -m model study --quick``: real ensembles, PCE fits, the nine figures, the table and
the surrogate, end to end (reference preset, a local Dask cluster of two workers).

Slow (about 150 s on 2 cores: 80 solves, the fits and nine figures), so run with ``-m slow``;
the default suite covers its parts: the ensemble engine (test_ensemble), the fits
(test_pce, test_surrogate) and the figures from the shipped surrogates (test_figures)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from model.uq.study import QUICK
from model.uq.surrogate import load_surrogate

FIGURES = [f"fig{n:02d}" for n in range(2, 11)]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    cmd = [sys.executable, "-m", "model", "study", "--preset", "reference", "--quick",
           "--store", str(root / "store"), "--output", str(root / "out"), "--workers", "2",
           "--quiet"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return root, done


def test_quick_study_writes_figures_table_and_surrogate(quick_study):
    root, done = quick_study
    out = root / "out"
    for name in FIGURES:
        png = next(out.glob(f"{name}*.png"))
        html = next(out.glob(f"{name}*.html"))
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
        assert "bokeh" in html.read_text(errors="ignore").lower()
    table = (out / "comparison.md").read_text()
    # every claim of the paper, with this preset's numbers and verdicts beside the paper's
    assert "| id | section | claim | paper | tolerance | reference | verdict |" in table
    assert "| F3-3 | 3.2 | Average proximal arterial CS | 4.3–4.5 % |" in table
    # the Fig. 2 errors and the Fig. 10 realisation ship beside the surrogate
    from model.uq.study import load_fig2_errors, load_realisation

    fig2 = load_fig2_errors(out / "surrogate")
    assert set(fig2) == set(QUICK.degrees)
    real = load_realisation(out / "surrogate")
    assert real["flow"].shape == (27, 3, 128) and 0 <= real["n_veins_s1_s2"] <= 4
    assert real["n_searched"] >= QUICK.n_train - summary_failed(out)
    summary = json.loads((out / "study.json").read_text())
    status = summary["status"]
    assert status["planned"] == QUICK.n_train + QUICK.n_validation
    assert status["done"] + status["failed"] == status["planned"] and status["pending"] == 0
    assert "surrogate" in done.stdout


def summary_failed(out) -> int:
    return int(json.loads((out / "study.json").read_text())["status"]["failed"])


def test_quick_surrogate_metadata_and_validation(quick_study):
    root, _ = quick_study
    sur = load_surrogate(root / "out" / "surrogate")
    meta = sur.metadata
    assert meta["preset"] == "reference" and meta["degree"] in QUICK.degrees
    assert meta["n_train"] + meta["failed"]["count"] >= QUICK.n_train - 0  # nothing dropped
    assert meta["n_validation"] > 0
    for group in ("pressure", "flow", "wss", "cs"):
        v = meta["validation"][group]
        assert 0 <= v["relative"] < 1.0  # better than predicting the mean
        assert v["pod_relative_rms"] < 0.05
    val = json.loads((root / "out" / "validation.json").read_text())
    assert set(val["fig2_mse"]) == {str(d) for d in QUICK.degrees}
    # prior mean MPA pressure in a pulmonary range, sd > 0 [mmHg]
    mpa = sur.index("vessel", "MPA")
    assert 5 < float(np.mean(sur.mean["pressure"][mpa])) < 60
    assert float(np.min(sur.sd["pressure"][mpa])) > 0
