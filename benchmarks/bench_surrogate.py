"""Benchmark: one prediction of every output by the shipped surrogates, and their size.

Prints, per shipped surrogate (the accurate ones and the paper-study ones): files on disk
[MB], POD ranks, the time of ``predict`` for all ~79,000 outputs at one point (median of many
calls), with and without the 90 % error band, the load time, and, as the baseline measured in
the same run, the same prediction with the uncompressed per-output PCE (coefficients
``C V^T``, float32), with their ratio; for the accurate surrogates also the build timings
recorded in their metadata. Goals: under 10 ms per prediction, loading under 2 s, all shipped
surrogates under 60 MB.

    python benchmarks/bench_surrogate.py [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from model.uq.surrogate import load_surrogate, surrogate_dir

SHIPPED = ("corrected", "reference", "paper-corrected", "paper-reference")


def _median_ms(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def bench(preset: str, repeat: int) -> None:
    """Time and size one shipped surrogate."""
    t0 = time.perf_counter()
    sur = load_surrogate(preset)
    load_s = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in surrogate_dir(preset).iterdir()) / 1e6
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args()
    total = 0.0
    for preset in SHIPPED:
        if (surrogate_dir(preset) / "metadata.json").exists():
            bench(preset, args.repeat)
            total += sum(f.stat().st_size for f in surrogate_dir(preset).iterdir()) / 1e6
        else:
            print(f"{preset}: not shipped")
    print(f"all shipped surrogates: {total:.1f} MB (goal <= 60 MB)")


if __name__ == "__main__":
    main()
