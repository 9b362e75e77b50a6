"""Fit and ship the direct surrogates' error modes (``model/uq/error_modes.py``).

For each shipped surrogate, reads its held-out test store (named in its metadata; built and
resumed by ``python -m model surrogate build``, which also writes the modes of the surrogates
it builds), fits the error modes of the pressure, flow and WSS groups on all test runs,
checks them by a half split (fit on one half of the runs, the likelihood's calibration ratio
on the other, for the MPA pressure waveform at 512 and 64 times with 1 mmHg noise), and
writes ``error_modes.npz`` beside ``surrogate.npz``.

    .venv/bin/python scripts/error_modes.py [NAME ...]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from model.uq.ensemble import load_ensemble
from model.uq.error_modes import SERIES_GROUPS, build_error_modes
from model.uq.surrogate import load_surrogate, surrogate_dir

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("corrected", "reference", "boundary-corrected", "boundary-reference")


def build(name: str) -> None:
    t0 = time.perf_counter()
    sur = load_surrogate(name, fidelity="direct")
    store = ROOT / "runs" / sur.metadata["designs"]["test"]["store"]
    X, rec, _ = load_ensemble(store, "training", fields=list(SERIES_GROUPS))
    names = json.loads((store / "design.json").read_text())["names"]
    X = X[:, [names.index(k) for k in sur.names]]
    path = build_error_modes(sur, X, rec, surrogate_dir(name), {"test_store": store.name})
    check = load_surrogate(name, fidelity="direct").error_modes_info["half_split_check"]
    print(f"{name}: {path} ({path.stat().st_size / 1e6:.2f} MB) from {len(X)} runs of "
          f"{store.name}; half-split check {check['mean_mahalanobis_over_expectation']}; "
          f"{time.perf_counter() - t0:.0f} s")


def main() -> None:
    for name in sys.argv[1:] or NAMES:
        build(name)


if __name__ == "__main__":
    main()
