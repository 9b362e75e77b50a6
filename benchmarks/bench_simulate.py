"""Benchmark of one nominal model evaluation (not a test).

Prints, for each preset, the CPU time of the whole ``python -m model simulate`` process
(numba cache warm), the in-process breakdown (tree set-up, time stepping, the history
convolution, output) and the periods used. The convolution share is estimated as the mean
time of a period with tree memory minus that of the reference preset's memory-less first
period (Q9). The reference implementation needs 15.9 CPU-s on this machine type.

    .venv/bin/python benchmarks/bench_simulate.py
"""

from __future__ import annotations

import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REFERENCE_CPU_S = 15.9


def process_cpu(args: list[str]) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "model", *args], check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall


def main() -> None:
    from model.solver import simulate

    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "run.csv")
        process_cpu(["simulate", "--output", out])  # warm the numba cache
        for preset in ("corrected", "reference"):
            runs = [process_cpu(["simulate", "--preset", preset, "--output", out])
                    for _ in range(3)]
            cpu = min(r[0] for r in runs)
            wall = min(r[1] for r in runs)
            simulate(preset=preset)  # in-process numba start-up, so that it is not a tree cost
            sol = simulate(preset=preset)
            t = sol.timings
            per = np.array(t["period_times_s"])
            print(f"[{preset}] whole process: {cpu:.2f} CPU-s ({wall:.2f} s wall), "
                  f"{REFERENCE_CPU_S / cpu:.1f}x faster than the reference's "
                  f"{REFERENCE_CPU_S} CPU-s; goal 1.6 CPU-s")
            print(f"    in process: trees {t['trees_s']:.3f} s, initial state "
                  f"{t['initial_state_s'] * 1e3:.0f} ms ({t['initial_state']}), time stepping "
                  f"{t['time_stepping_s']:.3f} s over {sol.periods} periods "
                  f"({per.mean() * 1e3:.0f} ms/period, {per.mean() / 8192 * 1e6:.1f} us/step), "
                  f"output {t['output_s'] * 1e3:.1f} ms, extrapolations {t['extrapolations']}")
            rest = (cpu - t["trees_s"] - t["initial_state_s"] - t["time_stepping_s"]
                    - t["output_s"])
            print(f"    rest of the process (interpreter, imports, numba start-up, CSV): "
                  f"{rest:.2f} CPU-s")
            if preset == "reference":
                conv = per[1:].mean() - per[0]
                print(f"    history convolution ~{conv * 1e3:.0f} ms/period "
                      f"({conv / per[1:].mean():.0%} of a period with memory)")


if __name__ == "__main__":
    main()
