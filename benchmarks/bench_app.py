"""Benchmark of the dashboard (not a test): slider-move cost, browser round trip, page load.

Prints three sets of numbers (goals of issue 8 in brackets):

1. **Server-side update** of one slider move [< 50 ms]: setting a slider's value on a
   ``Dashboard`` in this process (surrogate evaluation, the nine plots' data and the readout),
   with the evaluation alone and ``Surrogate.predict`` for comparison.
2. **Browser round trip** [median < 150 ms]: Chromium (Playwright) presses an arrow key on the
   K_A slider of a served dashboard; the time runs from the keydown event to the end of the
   first animation frame after the pressure plot's data source changed (the frame that paints
   the new curve), split at the moment the page applies the server's patch (key -> patch
   applied, patch -> painted frame). The same moves' server-side times are read from the
   served instance.
3. **Page load to first plot**: navigation start to the first frame with the pressure curve.

With the round trip it prints the CPU time of the page's main thread per move (Chrome's
``ThreadTime`` metric), which, unlike wall time, does not grow when other processes take the
cores.

    .venv/bin/python benchmarks/bench_app.py [--moves 40] [--loads 3] [--no-browser]

The browser part needs ``/usr/bin/chromium``. Timings depend on the load of the machine; the
load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
from pathlib import Path

# one BLAS thread, as ``python -m app`` runs the server (set before numpy loads)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking"]

_FIND = """(name) => { for (const d of Bokeh.documents) { const m = d.get_model_by_name(name);
    if (m) return m; } return null; }"""
_READY = f"""() => {{ if (!window.Bokeh || !Bokeh.documents.length) return false;
    const m = ({_FIND})('cds-pressure-current');
    return (!!m && m.data.xs.length > 0) ? performance.now() : false; }}"""
# record keydown -> first frame after the pressure source changes (rAF, then a task after it),
# and keydown -> the change itself (the server's patch applied: ``patch``)
_HOOK = f"""() => {{ window.__bench = {{t0: 0, done: [], patch: []}};
    const src = ({_FIND})('cds-pressure-current');
    src.change.connect(() => {{ const t0 = window.__bench.t0;
        const patch = performance.now() - t0;
        requestAnimationFrame(() => setTimeout(() => {{
            window.__bench.patch.push(patch);
            window.__bench.done.push(performance.now() - t0); }}, 0)); }});
    document.addEventListener('keydown', () => {{ window.__bench.t0 = performance.now(); }},
                              true); }}"""


def stats(ms: list[float]) -> str:
    a = np.asarray(ms)
    return (f"median {np.median(a):7.1f} ms   p90 {np.percentile(a, 90):7.1f} ms   "
            f"min {a.min():6.1f}   max {a.max():7.1f}   (n={a.size})")


def server_side(moves: int) -> None:
    from app.dashboard import Dashboard, get_predictor, get_surrogate

    dash = Dashboard()
    slider = dash._sliders["K_A"]
    values = [slider.start + slider.step * (20 + (i % 10)) for i in range(moves)]
    slider.value = values[-1]  # warm
    times = []
    for v in values:
        t0 = time.perf_counter()
        slider.value = v
        times.append((time.perf_counter() - t0) * 1e3)
    print("1. server-side update per slider move (in process, not served)")
    print(f"   Dashboard slider move:         {stats(times)}")
    point = dash.point()
    fast, sur = get_predictor(dash.model), get_surrogate(dash.model)
    for label, fn in (("FastPredictor.predict:", lambda: fast.predict(point)),
                      ("Surrogate.predict (all):", lambda: sur.predict(point))):
        fn()
        ts = []
        for _ in range(moves):
            t0 = time.perf_counter()
            fn()
            ts.append((time.perf_counter() - t0) * 1e3)
        print(f"   {label:<31}{stats(ts)}")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def browser(moves: int, loads: int) -> None:
    import panel as pn
    from playwright.sync_api import sync_playwright

    from app.dashboard import Dashboard, get_predictor
    from app.verify import QUEUE

    sessions: list[Dashboard] = []

    def app():
        d = Dashboard()
        sessions.append(d)
        return d

    for model in ("reference", "corrected"):
        try:
            get_predictor(model)
        except FileNotFoundError:
            pass
    pn.extension(notifications=False)
    port = free_port()
    server = pn.serve({"/": app}, port=port, address="127.0.0.1", show=False, threaded=True,
                      websocket_origin=[f"127.0.0.1:{port}"])
    url = f"http://127.0.0.1:{port}/"
    try:
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = b.new_page(viewport={"width": 1600, "height": 1000})
            load_ms, wall_ms = [], []
            for _ in range(loads):
                t0 = time.perf_counter()
                page.goto(url)
                t_ready = page.wait_for_function(_READY, timeout=120_000).json_value()
                wall_ms.append((time.perf_counter() - t0) * 1e3)
                # one more frame: the curve is painted
                t_paint = page.evaluate("() => new Promise(r => requestAnimationFrame(() => "
                                        "setTimeout(() => r(performance.now()), 0)))")
                load_ms.append(max(t_ready, t_paint))
            page.evaluate(_HOOK)
            handle = page.locator(".slider-K_A .noUi-handle")
            handle.focus()
            cdp = page.context.new_cdp_session(page)
            cdp.send("Performance.enable")

            def cpu() -> float:  # CPU seconds of the page's main thread
                metrics = cdp.send("Performance.getMetrics")["metrics"]
                return next(m["value"] for m in metrics if m["name"] == "ThreadTime")

            cpu0 = cpu()
            server_before = len(sessions[-1].update_times)
            for i in range(moves):
                n = page.evaluate("() => window.__bench.done.length")
                handle.press("ArrowRight" if (i // 5) % 2 == 0 else "ArrowLeft")
                page.wait_for_function(f"() => window.__bench.done.length > {n}",
                                       timeout=30_000)
                page.wait_for_timeout(120)  # let the page idle between moves
            rt = page.evaluate("() => window.__bench.done")
            patch = page.evaluate("() => window.__bench.patch")
            cpu_ms = (cpu() - cpu0) * 1e3 / moves
            b.close()
        served = [t * 1e3 for t in list(sessions[-1].update_times)[server_before:]]
        print("2. browser round trip, key press on the K_A slider -> pressure curve repainted")
        print(f"   round trip:                    {stats(rt)}")
        print(f"   of it, key -> patch applied:   {stats(patch)}")
        print(f"   of it, patch -> painted frame: {stats(np.subtract(rt, patch))}")
        print(f"   server side of the same moves: {stats(served)}")
        print(f"   page main-thread CPU per move: {cpu_ms:7.1f} ms (includes Playwright's "
              "polling)")
        print("3. page load to first plot (navigation start -> first painted frame)")
        print(f"   in the page:                   {stats(load_ms)}")
        print(f"   wall time incl. goto:          {stats(wall_ms)}")
    finally:
        server.stop()
        QUEUE.shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moves", type=int, default=40)
    parser.add_argument("--loads", type=int, default=3)
    parser.add_argument("--no-browser", action="store_true")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores, "
          f"python {sys.version.split()[0]}")
    server_side(args.moves)
    if not args.no_browser:
        if not Path(CHROMIUM).exists():
            print(f"browser part skipped: {CHROMIUM} is missing")
        else:
            browser(args.moves, args.loads)
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
