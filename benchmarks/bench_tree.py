"""Benchmark of one structured-tree grand admittance (not a test).

Prints, for each preset, the median wall and CPU time of ``grand_admittance`` at the
nominal parameters (all 4097 harmonics, numba cache warm, after a warm-up call), the
number of distinct (n, m) nodes and the cost per (node, harmonic). A clean-room numba port
of the reference needed 3-4 s for the 8 trees of a run (numerics §11.1), ~0.4 s per tree.

    .venv/bin/python benchmarks/bench_tree.py [ROOT_RADIUS_CM ...]
"""

from __future__ import annotations

import statistics
import sys
import time


def main(radii: list[float]) -> None:
    from model import preset, validate
    from model.structured_tree import grand_admittance, tree_nodes

    point = validate({})
    for radius in radii:
        nodes = tree_nodes(radius, point.alpha, point.beta, point.r_min)
        print(f"root radius {radius} cm: {nodes.count} distinct (n, m) nodes, "
              f"max n = {nodes.max_n}, max m = {nodes.max_m}")
        for name in ("reference", "corrected"):
            settings = preset(name)
            omega, _ = grand_admittance(radius, point, settings)  # warm-up (cache, tables)
            walls, cpus = [], []
            for _ in range(15):
                w0, c0 = time.perf_counter(), time.process_time()
                grand_admittance(radius, point, settings)
                walls.append(time.perf_counter() - w0)
                cpus.append(time.process_time() - c0)
            wall, cpu = statistics.median(walls), statistics.median(cpus)
            per = cpu / (nodes.count * (omega.size - 1)) * 1e9
            print(f"  {name:9s} ({settings.womersley:6s}): {wall * 1e3:6.1f} ms wall, "
                  f"{cpu * 1e3:6.1f} ms CPU per grand admittance (median of 15; min "
                  f"{min(walls) * 1e3:.1f} ms), {per:.0f} ns CPU per node and harmonic")


if __name__ == "__main__":
    main([float(a) for a in sys.argv[1:]] or [0.829])
