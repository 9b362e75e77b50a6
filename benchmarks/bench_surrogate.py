"""Benchmark: one prediction of every output by the shipped surrogates, and their size.

Prints, per shipped surrogate (the accurate ones and the paper-study ones): files on disk
[MB], POD ranks, the time of ``predict`` for all ~79,000 outputs at one point (median of many
calls), with and without the 90 % error band, the load time, and, as the baseline measured in
the same run, the same prediction with the uncompressed per-output PCE (coefficients
``C V^T``, float32), with their ratio; for the accurate surrogates also the build timings
recorded in their metadata. Goals: under 10 ms per prediction, loading under 2 s, all shipped
surrogates under 60 MB. Where a surrogate ships a multi-fidelity part (linear model + PCE of
solver - linear), its prediction of every output (median and worst over random prior
points, where the linear model evaluates its trees anew, at the prior's corner where the
trees are largest, and at the nominal point with its trees kept), of one dashboard view
(one vessel and one tree; alpha moves, which change the trees, and K_A moves, which keep
them) and its load time are printed too, against the direct surrogate measured in the same
run. Before the random points the objects made so far are frozen out of the garbage
collector's generations, as ``python -m app`` does after its start-up (``--no-freeze``:
not; the full collections during the points and their longest pause are printed either
way).

    python benchmarks/bench_surrogate.py [--repeat N] [--no-freeze]
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time

import numpy as np

from model.uq.surrogate import load_surrogate, surrogate_dir

SHIPPED = ("corrected", "reference", "boundary-corrected", "boundary-reference",
           "paper-corrected", "paper-reference")


def _size_mb(preset: str) -> float:
    return sum(f.stat().st_size for f in surrogate_dir(preset).rglob("*") if f.is_file()) / 1e6


def _median_ms(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def _times_ms(fn, repeat: int) -> list[float]:
    """Each of ``repeat`` calls' time, after one warm-up call. [ms]"""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return times


def _full_collections(pauses: list[float]):
    """A gc callback appending each full collection's pause [ms] to ``pauses``."""
    start = [0.0]

    def callback(phase, info):
        if info["generation"] == 2:
            if phase == "start":
                start[0] = time.perf_counter()
            else:
                pauses.append(1e3 * (time.perf_counter() - start[0]))
    return callback


def bench(preset: str, repeat: int, freeze: bool = True) -> None:
    """Time and size one shipped surrogate."""
    t0 = time.perf_counter()
    sur = load_surrogate(preset, fidelity="direct")
    load_s = time.perf_counter() - t0
    size = _size_mb(preset)
    nominal = sur.nominal()
    ours = _median_ms(lambda: sur.predict(nominal), repeat)
    # baseline: the dense per-output PCE, one (P,) x (P, m) product
    dense = np.concatenate(
        [sur._groups[g].coef @ sur._groups[g].modes for g in sur.groups], axis=1
    ).astype(np.float32)
    offset = np.concatenate([sur._groups[g].offset for g in sur.groups])
    x = np.array([[nominal[k] for k in sur.names]])

    def baseline():
        psi = sur.basis.evaluate(x)
        return (psi.astype(np.float32) @ dense)[0] + offset

    base = _median_ms(baseline, max(20, repeat // 10))
    m = dense.shape[1]
    print(f"{preset}: {size:.1f} MB on disk, degree {sur.degree} ({sur.n_terms} terms), "
          f"{m} outputs, {sum(sur.ranks.values())} POD modes {sur.ranks}")
    print(f"  predict all outputs: {ours:.2f} ms (POD surrogate) vs {base:.2f} ms (dense "
          f"PCE, {dense.nbytes / 1e6:.0f} MB of coefficients): ratio {base / ours:.2f}x; "
          f"load {load_s:.2f} s")
    if sur.has_error_model:
        with_error = _median_ms(lambda: sur.predict(nominal, error=True), repeat)
        print(f"  predict with the 90 % error band: {with_error:.2f} ms "
              f"({with_error / ours:.2f}x the prediction alone)")
        build = sur.metadata.get("build", {}).get("timings_s", {})
        if build:
            print("  build (from metadata): " + ", ".join(f"{k} {v:.0f} s"
                                                         for k, v in build.items()))
    try:
        t0 = time.perf_counter()
        mf = load_surrogate(preset, fidelity="multi")
        mf_load = time.perf_counter() - t0
    except FileNotFoundError:
        return
    n_mf = max(10, repeat // 20)
    # new points evaluate the linear model's trees anew (the last few points' trees are
    # kept: a repeated point, or a move of K_A alone, reuses them)
    lo = np.array([mf.bounds[k][0] for k in mf.names])
    hi = np.array([mf.bounds[k][1] for k in mf.names])
    points = iter(lo + np.random.default_rng(2026).random((4 * n_mf + 2, lo.size)) * (hi - lo))
    mf.predict(next(points), error=True)  # the linear model's threads and their scratch
    if freeze:
        gc.collect()
        gc.freeze()
    pauses: list[float] = []
    callback = _full_collections(pauses)
    gc.callbacks.append(callback)
    try:
        fresh = _times_ms(lambda: mf.predict(next(points), error=True), 2 * n_mf)
    finally:
        gc.callbacks.remove(callback)
    # the prior's corner where the trees are largest (alpha, beta at their largest, r_min
    # at its smallest); K_ST moved by a part in 10^9 each time, so the trees are new
    corner = dict(nominal, alpha=mf.bounds["alpha"][1], beta=mf.bounds["beta"][1],
                  r_min=mf.bounds["r_min"][0])
    stiff = iter(corner["K_ST"] * (1.0 + 1e-9 * np.arange(1, 2 * n_mf + 2)))
    at_corner = _times_ms(lambda: mf.predict(dict(corner, K_ST=next(stiff)), error=True),
                          2 * n_mf)
    kept = _median_ms(lambda: mf.predict(nominal, error=True), n_mf)
    direct = _median_ms(lambda: sur.predict(nominal, error=True), repeat)
    view = {}
    for g, spec in mf.layout.items():  # the second vessel or tree, all its outputs
        per = int(np.prod(spec["shape"][1:]))
        view[g] = [(per, 2 * per)]
    alpha = iter(np.linspace(*mf.bounds["alpha"], 2 * n_mf + 1))

    def alpha_move():  # a slider move that changes the trees
        moved = dict(nominal, alpha=next(alpha))
        mf.predict_columns(np.array([moved[k] for k in mf.names]), view, error=True)

    one_view = _times_ms(alpha_move, 2 * n_mf)
    moved = dict(nominal)
    step = iter(np.linspace(0.0, 1.0, 10 * n_mf))

    def k_a_move():  # a slider move that keeps the trees (cached tree admittances)
        lo, hi = mf.bounds["K_A"]
        moved["K_A"] = lo + (hi - lo) * next(step, 0.5)
        mf.predict_columns(np.array([moved[k] for k in mf.names]), view, error=True)

    k_a = _median_ms(k_a_move, n_mf)
    over = sum(t > 10.0 for t in fresh)
    print(f"  multi-fidelity, every output with the band: {statistics.median(fresh):.1f} ms "
          f"median, {np.percentile(fresh, 90):.1f} ms p90, {max(fresh):.1f} ms worst at "
          f"{len(fresh)} random prior points (trees evaluated anew; {over} of them over "
          f"10 ms), {kept:.1f} ms at the nominal point with its trees kept; direct "
          f"{direct:.2f} ms; {len(pauses)} full garbage collections during the random points"
          f"{f' (longest {max(pauses):.1f} ms)' if pauses else ''}, objects "
          f"{'frozen' if freeze else 'not frozen'} before them")
    print(f"  multi-fidelity at the prior's corner of the largest trees (alpha, beta largest, "
          f"r_min smallest): {statistics.median(at_corner):.1f} ms median, "
          f"{max(at_corner):.1f} ms worst of {len(at_corner)}")
    print(f"  multi-fidelity, one view (one vessel, one tree): {statistics.median(one_view):.1f} "
          f"ms median, {max(one_view):.1f} ms worst for alpha moves (trees anew), {k_a:.1f} ms "
          f"for a K_A move (trees kept); load {mf_load:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--no-freeze", action="store_true",
                    help="leave start-up's objects in the garbage collector's generations")
    args = ap.parse_args()
    total = 0.0
    for preset in SHIPPED:
        if (surrogate_dir(preset) / "metadata.json").exists():
            bench(preset, args.repeat, freeze=not args.no_freeze)
            total += _size_mb(preset)
        else:
            print(f"{preset}: not shipped")
    print(f"all shipped surrogates: {total:.1f} MB (goal <= 60 MB)")


if __name__ == "__main__":
    main()
