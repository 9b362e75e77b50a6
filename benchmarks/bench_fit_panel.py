"""Time to the dashboard fit panel's first answer (MAP + marginals) and to its posterior.

Runs :func:`app.fit.fit` as the panel does: in the dashboard's background queue (a warmed
``spawn`` worker process, :class:`app.verify.SolverQueue`), polling the first-answer file
every 0.1 s. Cases: typed catheter pressures, and the MPA pressure waveform that
``bench_calibrate.py`` makes with the full solver. Not a test (the goal is <= 10 s to the
first answer on 2 cores).

Usage::

    .venv/bin/python benchmarks/bench_fit_panel.py [--case typed|waveform]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=["typed", "waveform"], default="typed")
    args = parser.parse_args()
    from app import fit
    from app.verify import SolverQueue, warm_up

    if args.case == "typed":
        data = fit.measurements_from_values(26, 9, 15)
    else:
        from bench_calibrate import make_data

        tmp = Path(tempfile.mkdtemp())
        path = make_data("waveform", tmp, 3)
        data = fit.measurements_from_upload(path.name, path.read_bytes())
    queue = SolverQueue(1, 2)
    try:
        queue.submit(warm_up).result()
        files = fit.FitFiles.new()
        t0 = time.perf_counter()
        future = queue.submit(fit.fit, data, "corrected", {"pressure": 1.0}, files)
        first = None
        while not future.done():
            if first is None and files.first_answer() is not None:
                first = time.perf_counter() - t0
            time.sleep(0.1)
        result = future.result()
        total = time.perf_counter() - t0
        files.remove()
    finally:
        queue.shutdown()
    d = result["diagnostics"]
    print(f"case {args.case}: first answer (MAP + Laplace marginals) after {first:.1f} s "
          f"(goal <= 10 s); posterior, profiles and the solver check after {total:.1f} s")
    print(f"MCMC (one ensemble, one core): {d['steps']} steps, R-hat max {d['rhat_max']:.3f}, "
          f"ESS min {d['ess_min']:.0f}, converged {d['converged']}")


if __name__ == "__main__":
    main()
