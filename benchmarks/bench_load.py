"""Load benchmark of a served dashboard: a classroom on one server (issue 17, item 6).

Opens ``--sessions`` browser pages (Chromium, one Bokeh session each) on a dashboard served
by ``python -m app`` on the loopback interface; every page but the measured one moves a
slider about once a second (the value is set on the page's own slider model, which sends it
to the server as a drag would); ``--verifying`` of them press **Verify with the full
solver** at once. In the one page that is not verifying, an arrow key moves the K_A slider
``--moves`` times and the round trip is timed from the keydown event to the first frame
after the pressure curve's data changed. Then the pages whose solves are still waiting in
the queue are closed, and the server's log must say that their solves were cancelled; then
all pages are closed. The server's resident memory is read before, at the peak and after.

Prints (the goals of issue 17 in brackets): slider round trip median [<= 100 ms] and p90
[<= 200 ms], server memory per session, cancelled queued solves of closed pages.

    .venv/bin/python benchmarks/bench_load.py [--sessions 20] [--verifying 4] [--moves 30]

``tests/app/test_load.py`` (marked ``slow``) runs :func:`load_test` and asserts the goals.
Timings depend on the load of the machine: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking",
                 # every page is a student at a screen: no throttling of background tabs
                 "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                 "--disable-backgrounding-occluded-windows"]


def _bench_app():
    """The single-session benchmark's page scripts (one home for the latency hook)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_app", Path(__file__).with_name(
        "bench_app.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_BENCH_APP = _bench_app()
_FIND, _HOOK = _BENCH_APP._FIND, _BENCH_APP._HOOK
_READY = f"""() => {{ if (!window.Bokeh || !Bokeh.documents.length) return false;
    const m = ({_FIND})('cds-pressure-current'); return !!m && m.data.xs.length > 0; }}"""
# a student: the alpha slider set to a random value about once a second
_MOVER = """(period) => { let m = null;
    for (const d of Bokeh.documents) for (const x of d.all_models)
      if (x.css_classes && x.css_classes.includes('slider-alpha') && 'value' in x) m = x;
    if (!m) return false;
    window.__mover = setInterval(() => {
      m.value = Math.round((m.start + (m.end - m.start) * Math.random()) / m.step) * m.step;
    }, period * (0.75 + 0.5 * Math.random()));
    return true; }"""


def percentile(values: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else float("nan")


def load_test(url: str, server_pid: int, server_log: Path, *, sessions: int = 20,
              verifying: int = 4, moves: int = 30, mover_period_ms: int = 1000,
              deadline_s: float = 900.0) -> dict:
    """Drive ``sessions`` pages of a served dashboard; return the measured figures.

    Parameters
    ----------
    url : str
        The served dashboard (loopback).
    server_pid : int
        Its process (for the resident memory).
    server_log : Path
        Its log (stderr), where closed sessions' cancelled solves are reported.
    sessions, verifying, moves : int
        Pages, pages pressing Verify, and timed slider moves in the measured page.
    mover_period_ms : int
        Mean time between slider moves of each other page. [ms]
    deadline_s : float
        Give up (raise TimeoutError) after this long. [s]

    Returns
    -------
    dict
        ``round_trip_ms`` (list), ``median_ms``, ``p90_ms``, ``rss_mb`` (base, peak, after),
        ``waiting_closed`` (pages closed while their solve waited), ``cancelled`` (solves
        the server cancelled for closed sessions), ``open_s`` (time to open every page),
        ``load_average``.
    """
    import psutil
    from playwright.sync_api import sync_playwright

    if not 1 <= verifying < sessions:
        raise ValueError("need 1 <= verifying < sessions")
    t_start = time.monotonic()

    def left() -> float:
        remaining = deadline_s - (time.monotonic() - t_start)
        if remaining <= 0:
            raise TimeoutError(f"the load test ran past {deadline_s:.0f} s")
        return remaining * 1e3

    server = psutil.Process(server_pid)

    def rss_mb() -> float:  # the server and its solver workers
        procs = [server, *server.children(recursive=True)]
        return sum(p.memory_info().rss for p in procs if p.is_running()) / 2**20

    log_start = server_log.stat().st_size if server_log.exists() else 0
    out: dict = {"rss_mb": {"base": rss_mb()}}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        context = browser.new_context(viewport={"width": 1280, "height": 900})
        t0 = time.monotonic()
        pages = []
        for _ in range(sessions):
            page = context.new_page()
            page.goto(url, wait_until="commit", timeout=left())
            pages.append(page)
        for page in pages:
            page.wait_for_function(_READY, timeout=min(left(), 300_000))
        out["open_s"] = time.monotonic() - t0
        out["rss_mb"]["opened"] = rss_mb()
        measured, verifiers = pages[-1], pages[:verifying]
        for page in pages[:-1]:
            page.evaluate(_MOVER, mover_period_ms)
        for page in verifiers:
            page.get_by_role("button", name="Verify with the full solver").click()
        measured.evaluate(_HOOK)
        handle = measured.locator(".slider-K_A .noUi-handle")
        handle.focus()
        for i in range(moves):
            n = measured.evaluate("() => window.__bench.done.length")
            handle.press("ArrowRight" if (i // 5) % 2 == 0 else "ArrowLeft")
            measured.wait_for_function(f"() => window.__bench.done.length > {n}",
                                       timeout=min(left(), 60_000))
            measured.wait_for_timeout(150)
        out["round_trip_ms"] = measured.evaluate("() => window.__bench.done")
        out["rss_mb"]["peak"] = rss_mb()
        # closed tabs: three more pages press Verify together; those whose solve still
        # waits in the queue are closed, and the server must cancel those solves
        extra = []
        for _ in range(3):
            page = context.new_page()
            page.goto(url, timeout=left())
            page.wait_for_function(_READY, timeout=min(left(), 300_000))
            extra.append(page)
        # the same instant in every page (one Playwright click after another lets each
        # solve finish before the next is asked for)
        at = time.time() * 1e3 + 8000.0  # an absolute time: the pages share the clock
        for page in extra:
            page.get_by_role("button", name="Verify with the full solver").evaluate(
                "(el, at) => setTimeout(() => el.click(), Math.max(0, at - Date.now()))", at)
        time.sleep(max(0.0, (at - time.time() * 1e3) / 1e3) + 0.8)
        pages += extra
        waiting = []
        t_wait = time.monotonic()
        while not waiting and time.monotonic() - t_wait < 30:
            waiting = [pg for pg in extra if "ahead of yours" in pg.locator(
                ".verify-status").evaluate("el => (el.shadowRoot || el).textContent")]
        for page in waiting:
            page.close()
        out["waiting_closed"] = len(waiting)
        cancelled = 0
        while time.monotonic() - t_start < deadline_s:
            text = server_log.read_text(errors="replace")[log_start:]
            cancelled = text.count("session closed: queued solve cancelled")
            if cancelled >= len(waiting):
                break
            time.sleep(0.5)
        out["cancelled"] = cancelled
        for page in pages:
            if not page.is_closed():
                page.close()
        browser.close()
    time.sleep(4.0)  # the server frees closed sessions after about 2 s
    out["rss_mb"]["after"] = rss_mb()
    rt = out["round_trip_ms"]
    out.update(median_ms=percentile(rt, 50), p90_ms=percentile(rt, 90),
               load_average=os.getloadavg())
    return out


def report(figures: dict, sessions: int, verifying: int) -> str:
    rss = figures["rss_mb"]
    per = (rss["peak"] - rss["base"]) / sessions
    return "\n".join([
        f"load average (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in figures['load_average'])}",
        f"{sessions} sessions opened in {figures['open_s']:.1f} s; {verifying} pressed Verify; "
        "the others move a slider about once a second",
        f"slider round trip in a session that is not verifying ({len(figures['round_trip_ms'])} "
        f"moves): median {figures['median_ms']:.0f} ms [goal <= 100], p90 "
        f"{figures['p90_ms']:.0f} ms [goal <= 200], max {max(figures['round_trip_ms']):.0f} ms",
        f"server memory (with solver workers): {rss['base']:.0f} MB before, "
        f"{rss['opened']:.0f} MB with the pages open, {rss['peak']:.0f} MB at the peak "
        f"({per:.0f} MB per session), {rss['after']:.0f} MB after closing them",
        f"closed pages with a waiting solve: {figures['waiting_closed']}; solves the server "
        f"cancelled for them: {figures['cancelled']}",
    ])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=20)
    parser.add_argument("--verifying", type=int, default=4)
    parser.add_argument("--moves", type=int, default=30)
    args = parser.parse_args()
    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "tests" / "app"))
    from conftest import free_port, start_server, stop_server  # the tests' server helpers

    port = free_port()
    proc = start_server(port, log_name="bench-load-server.log")
    try:
        figures = load_test(f"http://127.0.0.1:{port}/", proc.pid, proc.log,
                            sessions=args.sessions, verifying=args.verifying,
                            moves=args.moves)
    finally:
        stop_server(proc)
    print(report(figures, args.sessions, args.verifying))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
