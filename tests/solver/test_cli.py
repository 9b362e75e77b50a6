"""The ``simulate`` command line."""

import csv

import numpy as np
import pytest

from model.cli import main


def test_simulate_writes_the_last_cycle(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["simulate", "--preset", "reference", "--output", str(out)]) == 0
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["time_in_cycle_s", "vessel_name", "location", "pressure_mmHg",
                             "flow_ml_s", "area_cm2"]
    assert len(rows) == 512 * 27 * 3
    names = {r["vessel_name"] for r in rows}
    assert "RSV_D2" in names and "LIA_D1" in names and len(names) == 27
    liv = np.array([float(r["flow_ml_s"]) for r in rows
                    if r["vessel_name"] == "LIV" and r["location"] == "proximal"])
    assert liv.size == 512 and liv.mean() > 20  # toward the atrium is positive
    t = sorted({float(r["time_in_cycle_s"]) for r in rows})
    assert t[0] == pytest.approx(0.85 / 512) and t[-1] == pytest.approx(0.85)
    assert "MPA inlet pressure 38.1/5.4/17.2" in capsys.readouterr().out


def test_simulate_resamples_a_user_waveform_with_a_message(tmp_path, capsys):
    wave = tmp_path / "q.dat"
    t = np.linspace(0, 1, 1001)
    np.savetxt(wave, 100 + 50 * np.sin(2 * np.pi * t))
    out = tmp_path / "run.csv"
    assert main(["simulate", "--preset", "reference", "--inflow", str(wave),
                 "--output", str(out)]) == 0
    assert "resampled to 8193 samples" in capsys.readouterr().err
    assert out.exists()


@pytest.mark.parametrize("args, message", [
    (["K_A=9e9"], "K_A = 9e+09 is outside its prior range"),
    (["alpha=1.5", "--allow-outside-prior"], "alpha = 1.5 must lie in (0, 1)"),
    (["K_X=1"], "unknown parameter 'K_X'"),
    (["r_min=abc"], "r_min = 'abc' is not a number"),
])
def test_simulate_refuses_bad_parameters_before_work(tmp_path, capsys, args, message):
    out = tmp_path / "run.csv"
    assert main(["simulate", *args, "--output", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_demo_main_job_summarises_a_nominal_run(capsys):
    assert main(["demo", "--preset", "reference"]) == 0
    out = capsys.readouterr().out
    assert "MPA inlet pressure 38.1/5.4/17.2" in out
    assert out.count("structured tree at") == 8


def test_console_script_and_single_solve_threads(monkeypatch):
    # `pulmo` is the installed entry point of `python -m model`; a single-solve command gets
    # single-threaded BLAS (idle OpenBLAS threads would spin), a value set by the user stays,
    # and the study keeps threaded BLAS for its fits.
    import os
    import subprocess
    import sys
    from pathlib import Path

    from model.__main__ import THREAD_VARIABLES, configure_threads

    script = Path(sys.executable).with_name("pulmo")
    done = subprocess.run([str(script), "--help"], capture_output=True, text=True, check=True)
    assert "simulate" in done.stdout
    for var in THREAD_VARIABLES:
        monkeypatch.delenv(var, raising=False)
    configure_threads(["study", "--quick"])
    assert all(var not in os.environ for var in THREAD_VARIABLES)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    configure_threads(["simulate", "K_A=8e5"])
    assert {v: os.environ[v] for v in THREAD_VARIABLES} == {
        "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "3", "MKL_NUM_THREADS": "1"}
