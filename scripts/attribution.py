"""Fix-by-fix attribution: what each setting of the ``corrected`` preset changes.

    .venv/bin/python scripts/attribution.py run [--n 64] [--store out/attribution]
    .venv/bin/python scripts/attribution.py report [--store out/attribution]

``run`` solves, at the nominal point and at the first ``--n`` points of a scrambled-Sobol'
design over the Table-2 prior (seed 16), the two presets and every one-fix variant: each fix
of :data:`FIXES` switched on alone in ``reference`` and off alone in ``corrected``. The fixes
that only change post-processing (Q19, Q22) reuse the base preset's solution and redo the
record. Every point is one file (``points/NNN.npz``), so the command resumes and any prefix
of the design is a complete paired ensemble (all variants at the same points).

``report`` reads the store and writes ``docs/study/attribution_table.md`` and
``attribution.csv`` (the table of effects, :func:`model.uq.attribution.effects`) and
``docs/study/attribution.npz`` (the headline outputs of every run, from which ``report
--from-npz`` regenerates the table without solving; ``tests/uq/test_attribution.py`` does
so). ``docs/study/attribution.md`` is the discussion of the table, by hand.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from model.uq.attribution import (  # noqa: E402
    FIXES,
    headline,
    report_tables,
    slim,
    variants,
)


def _solve(values: dict, settings):
    """simulate with the ensemble's retry policy; None when the solve fails."""
    from model.errors import CFLError, NoPeriodicConvergenceError, SimulationError
    from model.solver import simulate
    from model.uq.ensemble import CFL_RETRIES, SLOW_CONVERGENCE_PERIODS

    run = settings
    cfl = 0
    while True:
        try:
            return simulate(values, settings=run)
        except CFLError:
            if cfl >= CFL_RETRIES:
                return None
            cfl += 1
            run = dataclasses.replace(run, steps_per_period=2 * run.steps_per_period)
        except NoPeriodicConvergenceError:
            if run.max_periods >= SLOW_CONVERGENCE_PERIODS:
                return None
            run = dataclasses.replace(run, max_periods=SLOW_CONVERGENCE_PERIODS)
        except SimulationError:
            return None


def _point(values: dict) -> dict[str, np.ndarray]:
    """The headline outputs of every variant at one parameter point (NaN where a solve
    failed)."""
    from model.records import sample_record

    out: dict[str, np.ndarray] = {}
    solutions: dict[str, object] = {}
    for name, settings, solve_as in variants():
        if solve_as is None:
            sol = _solve(values, settings)
            solutions[name] = sol
        else:  # a post-processing fix: the solution of the variant named solve_as
            sol = solutions[solve_as]
        if sol is None:
            rec = None
        else:
            rec = sample_record(sol, settings=settings)
        for key, value in headline(rec).items():
            out[f"{name}/{key}"] = value
    return out


def run(store: Path, n: int) -> None:
    from scipy.stats import qmc

    from model.params import bounds, nominal

    (store / "points").mkdir(parents=True, exist_ok=True)
    names = list(bounds())
    lo = np.array([bounds()[k][0] for k in names])
    hi = np.array([bounds()[k][1] for k in names])
    u = qmc.Sobol(d=len(names), scramble=True, seed=16).random(max(n, 1))
    X = lo + (hi - lo) * u
    (store / "design.json").write_text(json.dumps(
        {"names": names, "nominal": [float(nominal()[k]) for k in names],
         "X": X.tolist(), "fixes": {k: v for k, (v, _) in FIXES.items()}}, indent=1))
    todo = [("nominal", dict(nominal()))] + [(f"{k:03d}", dict(zip(names, map(float, X[k]))))
                                            for k in range(n)]
    for label, values in todo:
        path = store / "points" / f"{label}.npz"
        if path.exists():
            continue
        t0 = time.perf_counter()
        arrays = _point(values)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.rename(path)
        print(f"{label}: {time.perf_counter() - t0:.0f} s", flush=True)


def load_store(store: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """The design and the stacked outputs: key -> (1 + n_done, ...) (row 0 nominal)."""
    design = json.loads((store / "design.json").read_text())
    files = [store / "points" / "nominal.npz"]
    k = 0
    while (store / "points" / f"{k:03d}.npz").exists():
        files.append(store / "points" / f"{k:03d}.npz")
        k += 1
    stacks: dict[str, list] = {}
    for f in files:
        with np.load(f) as z:
            for key in z.files:
                stacks.setdefault(key, []).append(z[key])
    data = {key: np.stack(v) for key, v in stacks.items()}
    design["X"] = design["X"][:k]
    return design, data


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("command", choices=("run", "report"))
    ap.add_argument("--n", type=int, default=64, help="design points besides the nominal one")
    ap.add_argument("--store", type=Path, default=ROOT / "out" / "attribution")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "study")
    ap.add_argument("--max-points", type=int, default=None,
                    help="report on the first N design points only (a balanced prefix: 32, 64)")
    ap.add_argument("--from-npz", action="store_true",
                    help="report from docs/study/attribution.npz instead of the store")
    args = ap.parse_args()
    if args.command == "run":
        run(args.store, args.n)
        return 0
    npz = args.docs / "attribution.npz"
    if args.from_npz:
        with np.load(npz, allow_pickle=False) as z:
            design = json.loads(str(z["design"]))
            data = {k: z[k] for k in z.files if k != "design"}
    else:
        design, data = load_store(args.store)
        if args.max_points is not None:
            design["X"] = design["X"][:args.max_points]
            data = {k: v[:1 + args.max_points] for k, v in data.items()}
        data = slim(data)
        np.savez_compressed(npz, design=json.dumps(design), **data)
    md, csv = report_tables(design, data)
    (args.docs / "attribution_table.md").write_text(md)
    (args.docs / "attribution.csv").write_text(csv)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
