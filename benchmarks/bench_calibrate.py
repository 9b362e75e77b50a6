"""Time to result of ``python -m model calibrate`` on solver-made data (not a test).

Makes synthetic data with the full solver at a prior point (MPA pressure waveform, 512
samples, Gaussian noise of 1 mmHg; and catheter summaries), runs the whole command (MAP, MCMC,
profile likelihoods, the solver check) as a subprocess, and prints its wall time against the
60 s goal, the MCMC diagnostics, the verified fit error against the noise, and whether each
true value falls inside its 90 % interval.

Usage::

    .venv/bin/python benchmarks/bench_calibrate.py [--case waveform|summary] [--seed 3]
    .venv/bin/python benchmarks/bench_calibrate.py --coverage 8 [--points 64] [--seed S]

``--coverage N`` instead calibrates (in-process, no solver check) N cases at random prior
points, the MPA pressure waveform at ``--points`` times with 1 mmHg noise, and prints how
many true values fell inside their 90 % posterior intervals and 95 % profile intervals.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TRUTH = {"K_A": 9.0e5, "K_ST": 3.0e5, "K_V": 8.0e5, "alpha": 0.84, "beta": 0.66,
         "lrr_A": 30.0, "lrr_V": 20.0, "r_min": 0.01}


def make_data(case: str, root: Path, seed: int) -> Path:
    from model.solver import simulate

    rng = np.random.default_rng(seed)
    sol = simulate(TRUTH, preset="corrected")
    p = sol.pressure_mmhg[:, 0, 0]
    if case == "summary":
        path = root / "rhc.json"
        noisy = np.array([p.max(), p.min(), p.mean()]) + rng.normal(0, 1.0, 3)
        path.write_text(json.dumps({"MPA": {"systolic_mmHg": noisy[0],
                                            "diastolic_mmHg": noisy[1],
                                            "mean_mmHg": noisy[2]}}))
        return path
    path = root / "mpa.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_in_cycle_s", "vessel_name", "location", "pressure_mmHg"])
        for t, v in zip(sol.time_in_cycle_s, p + rng.normal(0, 1.0, p.size), strict=True):
            w.writerow([f"{t:.10f}", "MPA", "proximal", f"{v:.6f}"])
    return path


def coverage(n_cases: int, points: int, seed: int) -> None:
    from model.solver import simulate
    from model.uq.calibrate import Measurements, Series, calibrate
    from model.uq.surrogate import load_surrogate

    sur = load_surrogate("corrected", fidelity="direct")
    rng = np.random.default_rng(seed)
    hits, prof_hits = [], []
    for case in range(n_cases):
        truth = {k: float(lo + (hi - lo) * rng.random()) for k, (lo, hi) in sur.bounds.items()}
        sol = simulate(truth, preset="corrected")
        stride = len(sol.time_in_cycle_s) // points
        t = sol.time_in_cycle_s[::stride]
        p = sol.pressure_mmhg[::stride, 0, 0] + rng.normal(0.0, 1.0, len(t))
        data = Measurements((Series("pressure", "MPA", "proximal", p, times=t),))
        t0 = time.perf_counter()
        res = calibrate(data, sur, noise_sd={"pressure": 1.0}, seed=case, verify=False)
        inside = {k: res.parameters[k]["q05"] <= v <= res.parameters[k]["q95"]
                  for k, v in truth.items()}
        in_prof = {k: res.parameters[k]["ci95_profile"][0] <= v
                   <= res.parameters[k]["ci95_profile"][1] for k, v in truth.items()}
        hits += list(inside.values())
        prof_hits += list(in_prof.values())
        missed = [k for k, v in inside.items() if not v]
        print(f"case {case}: {time.perf_counter() - t0:.0f} s, 90 % intervals hold "
              f"{sum(inside.values())}/8 (missed {missed}), 95 % profile intervals "
              f"{sum(in_prof.values())}/8, converged {res.diagnostics['converged']} "
              f"({res.diagnostics['steps']} steps, max autocorrelation time "
              f"{max(res.diagnostics['autocorrelation_time']):.0f} steps)", flush=True)
    print(f"{n_cases} cases, {points} points, 1 mmHg noise, seed {seed}: 90 % intervals "
          f"held {sum(hits)}/{len(hits)} ({np.mean(hits):.0%}), 95 % profile intervals "
          f"{sum(prof_hits)}/{len(prof_hits)} ({np.mean(prof_hits):.0%})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=["waveform", "summary"], default="waveform")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--coverage", type=int, default=0, metavar="N")
    parser.add_argument("--points", type=int, default=64)
    args = parser.parse_args()
    if args.coverage:
        coverage(args.coverage, args.points, args.seed)
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        data = make_data(args.case, root, args.seed)
        out = root / "out"
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "model", "calibrate", "--data", str(data),
                               "--noise-sd", "1", "--output", str(out), "--quiet"],
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        print(proc.stdout.strip())
        if proc.returncode not in (0, 3):
            print(proc.stderr.strip())
            raise SystemExit(proc.returncode)
        summary = json.loads((out / "summary.json").read_text())
    diag = summary["diagnostics"]
    print(f"case {args.case}: whole command {wall:.1f} s (goal <= 60 s on 2 cores); "
          f"stages {summary['timings_s']}")
    print(f"MCMC: {diag['steps']} steps, {diag['walkers']} walkers, max tau "
          f"{max(diag['autocorrelation_time']):.0f}, R-hat max {diag['rhat_max']:.3f}, "
          f"ESS min {diag['ess_min']:.0f}, converged {diag['converged']}")
    print(f"verified fit: solver-vs-data RMS {summary['verify'].get('pressure_rms_mmHg')} "
          "mmHg against a noise sd of 1 mmHg")
    inside = {k: v["q05"] <= TRUTH[k] <= v["q95"] for k, v in summary["parameters"].items()
              if k in TRUTH}
    print(f"true value inside the 90 % interval: {sum(inside.values())}/{len(inside)} {inside}")


if __name__ == "__main__":
    main()
