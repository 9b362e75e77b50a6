"""A classroom on one server (issue 17, item 6): 20 sessions, 4 of them verifying.

The measured session is a Chromium page; the 19 others are Bokeh's Python client sending a
browser's messages (see ``benchmarks/bench_load.py``: students' browsers paint on their own
machines, not on the server's cores).

Slow (about 5-10 minutes on two cores): run with

    .venv/bin/python -m pytest -m slow tests/app/test_load.py

It serves ``python -m app`` on the loopback interface only and drives Chromium through
:func:`benchmarks.bench_load.load_test` (``benchmarks/bench_load.py`` prints the same figures).
The goals are the issue's: on a machine whose cores are not taken by other work, the slider
round trip of a session that is not verifying stays at a median <= 100 ms and p90 <= 200 ms.
"""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.slow, pytest.mark.browser]

SESSIONS, VERIFYING = 20, 4


def _bench():
    path = Path(ROOT, "benchmarks", "bench_load.py")
    spec = importlib.util.spec_from_file_location("bench_load", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_twenty_sessions_four_verifying(served_app):
    bench = _bench()
    url, proc = served_app("load-test-server.log", procs=2)  # both cores (README)
    figures = bench.load_test(url, proc.pid, proc.log, sessions=SESSIONS, verifying=VERIFYING,
                              moves=30, deadline_s=900.0)
    print(bench.report(figures, SESSIONS, VERIFYING))
    rss = figures["rss_mb"]
    # memory stays bounded: under 100 MB of server memory per session, none kept after
    assert rss["peak"] - rss["base"] < 100 * SESSIONS, rss
    assert rss["after"] <= rss["peak"] + 50, rss
    # closed pages' waiting solves are cancelled, not run: three pages press Verify and
    # drop their connection 50 ms later, on two processes, so one at least waits behind
    # another, and the server sees a page go within 0.05 s (the unit test
    # test_dashboard.py::test_a_page_that_left_gives_up_its_queued_solve_at_once checks
    # that without a browser), before any solve can end: the others' are released
    assert figures["cancelled"] >= 1, figures
    assert figures["cancelled"] + figures["released"] == 3, figures
    assert len(figures["round_trip_ms"]) == 30
    assert figures["median_ms"] <= 100.0 and figures["p90_ms"] <= 200.0, figures
