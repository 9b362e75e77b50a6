"""Benchmark: PCE fit and Sobol' indices for many outputs, ours against chaospy (not a test).

The paper's macro study in size: 1900 training samples of the 8 Table-2 inputs, degree 4
(495 terms), 20,000 outputs. Measured in one run and printed:

- our ``fit_pce`` plus all first and total indices, for all outputs;
- the same with chaospy (``fit_regression`` on an orthonormal ``generate_expansion``,
  then ``Sens_m`` and ``Sens_t``) on a few outputs, compared per output. chaospy's
  Sobol' functions expand squared polynomials symbolically; in 8 dimensions at degree 4
  ``Sens_m`` alone took 1670 s for 20 outputs on the 2-core development machine, and
  ``Sens_m`` + ``Sens_t`` on 2 outputs had not finished after 44 minutes, so they run only
  when asked (``--chaospy-sobol K``). Without them the fit-only ratio is a lower
  bound of the fit-plus-indices ratio;
- this machine's GEMM rate on the fit's product shape and the fraction of that limit
  our fit reaches (the product costs 2 P n m = 37.6 GFLOP, 18.8 G multiply-adds);
- prediction of all outputs at one point, per 10,000 outputs;
- peak memory (tracemalloc, numpy allocations) of our fit, and of chaospy's fit.

    .venv/bin/python benchmarks/bench_pce.py [--outputs 20000] [--chaospy-fit 200]
        [--chaospy-sobol 0] [--skip-chaospy]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time
import tracemalloc
from collections.abc import Callable

import numpy as np


def best_of(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    """Smallest wall time of ``repeats`` calls, and the last result."""
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def peak_mib(fn: Callable[[], object]) -> float:
    """Peak of traced allocations during ``fn()`` above what was allocated before. [MiB]"""
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return (peak - base) / 2**20


def gemm_rate(p: int, n: int, m: int, repeats: int = 3) -> tuple[float, float]:
    """GFLOP/s of a (p, n) x (n, m) product (output preallocated) and of 4000^3."""
    rng = np.random.default_rng(0)
    a, b = rng.random((p, n)), rng.random((n, m))
    out = np.empty((p, m))
    t_shape, _ = best_of(lambda: np.matmul(a, b, out=out), repeats)
    sq = rng.random((4000, 4000))
    sq_out = np.empty_like(sq)
    t_sq, _ = best_of(lambda: np.matmul(sq, sq, out=sq_out), repeats)
    return 2 * p * n * m / t_shape / 1e9, 2 * 4000**3 / t_sq / 1e9


def synthetic_outputs(u: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """Smooth outputs of the reference inputs u (n, d): random mixtures of 12 features."""
    feats = np.column_stack([
        np.ones(len(u)), *u.T, np.exp(u[:, 3]), np.sin(2 * u[:, 4]) * u[:, 7],
        u[:, 5] * u[:, 6],
    ])
    return feats @ rng.standard_normal((feats.shape[1], m))


def main() -> None:
    # --- Parameters ------------------------------------------------------------------
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1900)
    ap.add_argument("--outputs", type=int, default=20_000)
    ap.add_argument("--degree", type=int, default=4)
    ap.add_argument("--chaospy-fit", type=int, default=200,
                    help="outputs for chaospy.fit_regression")
    ap.add_argument("--chaospy-sobol", type=int, default=0,
                    help="outputs for chaospy.Sens_m/Sens_t (over a minute per output)")
    ap.add_argument("--skip-chaospy", action="store_true")
    ap.add_argument("--seed", type=int, default=20240601)
    args = ap.parse_args()

    import model
    from model.uq import fit_pce, n_terms

    # --- Problem ---------------------------------------------------------------------
    rng = np.random.default_rng(args.seed)
    bounds = model.bounds()
    lo, hi = np.array(list(bounds.values())).T
    n, m, d, p = args.samples, args.outputs, len(bounds), args.degree
    P = n_terms(d, p)
    u = rng.random((n, d))
    x = lo + (hi - lo) * u
    y = synthetic_outputs(u, m, rng)
    x_point = lo + (hi - lo) * rng.random(d)
    print(f"{n} samples x {m} outputs, d = {d}, degree {p} ({P} terms); "
          f"{os.cpu_count()} CPUs; numpy {np.__version__}")
    print(f"Y: {y.nbytes / 2**20:.0f} MiB, coefficients: {P * m * 8 / 2**20:.0f} MiB")

    # --- GEMM limit ------------------------------------------------------------------
    rate_shape, rate_square = gemm_rate(P, n, m)
    flops = 2 * P * n * m
    t_limit = flops / (rate_shape * 1e9)
    print(f"\nGEMM rate: {rate_shape:.1f} GFLOP/s for ({P} x {n}) x ({n} x {m}), "
          f"{rate_square:.1f} GFLOP/s for 4000^3")
    print(f"fit product: {flops / 1e9:.1f} GFLOP ({flops / 2e9:.1f} G multiply-adds) -> "
          f"limit {t_limit:.3f} s at the shape's rate")

    # --- Ours ------------------------------------------------------------------------
    def ours():
        pce = fit_pce(x, y, bounds, p)
        return pce, pce.first_order(), pce.total_order()

    ours()  # warm-up (page faults of the first big allocations, BLAS threads)
    t_ours, (pce, first, total) = best_of(ours, 3)
    t_fit, _ = best_of(lambda: fit_pce(x, y, bounds, p), 3)
    mem_ours = peak_mib(ours)
    print(f"\nours: fit + first + total indices {t_ours:.3f} s (best of 3; fit alone "
          f"{t_fit:.3f} s) = {t_ours / m * 1e6:.1f} us per output")
    print(f"      {t_limit / t_ours:.0%} of the GEMM limit ({t_ours / t_limit:.2f}x the "
          f"product's cost); {flops / t_ours / 1e9:.1f} GFLOP/s effective")
    print(f"      peak traced memory {mem_ours:.0f} MiB (beyond X, Y)")

    # prediction of all outputs at one point
    pce.predict(x_point)
    times = []
    for _ in range(200):
        t0 = time.perf_counter()
        pce.predict(x_point)
        times.append(time.perf_counter() - t0)
    t_pred = statistics.median(times)
    t_design = statistics.median(
        [best_of(lambda: pce.design(x_point), 1)[0] for _ in range(200)])
    print(f"predict at one point: {t_pred * 1e3:.3f} ms for {m} outputs (median of 200; "
          f"min {min(times) * 1e3:.3f} ms) = {t_pred * 1e3 * 1e4 / m:.3f} ms per 10,000 "
          f"outputs; basis evaluation {t_design * 1e6:.0f} us of it")

    # --- chaospy -----------------------------------------------------------------------
    if not args.skip_chaospy:
        import chaospy

        mc, ms = min(args.chaospy_fit, m), min(args.chaospy_sobol, m)
        dist = chaospy.J(*[chaospy.Uniform(a, b) for a, b in zip(lo, hi)])
        t0 = time.perf_counter()
        expansion = chaospy.generate_expansion(p, dist, normed=True)
        t_exp = time.perf_counter() - t0
        t0 = time.perf_counter()
        approx, uhat = chaospy.fit_regression(expansion, x.T, y[:, :mc], retall=1)
        t_cfit = time.perf_counter() - t0
        mem_c = peak_mib(lambda: chaospy.fit_regression(expansion, x.T, y[:, :mc]))
        # same coefficients (chaospy orders its terms differently: match by multi-index)
        ours_row = {tuple(a): i for i, a in enumerate(pce.multi_indices.tolist())}
        rows = []
        for poly in expansion:
            e, c = poly.exponents, np.asarray(poly.coefficients)
            rows.append(ours_row[tuple(int(v) for v in e[np.argmax(e.sum(1) * (c != 0))])])
        diff = np.abs(pce.coefficients[rows, :mc] - uhat).max()
        print(f"\nchaospy: generate_expansion {t_exp:.2f} s; fit_regression on {mc} outputs "
              f"{t_cfit:.2f} s = {t_cfit / mc * 1e3:.1f} ms per output, peak traced memory "
              f"{mem_c:.0f} MiB = {mem_c / mc:.1f} MiB per output; max |coefficient "
              f"difference| {diff:.1e}")
        t_sobol = np.nan
        if ms > 0:
            sub = approx[:ms]
            t0 = time.perf_counter()
            s_first = chaospy.Sens_m(sub, dist)
            s_total = chaospy.Sens_t(sub, dist)
            t_sobol = time.perf_counter() - t0
            dev = max(np.abs(s_first - first[:, :ms]).max(), np.abs(s_total - total[:, :ms]).max())
            print(f"chaospy: Sens_m + Sens_t on {ms} outputs {t_sobol:.1f} s = "
                  f"{t_sobol / ms:.1f} s per output; max |index difference| {dev:.1e}")
        else:
            print("chaospy: Sens_m/Sens_t skipped (--chaospy-sobol K times them on K outputs)")
        per_ours = t_ours / m
        per_fit = t_cfit / mc
        print(f"\nratio per output, fit only: chaospy {per_fit * 1e3:.2f} ms / ours "
              f"{t_fit / m * 1e6:.1f} us = {per_fit / (t_fit / m):.0f}x")
        print(f"ratio per output, chaospy fit only / our fit + indices: "
              f"{per_fit / per_ours:.0f}x (a lower bound of the full ratio)")
        if ms > 0:
            per_c = per_fit + t_sobol / ms
            print(f"ratio per output, fit + first + total: chaospy {per_c:.2f} s / ours "
                  f"{per_ours * 1e6:.1f} us = {per_c / per_ours:.3g}x")

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nprocess peak RSS {rss:.0f} MiB (ru_maxrss; includes Y and the benchmarks' arrays)")


if __name__ == "__main__":
    main()
