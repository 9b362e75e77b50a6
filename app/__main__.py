"""``python -m app``: serve the dashboard on the loopback interface.

Options: ``--port`` (default 5006), ``--address`` (default 127.0.0.1), ``--no-show`` (do not
open a browser), ``--workers`` (solver processes of the Verify button at once).
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m app", description="Serve the pulmonary hemodynamics dashboard.")
    parser.add_argument("--port", type=int, default=5006, help="port to listen on (5006)")
    parser.add_argument("--address", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1: this machine only)")
    parser.add_argument("--no-show", action="store_true", help="do not open a browser tab")
    parser.add_argument("--procs", type=int, default=1,
                        help="server processes (default 1; 2 on a 2-core machine serves a "
                             "classroom on both cores: each process has its own sessions and "
                             "its own Verify queue; POSIX only)")
    parser.add_argument("--workers", type=int, default=None,
                        help="full-solver runs at once for the Verify button (default 1, or "
                             "PULMO_VERIFY_WORKERS)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.port <= 0 or args.port > 65535:
        print(f"error: --port must be in 1..65535, got {args.port}", file=sys.stderr)
        return 2
    if args.procs < 1:
        print(f"error: --procs must be at least 1, got {args.procs}", file=sys.stderr)
        return 2
    if args.workers is not None:
        os.environ["PULMO_VERIFY_WORKERS"] = str(max(1, args.workers))
    # One BLAS/OpenMP thread per process: sessions and solver workers run side by side, and
    # on a loaded machine OpenBLAS threads waiting for each other made a 3 ms surrogate
    # evaluation take 70 ms. Set before numpy loads (here and in the spawned workers).
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")

    import panel as pn

    from .dashboard import (
        TITLE,
        Dashboard,
        available_models,
        get_predictor,
        prepare_server,
        warm_classes,
    )
    from .verify import QUEUE, warm_up

    prepare_server()
    pn.extension(notifications=False)
    models = available_models()
    from .dashboard import _prior_bands

    for preset in models:  # load once, and sample the prior bands, before the first page
        get_predictor(preset)
        _prior_bands(preset)
    if models:  # one page built before the first request (and before a --procs fork)
        warm_classes(models[0])
    else:
        print("warning: no surrogate in assets/surrogates/; the page will say so",
              file=sys.stderr)
    # What start-up made (the surrogates, the compiled kernels, one page: ~120,000 objects
    # the collector tracks) lives as long as the server: moved out of the collector's
    # generations, a full collection scans only what came later. Without it, one
    # prediction in about a hundred waited 27-29 ms for a full collection (measured on 2
    # cores; a multi-fidelity prediction takes 5 ms). Before a --procs fork it also keeps
    # those objects' pages shared.
    gc.collect()
    gc.freeze()
    if args.procs == 1:
        QUEUE.submit(warm_up)  # start a solver process now, not on the first Verify
    else:
        # the server forks its processes below: each starts its own solver queue on its
        # first Verify (a process pool must not be inherited through a fork), and each
        # stops when this one does (a server process outliving its parent would keep the
        # port)
        os.register_at_fork(after_in_child=_die_with_parent)

    def stop(signum, frame):
        QUEUE.shutdown()
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, stop)
    # the app's own notices (closed sessions, cancelled solves) on stderr
    import logging

    log = logging.getLogger("app")
    log.setLevel(logging.INFO)
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s"))
    log.addHandler(handler)
    origins = [f"{args.address}:{args.port}", f"localhost:{args.port}",
               f"127.0.0.1:{args.port}"]
    try:
        pn.serve({"/": Dashboard}, port=args.port, address=args.address,
                 show=not args.no_show, title=TITLE, websocket_origin=origins,
                 liveness=True, threaded=False, num_procs=args.procs,
                 # free a closed tab's session within 5-6 s, not Bokeh's default of 15-32 s
                 # (its queued solve is cancelled within 0.05 s of the page closing, see
                 # Dashboard._page_gone); not sooner: a page still loading under a room's
                 # load has no connection yet, and its session would be thrown away and
                 # built again. Bokeh's own keyword names: it swallows unknown ones.
                 check_unused_sessions_milliseconds=1000,
                 unused_session_lifetime_milliseconds=5000)
    except KeyboardInterrupt:
        pass
    finally:
        QUEUE.shutdown()
    return 0


def _die_with_parent() -> None:
    """In a forked server process: SIGTERM when the parent exits (Linux), so that stopping
    the server stops all its processes."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


if __name__ == "__main__":
    raise SystemExit(main())
