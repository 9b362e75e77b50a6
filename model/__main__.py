"""``python -m model`` and the ``pulmo`` console script (commands in :mod:`model.cli`)."""

from __future__ import annotations

import os
import sys

#: Commands that run one solve in this process. They get single-threaded BLAS: the solver
#: does not use it in its time loop, and idle OpenBLAS threads spin after each call (a
#: third of the CPU time of a nominal ``simulate`` on two cores). Ensemble workers are
#: single-threaded by Dask; ``study`` keeps threaded BLAS for its least-squares fits.
SINGLE_SOLVE_COMMANDS = ("simulate", "tree", "demo")
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def configure_threads(argv: list[str]) -> None:
    """Default the BLAS/OpenMP pools to one thread for a single-solve command.

    Only effective before numpy is first imported; a value already set is kept."""
    if argv and argv[0] in SINGLE_SOLVE_COMMANDS:
        for var in THREAD_VARIABLES:
            os.environ.setdefault(var, "1")


def run() -> int:
    configure_threads(sys.argv[1:])
    from .cli import main

    return main()


if __name__ == "__main__":
    raise SystemExit(run())
