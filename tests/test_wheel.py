"""A non-editable install works from any directory: the wheel, in a fresh environment.

The project is built into a wheel (from a copy of the source, so that nothing is written
into the checkout) and installed, non-editable, into a new virtual environment. Then, from
an unrelated working directory, the installed package reads the shipped network, waveforms
and surrogates, and ``python -m app`` serves the dashboard on them: both find their data as
package data (``model/assets`` in site-packages), not in the checkout. The full
``python -m model simulate`` there (numba compiling the solver afresh) is a ``slow`` test.

Offline by design: the wheel is built with ``--no-build-isolation`` and installed with
``--no-deps --no-index``; the fresh environment sees the dependencies already installed for
the test run through a ``.pth`` file naming this interpreter's site-packages (a path line
in a ``.pth`` file adds the folder only: the editable install's own hook there is not
run). With network access the same check is ``pip install 'dist/pulmo_uq-*.whl[app]'`` in
a fresh venv.
"""

import json
import os
import shutil
import socket
import subprocess
import sys
import sysconfig
import time
import urllib.request
import zipfile
from pathlib import Path

import pytest

from model import io

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "model", "app", "assets")


def _run(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, check=True, **kwargs)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python of the fresh environment, an empty working directory, the wheel)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    _run(sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-index",
         "--no-build-isolation", "--wheel-dir", str(tmp / "dist"), str(src))
    wheel = next((tmp / "dist").glob("pulmo_uq-*.whl"))

    venv = tmp / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", str(venv))
    python = venv / "bin" / "python"
    site = Path(_run(str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"
                     ).stdout.strip())
    deps = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    (site / "test_dependencies.pth").write_text("\n".join(dict.fromkeys(deps)) + "\n")
    _run(sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
         "--no-deps", "--no-index", str(wheel))
    shutil.rmtree(src)  # nothing of the source tree is left to fall back on
    work = tmp / "elsewhere"
    work.mkdir()
    return python, work, wheel


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    return {**env, "PYTHONNOUSERSITE": "1", "NUMBA_DISABLE_JIT": "0"}


def test_the_wheel_holds_the_package_data(installed):
    _, _, wheel = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {"model/assets/" + str(p.relative_to(ROOT / "assets"))
               for p in (ROOT / "assets").rglob("*") if p.is_file()}
    assert shipped <= names, sorted(shipped - names)
    assert any(n.endswith("licenses/LICENSE") for n in names)
    assert not any(n.startswith(("tests/", "assets/", "runs/", "out/")) for n in names)


def test_the_installed_package_is_used_with_its_data(installed):
    python, work, _ = installed
    # the solver's inputs (what ``simulate`` reads) as sums, to compare with the checkout's
    code = ("import json, model, app, model.io as io, model.uq.surrogate as s; "
            "net = io.load_network(); "
            "print(json.dumps([model.__file__, app.__file__, str(io.ASSETS), "
            "str(io.PROJECT_ROOT), s.load_surrogate('corrected').names, list(net.names), "
            "float(io.load_inflow().sum()), float(io.load_la_pressure().sum())]))")
    model_file, app_file, assets, project_root, names, vessels, inflow, la = json.loads(
        _run(str(python), "-c", code, cwd=work, env=_env()).stdout)
    venv = python.parent.parent
    for path in (model_file, app_file, assets):
        assert Path(path).is_relative_to(venv), path
    assert Path(assets) == Path(model_file).parent / "assets"
    assert Path(project_root) == work  # runs/ and out/ go to the working directory
    assert len(names) == 8
    assert vessels == list(io.load_network().names) and len(vessels) == 27
    assert inflow == float(io.load_inflow().sum()) and la == float(io.load_la_pressure().sum())


@pytest.mark.slow  # numba compiles the solver afresh in the new environment (about 40-65 s)
def test_python_m_model_simulate_runs_from_any_directory(installed):
    python, work, _ = installed
    out = _run(str(python), "-m", "model", "simulate", "alpha=0.85", "--output", "run.csv",
               cwd=work, env=_env(), timeout=900)
    assert "MPA inlet pressure" in out.stdout + out.stderr
    lines = (work / "run.csv").read_text().splitlines()
    assert lines[0].startswith("time_in_cycle_s,vessel_name,location,pressure_mmHg")
    assert len(lines) == 1 + 512 * 3 * 27


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_python_m_app_serves_from_any_directory(installed):
    python, work, _ = installed
    port = _free_port()
    log = work / "app.log"
    with log.open("w") as fh:
        proc = subprocess.Popen([str(python), "-m", "app", "--no-show", "--port", str(port)],
                                cwd=work, env=_env(), stdout=fh, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 300
        page = None
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=60) as r:
                    page = r.read().decode()
                break
            except OSError:
                time.sleep(1.0)
        assert page is not None, log.read_text()[-3000:]
        assert "Pulmonary hemodynamics explorer" in page
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
