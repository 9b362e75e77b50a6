"""Fixtures of the dashboard tests: a served app on a free loopback port, screenshots."""

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: Screenshots of the UI tests (git-ignored).
SHOTS = ROOT / "test-results"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def start_server(port: int, timeout: float = 120.0,
                 log_name: str = "app-server.log", procs: int = 1) -> subprocess.Popen:
    """Start ``python -m app`` on ``port`` (``--procs procs``) and wait for its liveness
    endpoint."""
    env = {**os.environ, "PULMO_VERIFY_WORKERS": "1", "PYTHONWARNINGS": "ignore",
           "PULMO_FIT_MCMC_SECONDS": "5"}  # the fit panel: a short MCMC in tests
    SHOTS.mkdir(exist_ok=True)
    log = SHOTS / log_name
    with log.open("w") as out:  # a file, not a pipe: a full pipe would block the server
        proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(port),
                                 "--no-show", "--procs", str(procs)], cwd=ROOT, env=env,
                                stdout=out,
                                stderr=subprocess.STDOUT, text=True)
    proc.log = log
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the app server exited early:\n{log.read_text()}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/liveness", timeout=2):
                return proc
        except OSError:
            time.sleep(0.5)
    stop_server(proc)
    raise RuntimeError(f"the app server did not answer on port {port} in {timeout} s")


def stop_server(proc: subprocess.Popen) -> None:
    """SIGTERM (the server stops its solver workers), then SIGKILL after 20 s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


#: Lines of the app server's log shown under a failed browser test.
LOG_TAIL = 60


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed test that used a served app shows the tail of the servers' logs (their
    tracebacks would otherwise stay in test-results/ of a CI machine nobody can open)."""
    report = yield
    if (report.failed and call.when == "call"
            and {"app_url", "served_app"} & set(item.fixturenames)):
        for path in sorted(SHOTS.glob("app-server*.log")):
            tail = path.read_text(errors="replace").splitlines()[-LOG_TAIL:]
            report.sections.append((f"server log {path.name} (last {LOG_TAIL} lines)",
                                    "\n".join(tail)))
    return report


@pytest.fixture(scope="session")
def app_url():
    """URL of a dashboard served by ``python -m app`` for the whole test session."""
    port = free_port()
    proc = start_server(port)
    try:
        yield f"http://127.0.0.1:{port}/"
    finally:
        stop_server(proc)


@pytest.fixture
def shot():
    """``shot(page, name)`` saves a full-page screenshot to test-results/<name>.png."""
    SHOTS.mkdir(exist_ok=True)

    def take(page, name: str) -> Path:
        path = SHOTS / f"{name}.png"
        page.screenshot(path=str(path), full_page=True)
        return path

    return take


def toy_ten_input_surrogate(n: int = 32, seed: int = 0):
    """A small, inaccurate ten-input surrogate (the eight parameters, cardiac output and mean
    left-atrial pressure, in that order) for tests that need the boundary inputs whatever is
    shipped: records from the shipped 8-input surrogate, with the flows scaled by the cardiac
    output and the pressures shifted by the left-atrial pressure (and 1.5 mmHg per L/min),
    fitted at degree 1 (no error model)."""
    import numpy as np

    from app.dashboard import available_models, get_surrogate
    from model.boundary import BOUNDARY_SPECS
    from model.uq.surrogate import build_surrogate

    base = get_surrogate(available_models()[0])
    base = getattr(base, "direct", base)  # many points: the direct path
    names8 = [k for k in base.names if k not in BOUNDARY_SPECS]
    bounds = {**{k: base.bounds[k] for k in names8},
              **{k: (s.lower, s.upper) for k, s in BOUNDARY_SPECS.items()}}
    lo = np.array([b[0] for b in bounds.values()])
    hi = np.array([b[1] for b in bounds.values()])
    x = lo + np.random.default_rng(seed).random((n, len(bounds))) * (hi - lo)
    co, la = x[:, -2], x[:, -1]
    x8 = x[:, :8] if len(base.names) == 8 else np.column_stack(
        [x[:, :8], np.full(n, 6.861), np.full(n, 5.895)])
    pred = base.predict(x8, check=False)
    records = {}
    for group, arr in pred.items():
        a = np.array(arr, dtype=np.float64)
        expand = (...,) + (None,) * (a.ndim - 1)
        if group in ("flow", "distal_flow"):
            a = a * (co / 6.861)[expand]
        if group in ("pressure", "distal_pressure"):
            a = a + (la - 5.895 + 1.5 * (co - 6.861))[expand]
        records[group] = a
    return build_surrogate(x, records, 1, bounds=bounds, layout=base.layout,
                           metadata={"preset": "corrected", "n_train": n, "toy": True})


@pytest.fixture(scope="session")
def ten_input_surrogate():
    """:func:`toy_ten_input_surrogate`, built once per test session (a few seconds)."""
    return toy_ten_input_surrogate()


@pytest.fixture
def ten_input_dashboard(monkeypatch, ten_input_surrogate):
    """The dashboard module with the toy ten-input surrogate standing in for every preset."""
    import functools

    from app import dashboard as dash_module
    from app.evaluator import FastPredictor

    predictor = FastPredictor(ten_input_surrogate)
    monkeypatch.setattr(dash_module, "get_surrogate", lambda preset: ten_input_surrogate)
    monkeypatch.setattr(dash_module, "get_predictor", lambda preset: predictor)
    monkeypatch.setattr(dash_module, "_sensitivity", functools.lru_cache(maxsize=64)(
        dash_module._sensitivity.__wrapped__))
    monkeypatch.setattr(dash_module, "_prior_bands", functools.lru_cache(maxsize=8)(
        dash_module._prior_bands.__wrapped__))
    return dash_module


@pytest.fixture
def served_app():
    """``served_app(log_name, procs=1) -> (url, process)``: a fresh ``python -m app`` of the
    test's own (stopped at the end), for tests that read its log or memory."""
    started = []

    def serve(log_name: str = "app-server-own.log", procs: int = 1):
        port = free_port()
        proc = start_server(port, log_name=log_name, procs=procs)
        started.append(proc)
        return f"http://127.0.0.1:{port}/", proc

    yield serve
    for proc in started:
        stop_server(proc)
