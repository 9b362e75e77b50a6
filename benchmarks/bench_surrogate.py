"""Benchmark: one prediction of every output by the shipped surrogates, and their size.

Prints, per shipped preset: files on disk [MB], POD ranks, the time of ``predict`` for all
~79,000 outputs at one point (median of many calls) and, as the baseline measured in the same
run, the same prediction with the uncompressed per-output PCE (coefficients ``C V^T``,
float32), with their ratio. Goal (issue 7): under 10 ms per prediction.

    python benchmarks/bench_surrogate.py [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from model.uq.basis import evaluate_basis, to_reference
from model.uq.surrogate import load_surrogate, surrogate_dir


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
    sur = load_surrogate(preset)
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
        psi = evaluate_basis(to_reference(x, sur._lower, sur._upper), sur._alpha)
        return (psi.astype(np.float32) @ dense)[0] + offset

    base = _median_ms(baseline, max(20, repeat // 10))
    m = dense.shape[1]
    print(f"{preset}: {size:.1f} MB on disk, degree {sur.degree} ({sur.n_terms} terms), "
          f"{m} outputs, {sum(sur.ranks.values())} POD modes {sur.ranks}")
    print(f"  predict all outputs: {ours:.2f} ms (POD surrogate) vs {base:.2f} ms (dense "
          f"PCE, {dense.nbytes / 1e6:.0f} MB of coefficients): ratio {base / ours:.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args()
    for preset in ("corrected", "reference"):
        if (surrogate_dir(preset) / "metadata.json").exists():
            bench(preset, args.repeat)
        else:
            print(f"{preset}: not shipped")


if __name__ == "__main__":
    main()
