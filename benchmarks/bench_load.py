"""Load benchmark of a served dashboard: a classroom on one server (issue 17, item 6).

Opens ``--sessions`` Bokeh sessions on a dashboard served by ``python -m app`` on the
loopback interface. Every session but the measured one moves the alpha slider about once a
second (the value is set on the session's own slider model, which sends it to the server as
a drag would); ``--verifying`` of them press **Verify with the full solver** at once. The
measured session is a Chromium page: an arrow key moves its K_A slider ``--moves`` times and
the round trip is timed from the keydown event to the first frame after the pressure
curve's data changed, and split where the page applies the server's patch. Then three more
pages press Verify together and drop their connection 50 ms later, as closing tabs do; the
server's log must say that the solves still waiting were cancelled. The server's resident memory is
read before, at the peak and after, and the CPU time of the server, its solver workers, the
other sessions' clients and Chromium over the timed moves.

The other sessions' clients, by ``--clients``:

``protocol`` (default)
    Bokeh's own Python client (:func:`bokeh.client.pull_session`), one thread per session
    in one process: the same websocket messages as a browser tab (the slider's value, the
    button's click event); the patches the server sends back are received and counted,
    not applied or painted. In a classroom each student's browser paints on the
    student's own machine; on a 2-core box, 19 headless Chromium pages painting nine plots
    once a second take about 85 % of both cores (measured: 0.19 CPU-s per repaint), so the
    server would be measured against the browsers rather than against its own load.
``browser``
    Chromium pages for every session, all on this machine (the figure then measures the
    box, browsers included).

Prints (the goals of issue 17 in brackets): slider round trip median [<= 100 ms] and p90
[<= 200 ms], server memory per session, cancelled queued solves of closed pages, the CPU
split.

    .venv/bin/python benchmarks/bench_load.py [--sessions 20] [--verifying 4] [--moves 30]
                                              [--clients protocol|browser]

``tests/app/test_load.py`` (marked ``slow``) runs :func:`load_test` and asserts the goals.
Timings depend on the load of the machine: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking",
                 # every page is a student at a screen: no throttling of background tabs
                 "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                 "--disable-backgrounding-occluded-windows"]


#: Init script of the closing pages: keep the page's websockets, so that the page can drop
#: its connection itself, at a time of its own, as a tab that closes does.
_KEEP_SOCKETS = """(() => {
  const Native = window.WebSocket;
  window.__sockets = [];
  window.WebSocket = class extends Native {
    constructor(...args) { super(...args); window.__sockets.push(this); }
  };
})();"""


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


def _register_client_models() -> None:
    """Make the dashboard's Bokeh model types known to a Python client (Panel's own and the
    app's custom components), so that it can decode the served document."""
    import importlib
    import pkgutil

    import panel.models

    for info in pkgutil.iter_modules(panel.models.__path__):
        importlib.import_module(f"panel.models.{info.name}")
    from app.history import BrowserHistory
    from app.paint import StyleSheetGuard

    for component in (BrowserHistory, StyleSheetGuard):
        component().get_root()  # defines the component's model type


def _find(doc, css: str | None = None, name: str | None = None, label: str | None = None):
    for m in doc.models:
        if css is not None and css in (getattr(m, "css_classes", None) or []) \
                and hasattr(m, "value"):
            return m
        if name is not None and getattr(m, "name", None) == name:
            return m
        if label is not None and getattr(m, "label", None) == label:
            return m
    raise LookupError(css or name or label)


def _client_session(url: str, verify: bool, period_s: float, seed: int,
                    ready: threading.Barrier, go: threading.Event, stop: threading.Event,
                    counts: list[int]) -> None:
    """One session driven by Bokeh's Python client, on its own event loop (a thread)."""
    import random

    from bokeh.client import pull_session
    from bokeh.document.events import MessageSentEvent
    from bokeh.events import ButtonClick

    try:
        session = pull_session(url=url)  # on an event loop of its own
        doc = session.document
        # the pulled models are the server's: a later message refers to them (Bokeh's
        # client otherwise sends the button whole with the click, and the server warns
        # "reference already known"; a browser sends a reference)
        doc.models.flush_synced()
        slider = _find(doc, css="slider-alpha")
        button = _find(doc, label="Verify with the full solver")
    except BaseException:
        ready.abort()  # the benchmark hears of it at once instead of waiting for "ready"
        raise
    index = len(counts)
    counts.append(0)

    def received(message) -> None:
        # a browser tab decodes each patch and paints; this client only counts them (the
        # server's cost is the same): applying them to a Python document costs ~0.1 CPU-s
        # each, more than Chromium's repaint, and 19 such clients would take both cores
        counts[index] += 1

    session._handle_patch = received
    ready.wait()
    go.wait()
    rng = random.Random(seed)
    if verify:  # the click as a browser sends it: a button event in a document patch
        doc.add_next_tick_callback(lambda: session._connection._send_patch_document(
            session.id, MessageSentEvent(doc, "bokeh_event", ButtonClick(button))))

    def move() -> None:
        if stop.is_set():
            session.close()
            return
        u = rng.random()
        slider.value = round((slider.start + (slider.end - slider.start) * u) / slider.step
                             ) * slider.step
        doc.add_timeout_callback(move, 1e3 * period_s * (0.75 + 0.5 * rng.random()))

    doc.add_timeout_callback(move, 1e3 * period_s * rng.random())
    session._loop_until_closed()


def run_clients(url: str, sessions: int, verifying: int, period_s: float) -> bool:
    """``sessions`` protocol clients moving a slider (``verifying`` of them press Verify
    first); prints ``ready`` when all are connected, starts on a line ``go`` on standard
    input, stops when it closes, and then prints how many document patches they received.
    False (after printing why) if a client could not open its session."""
    _register_client_models()
    ready, counts = threading.Barrier(sessions + 1), []
    go, stop = threading.Event(), threading.Event()
    threads = [threading.Thread(target=_client_session, daemon=True,
                                args=(url, i < verifying, period_s, i, ready, go, stop, counts))
               for i in range(sessions)]
    for t in threads:
        t.start()
    try:
        ready.wait(timeout=600)
    except threading.BrokenBarrierError:
        print("failed: a protocol client could not open its session (its error above; the "
              "server's log may say more)", flush=True)
        return False
    print("ready", flush=True)
    sys.stdin.readline()  # "go"
    go.set()
    sys.stdin.read()  # until the benchmark closes the pipe
    stop.set()
    for t in threads:
        t.join(timeout=10)
    print(f"received {sum(counts)}", flush=True)
    return True


def _cpu_s(procs) -> float:
    total = 0.0
    for p in procs:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except Exception:  # a process that ended
            pass
    return total


def percentile(values: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else float("nan")


def _is_spawned(proc) -> bool:
    import psutil

    try:
        return any("multiprocessing" in part for part in proc.cmdline())
    except (psutil.Error, OSError):  # a process that just ended
        return False


def load_test(url: str, server_pid: int, server_log: Path, *, sessions: int = 20,
              verifying: int = 4, moves: int = 30, mover_period_ms: int = 1000,
              deadline_s: float = 900.0, clients: str = "protocol") -> dict:
    """Drive ``sessions`` sessions of a served dashboard; return the measured figures.

    Parameters
    ----------
    url : str
        The served dashboard (loopback).
    server_pid : int
        Its process (for the resident memory and CPU time).
    server_log : Path
        Its log (stderr), where closed sessions' cancelled solves are reported.
    sessions, verifying, moves : int
        Sessions, sessions pressing Verify, and timed slider moves in the measured page.
    mover_period_ms : int
        Mean time between slider moves of each other session. [ms]
    deadline_s : float
        Give up (raise TimeoutError) after this long. [s]
    clients : {'protocol', 'browser'}
        What drives the sessions other than the measured page (module docstring).

    Returns
    -------
    dict
        ``round_trip_ms`` (list), ``median_ms``, ``p90_ms``, ``rss_mb`` (base, peak, after),
        ``cancelled`` (of the three pages gone just after pressing Verify, the
        solves the server withdrew from its queue), ``released`` (theirs that were
        running: run, result discarded), ``open_s`` (time to open every session),
        ``cpu`` (cores used over the timed moves by the server, its solver workers, the
        protocol clients and Chromium), ``clients``, ``load_average``.
    """
    import psutil
    from playwright.sync_api import sync_playwright

    if not 1 <= verifying < sessions:
        raise ValueError("need 1 <= verifying < sessions")
    if clients not in ("protocol", "browser"):
        raise ValueError(f"clients must be 'protocol' or 'browser', not {clients!r}")
    t_start = time.monotonic()

    def left() -> float:
        remaining = deadline_s - (time.monotonic() - t_start)
        if remaining <= 0:
            raise TimeoutError(f"the load test ran past {deadline_s:.0f} s")
        return remaining * 1e3

    server = psutil.Process(server_pid)
    me = psutil.Process()
    helper = None

    def rss_mb() -> float:  # the server and its solver workers
        procs = [server, *server.children(recursive=True)]
        return sum(p.memory_info().rss for p in procs if p.is_running()) / 2**20

    def server_procs() -> tuple[list, list]:
        """The server's processes (``--procs`` > 1 forks copies of it) and its solver
        workers (spawned by multiprocessing)."""
        kids = server.children(recursive=True)
        workers = [p for p in kids if _is_spawned(p)]
        return [server, *[p for p in kids if p not in workers]], workers

    def cpu() -> dict[str, float]:
        mine = me.children(recursive=True)
        serving, workers = server_procs()
        return {"server": _cpu_s(serving),
                "solver workers": _cpu_s(workers),
                "protocol clients": _cpu_s([p for p in mine if helper is not None
                                            and p.pid == helper.pid]),
                "chromium": _cpu_s([p for p in mine if "chrom" in p.name().lower()]),
                "wall": time.monotonic()}

    out: dict = {"rss_mb": {"base": rss_mb()}, "clients": clients}
    t0 = time.monotonic()
    try:
        if clients == "protocol":
            helper = subprocess.Popen(
                [sys.executable, str(Path(__file__).resolve()), "--run-clients", url,
                 str(sessions - 1), str(verifying), str(mover_period_ms / 1e3)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                cwd=Path(__file__).resolve().parents[1])
            line = helper.stdout.readline()
            if line.strip() != "ready":
                raise RuntimeError(f"the protocol clients did not connect: {line!r}")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            context = browser.new_context(viewport={"width": 1280, "height": 900})
            pages = []
            for _ in range(sessions if clients == "browser" else 1):
                page = context.new_page()
                page.goto(url, wait_until="commit", timeout=left())
                pages.append(page)
            for page in pages:
                page.wait_for_function(_READY, timeout=min(left(), 300_000))
            out["open_s"] = time.monotonic() - t0
            out["rss_mb"]["opened"] = rss_mb()
            measured = pages[-1]
            if helper is not None:  # the other sessions start moving and verifying now
                helper.stdin.write("go\n")
                helper.stdin.flush()
            else:
                for page in pages[:-1]:
                    page.evaluate(_MOVER, mover_period_ms)
                for page in pages[:verifying]:
                    page.get_by_role("button", name="Verify with the full solver").click()
            measured.evaluate(_HOOK)
            handle = measured.locator(".slider-K_A .noUi-handle")
            handle.focus()
            c0 = cpu()
            for i in range(moves):
                n = measured.evaluate("() => window.__bench.done.length")
                handle.press("ArrowRight" if (i // 5) % 2 == 0 else "ArrowLeft")
                measured.wait_for_function(f"() => window.__bench.done.length > {n}",
                                           timeout=min(left(), 60_000))
                measured.wait_for_timeout(150)
            c1 = cpu()
            wall = c1.pop("wall") - c0.pop("wall")
            out["cpu"] = {k: (c1[k] - c0[k]) / wall for k in c1}
            out["round_trip_ms"] = measured.evaluate("() => window.__bench.done")
            out["patch_ms"] = measured.evaluate("() => window.__bench.patch")
            out["rss_mb"]["peak"] = rss_mb()
            # closed tabs, while the room still works: three more pages (a context of
            # their own) press Verify together and drop their connection 50 ms later, as
            # a closing tab does, before any solve (0.3 s at the least) can end (closing
            # the pages through Playwright takes 0.5-0.8 s here): three runs on two
            # processes at most, so one at least waits behind another, and the server must
            # cancel it (a running one is released: it runs, its result is discarded)
            tabs = browser.new_context(viewport={"width": 1280, "height": 900})
            tabs.add_init_script(_KEEP_SOCKETS)
            extra = []
            for _ in range(3):
                page = tabs.new_page()
                page.goto(url, timeout=left())
                page.wait_for_function(_READY, timeout=min(left(), 300_000))
                extra.append(page)
            # the room's peak: its sessions and these three open at once
            out["rss_mb"]["peak"] = max(out["rss_mb"]["peak"], rss_mb())
            # the same instant in every page (one Playwright click after another lets each
            # solve finish before the next is asked for)
            at = time.time() * 1e3 + 3000.0  # an absolute time: the pages share the clock
            for page in extra:
                page.get_by_role("button", name="Verify with the full solver").evaluate(
                    "(el, at) => setTimeout(() => { el.click(); setTimeout(() => "
                    "window.__sockets.forEach(s => s.close()), 50); }, "
                    "Math.max(0, at - Date.now()))", at)
            log_mark = server_log.stat().st_size
            time.sleep(max(0.0, (at - time.time() * 1e3) / 1e3))
            for page in extra:
                page.wait_for_function("() => window.__sockets.every(s => s.readyState > 1)",
                                       timeout=10_000)
            # each closed page's run is cancelled or released within 0.05 s of the server
            # seeing its page go
            closed_at, cancelled, released = time.monotonic(), 0, 0
            while time.monotonic() - closed_at < 10.0:
                left()
                text = server_log.read_text(errors="replace")[log_mark:]
                cancelled = text.count("session closed: queued solve cancelled")
                released = text.count("session closed: running solve released")
                if cancelled + released >= len(extra):
                    break
                time.sleep(0.25)
            out["cancelled"], out["released"] = cancelled, released
            out["rss_mb"]["peak"] = max(out["rss_mb"]["peak"], rss_mb())  # their solves too
            tabs.close()
            if helper is not None:
                helper.stdin.close()  # the protocol clients stop and close their sessions
                out["client_updates"] = helper.stdout.read().strip()
                helper.wait(timeout=60)
            for page in pages:
                if not page.is_closed():
                    page.close()
            browser.close()
    finally:
        if helper is not None:
            if helper.poll() is None:
                helper.kill()
            helper.wait(timeout=60)
            for pipe in (helper.stdin, helper.stdout):
                pipe.close()
    time.sleep(8.0)  # the server frees closed sessions after 5-6 s
    out["rss_mb"]["after"] = rss_mb()
    rt = out["round_trip_ms"]
    out.update(median_ms=percentile(rt, 50), p90_ms=percentile(rt, 90),
               load_average=os.getloadavg())
    return out


def report(figures: dict, sessions: int, verifying: int) -> str:
    paint = [a - b for a, b in zip(figures["round_trip_ms"], figures["patch_ms"], strict=True)]
    rss = figures["rss_mb"]
    per = (rss["peak"] - rss["base"]) / sessions
    others = ("Bokeh protocol clients (one process, nothing painted)"
              if figures["clients"] == "protocol" else "Chromium pages on this machine")
    cpu = ", ".join(f"{k} {v:.2f}" for k, v in figures["cpu"].items())
    return "\n".join([
        f"load average (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in figures['load_average'])}",
        f"{sessions} sessions opened in {figures['open_s']:.1f} s: the measured Chromium page "
        f"and {sessions - 1} {others}; {verifying} pressed Verify; the others move a slider "
        "about once a second",
        f"slider round trip in a session that is not verifying ({len(figures['round_trip_ms'])} "
        f"moves): median {figures['median_ms']:.0f} ms [goal <= 100], p90 "
        f"{figures['p90_ms']:.0f} ms [goal <= 200], max {max(figures['round_trip_ms']):.0f} ms",
        f"  of it, key press -> the server's patch applied in the page: median "
        f"{percentile(figures['patch_ms'], 50):.0f} ms; patch -> painted frame: median "
        f"{percentile(paint, 50):.0f} ms",
        f"cores used over the timed moves (of {os.cpu_count()}): {cpu}",
        f"server memory (with solver workers): {rss['base']:.0f} MB before, "
        f"{rss['opened']:.0f} MB with the sessions open, {rss['peak']:.0f} MB at the peak "
        f"({per:.0f} MB per session), {rss['after']:.0f} MB after closing them",
        f"three pages gone 50 ms after pressing Verify together: solves the server "
        f"cancelled (waiting) {figures['cancelled']}, released (running) "
        f"{figures['released']}",
    ] + ([f"protocol clients: {figures['client_updates']} patches from the server"]
         if figures.get("client_updates") else []))


def main() -> int:
    if len(sys.argv) == 6 and sys.argv[1] == "--run-clients":  # the clients' own process
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        url, n, v, period = sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
        return 0 if run_clients(url, n, v, period) else 1
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=20)
    parser.add_argument("--verifying", type=int, default=4)
    parser.add_argument("--moves", type=int, default=30)
    parser.add_argument("--clients", choices=("protocol", "browser"), default="protocol")
    parser.add_argument("--procs", type=int, default=1, help="server processes (--procs)")
    args = parser.parse_args()
    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "tests" / "app"))
    from conftest import free_port, start_server, stop_server  # the tests' server helpers

    port = free_port()
    proc = start_server(port, log_name="bench-load-server.log", procs=args.procs)
    try:
        figures = load_test(f"http://127.0.0.1:{port}/", proc.pid, proc.log,
                            sessions=args.sessions, verifying=args.verifying,
                            moves=args.moves, clients=args.clients)
    finally:
        stop_server(proc)
    print(report(figures, args.sessions, args.verifying))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
