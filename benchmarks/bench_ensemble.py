"""Ensemble throughput with 1 and 2 Dask workers on the real model (not a test).

Runs the same small design (default 4 samples) once on a one-worker and once on a two-worker
LocalCluster, each into a fresh temporary store, and prints: throughput, speed-up, per-sample
wall and CPU time (CPU well below wall means the cores were shared with other work), peak
memory per worker, record size on disk, the throughput after each worker's first sample
(which also loads the numba caches) with the time of a 10,000-run design at that rate, and
the projected wall time of the paper's 2000-run study (1900 training + 100 validation) on
this machine.

Usage::

    .venv/bin/python benchmarks/bench_ensemble.py [--n 4] [--workers 1 2] [--prior]

By default the design is drawn from a box around the nominal point, where every sample
converges, so the timings are of full solves; ``--prior`` uses the whole Table-2 prior (some of
which currently fails the solver's CFL check within a few steps, which would flatter the
throughput).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

#: Box around the nominal point used by default (every sample converges there).
NEAR_NOMINAL = {"K_A": (6.5e5, 7.5e5), "alpha": (0.82, 0.86), "beta": (0.65, 0.69)}

#: Size of the paper's study: 1900 training + 100 validation runs.
STUDY_RUNS = 2000

#: A large design (issue 13's goal: under an hour on two workers).
LONG_DESIGN = 10_000


def _has_distal() -> bool:
    import importlib.util

    return importlib.util.find_spec("model.distal") is not None


def bench(n: int, workers: int, bounds: dict | None, root: Path) -> dict:
    """One configuration: a fresh store, one run, the report as a dict."""
    from model.uq.ensemble import run_ensemble, store_failures

    store = root / f"w{workers}"
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    report = run_ensemble(store, n, seed=0, bounds=bounds, workers=workers,
                          include_distal=_has_distal(), dashboard_address=":0",
                          progress=False)
    total = time.perf_counter() - t0
    sizes = [p.stat().st_size for p in (store / "samples").glob("*.npz")]
    failures = {i: note["error"] for i, note in store_failures(store).items()}
    return {
        "workers": workers,
        "done": report.done,
        "failed": report.failed,
        "failures": failures,
        "startup_s": report.startup_s,
        "run_wall_s": report.wall_s,
        "total_s": total,
        "throughput_per_min": 60.0 * report.evaluated / report.wall_s,
        "sample_wall_s": report.sample_s,
        "sample_cpu_s": report.sample_cpu_s,
        "peak_rss_mib": sorted(v / 2**20 for v in report.worker_peak_rss.values()),
        "record_file_kib": statistics.mean(sizes) / 1024 if sizes else float("nan"),
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=4, help="samples per configuration")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--prior", action="store_true", help="sample the whole prior")
    parser.add_argument("--json", default=None, help="also write the results to this file")
    args = parser.parse_args()
    bounds = None if args.prior else NEAR_NOMINAL
    with tempfile.TemporaryDirectory(prefix="bench_ensemble_") as tmp:
        results = [bench(args.n, w, bounds, Path(tmp)) for w in args.workers]
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    base = results[0]
    print(f"design: {args.n} samples, seed 0, "
          f"{'whole prior' if args.prior else f'near-nominal box {NEAR_NOMINAL}'}; "
          f"cores available: {len(os.sched_getaffinity(0))}")
    for r in results:
        speedup = r["throughput_per_min"] / base["throughput_per_min"]
        cpu = statistics.mean(r["sample_cpu_s"])
        wall = statistics.mean(r["sample_wall_s"])
        print(f"{r['workers']} worker(s): {r['done']} done, {r['failed']} failed; startup "
              f"{r['startup_s']:.1f} s, run {r['run_wall_s']:.1f} s -> "
              f"{r['throughput_per_min']:.1f} samples/min (x{speedup:.2f} vs "
              f"{base['workers']}); per sample wall {wall:.2f} s, CPU {cpu:.2f} s "
              f"(CPU/wall {cpu / wall:.2f}); peak RSS per worker "
              f"{', '.join(f'{m:.0f}' for m in r['peak_rss_mib'])} MiB; record file "
              f"{r['record_file_kib']:.0f} KiB; load average {r['loadavg_before'][0]:.2f} -> "
              f"{r['loadavg_after'][0]:.2f}")
        later = r["sample_wall_s"][r["workers"]:]
        if later:
            # each worker's first sample also loads the numba caches (about 1 s)
            steady = 60.0 * r["workers"] / statistics.mean(later)
            print(f"  after each worker's first sample: {statistics.mean(later):.3f} s wall per "
                  f"sample -> {steady:.1f} samples/min on {r['workers']} worker(s); a "
                  f"{LONG_DESIGN}-run design would take {LONG_DESIGN / steady:.0f} min")
        for i, error in r["failures"].items():
            print(f"  sample {i} failed: {error[:160]}")
    best = max(results, key=lambda r: r["throughput_per_min"])
    hours = STUDY_RUNS / best["throughput_per_min"] / 60.0
    cpu_hours = STUDY_RUNS * statistics.mean(best["sample_cpu_s"]) / 3600.0
    print(f"projected {STUDY_RUNS}-run study with {best['workers']} worker(s): {hours:.2f} h "
          f"wall at the measured throughput; {cpu_hours:.2f} CPU-hours, i.e. "
          f"{cpu_hours / len(os.sched_getaffinity(0)):.2f} h on "
          f"{len(os.sched_getaffinity(0))} uncontended cores")


if __name__ == "__main__":
    main()
