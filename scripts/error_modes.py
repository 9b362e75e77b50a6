"""Fit and ship the direct surrogates' error modes (``model/uq/error_modes.py``).

For each shipped surrogate, reads its held-out test store (named in its metadata; built and
resumed by ``python -m model surrogate build``), fits the error modes of the pressure, flow
and WSS groups on all test runs, checks them by a half split (fit on one half of the runs,
the likelihood's calibration ratio on the other, for the MPA pressure waveform at 512 and 64
times with 1 mmHg noise), and writes ``error_modes.npz`` beside ``surrogate.npz``.

    .venv/bin/python scripts/error_modes.py [NAME ...]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from model.uq.error_modes import (
    DEFAULT_COMPONENTS,
    SERIES_GROUPS,
    fit_error_modes,
    group_residuals,
    save_error_modes,
)
from model.uq.surrogate import load_surrogate, surrogate_dir

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("corrected", "reference", "boundary-corrected", "boundary-reference")
SPLIT_SEED = 0


def _series_check(sur, X, y, r_fit, r_check, check, vessel=0, location=0,
                  noise_var=(0.25, 2.0)) -> dict[str, float]:
    """Mean of ``r^T (s^2 + C)^-1 r`` over the check runs against its mean expectation
    ``tr((s^2 + C)^-1 C)``, for one 128-point series; ``s^2 = 0.25`` on the 128-point grid
    is 1 mmHg of noise at 512 times, 2.0 at 64 times."""
    g = sur._groups["pressure"]
    nl, nt = sur.layout["pressure"]["shape"][1:]
    cols = np.arange((vessel * nl + location) * nt, (vessel * nl + location + 1) * nt)
    modes = fit_error_modes(r_fit)
    f = modes.factors(cols)
    rest = np.asarray(modes.rest[cols], dtype=np.float64)
    w = np.exp(np.clip(g.error.basis.evaluate(X[check]) @ g.error.coef, -20.0, 20.0))
    t = (sur.basis.evaluate(X[check]) @ np.asarray(g.coef, dtype=np.float64)
         @ np.asarray(g.modes, dtype=np.float64)[:, cols] + g.offset[cols])
    base = X[check, sur.names.index(g.transform.base)] if g.transform.base else None
    y_sur = g.transform.inverse(t, base)
    slope = g.transform.slope(y_sur, base)
    y_sol = y[check].reshape(len(check), -1)[:, cols]
    out = {}
    for s2, label in zip(noise_var, ("512", "64"), strict=True):
        m, e = [], []
        for i in range(len(check)):
            fo = w[i] * slope[i][None, :] * f
            c = fo.T @ fo + np.diag((w[i] * slope[i]) ** 2 * rest)
            a = np.linalg.inv(s2 * np.eye(nt) + c)
            r = y_sol[i] - y_sur[i]
            m.append(r @ a @ r)
            e.append(np.trace(a @ c))
        out[f"mpa_waveform_{label}_points"] = round(float(np.mean(m) / np.mean(e)), 3)
    return out


def build(name: str) -> None:
    from model.uq.ensemble import load_ensemble

    t0 = time.perf_counter()
    sur = load_surrogate(name, fidelity="direct")
    store = ROOT / "runs" / sur.metadata["designs"]["test"]["store"]
    X, rec, _ = load_ensemble(store, "training", fields=list(SERIES_GROUPS))
    names = json.loads((store / "design.json").read_text())["names"]
    X = X[:, [names.index(k) for k in sur.names]]
    modes, ratios = {}, {}
    rng = np.random.default_rng(SPLIT_SEED)
    perm = rng.permutation(len(X))
    half_a, half_b = perm[: len(X) // 2], perm[len(X) // 2:]
    for group in SERIES_GROUPS:
        r = group_residuals(sur, group, X, rec[group])
        modes[group] = fit_error_modes(r)
        if group == "pressure":
            ratios = _series_check(sur, X, rec[group], r[half_a], r[half_b], half_b)
    info = {"test_store": store.name, "runs": int(len(X)), "components": DEFAULT_COMPONENTS,
            "groups": list(SERIES_GROUPS),
            "half_split_check": {"seed": SPLIT_SEED, "fit_runs": int(len(half_a)),
                                 "check_runs": int(len(half_b)),
                                 "mean_mahalanobis_over_expectation": ratios,
                                 "noise_sd_mmHg": 1.0}}
    path = save_error_modes(surrogate_dir(name), modes, info)
    print(f"{name}: {path} ({path.stat().st_size / 1e6:.2f} MB) from {len(X)} runs of "
          f"{store.name}; half-split check {ratios}; {time.perf_counter() - t0:.0f} s")


def main() -> None:
    for name in sys.argv[1:] or NAMES:
        build(name)


if __name__ == "__main__":
    main()
