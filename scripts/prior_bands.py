"""Sample and store the shipped multi-fidelity surrogates' prior quantile bands.

The dashboard draws each output's 5-95 % prior range (``app.evaluator.prior_bands``). For a
multi-fidelity surrogate they are sampled once here, with its linear model at the same 1024
scrambled-Sobol' points the dashboard would use, in two processes, and stored in its
``multifidelity/prior_bands.npz``; ``surrogate build`` does the same for what it builds.

    python scripts/prior_bands.py [NAME ...]
"""

from __future__ import annotations

import sys
import time

from model.uq.multifidelity import prior_band_settings, save_prior_bands
from model.uq.surrogate import surrogate_dir

NAMES = ("corrected", "reference", "boundary-corrected", "boundary-reference")


def main() -> None:
    for name in sys.argv[1:] or NAMES:
        t0 = time.perf_counter()
        path = save_prior_bands(surrogate_dir(name), workers=2, **prior_band_settings())
        print(f"{name}: {path} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
