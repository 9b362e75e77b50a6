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


def start_server(port: int, timeout: float = 120.0) -> subprocess.Popen:
    """Start ``python -m app`` on ``port`` and wait for its liveness endpoint."""
    env = {**os.environ, "PULMO_VERIFY_WORKERS": "1", "PYTHONWARNINGS": "ignore"}
    SHOTS.mkdir(exist_ok=True)
    log = SHOTS / "app-server.log"
    with log.open("w") as out:  # a file, not a pipe: a full pipe would block the server
        proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(port),
                                 "--no-show"], cwd=ROOT, env=env, stdout=out,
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
