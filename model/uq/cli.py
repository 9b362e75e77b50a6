"""The ``ensemble`` subcommands of ``python -m model`` (registered by :mod:`model.cli`).

::

    python -m model ensemble run --store DIR --n N [--n-validation M] [--design sobol|lhs|random]
        [--seed S] [--bounds NAME=LO:HI ...] [--preset P] [--inflow NAME|FILE]
        [--workers W | --scheduler tcp://HOST:PORT] [--retry-failed]
    python -m model ensemble status --store DIR [--json]

``run`` checks every input before anything is written (exit 2 on refused input, with a message
naming the culprit) and exits 0 when every planned sample is done, 1 when some failed or are
still pending (re-run the same command to resume, add ``--retry-failed`` to re-run failures).
The LocalCluster is created here, under the ``python -m model`` entry point, which is what
Dask's process-spawning workers need.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..settings import DEFAULT_PRESET, PRESETS
from .sampling import DESIGNS

__all__ = ["register"]


def _seed(text: str) -> int | None:
    if text.lower() == "none":
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed {text!r} must be a non-negative integer or "
                                         "'none'") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"seed {value} must be non-negative")
    return value


def _cmd_run(args: argparse.Namespace) -> int:
    from .ensemble import resolve_evaluate, run_ensemble
    from .sampling import parse_bounds

    bounds = parse_bounds(args.bounds or [])
    evaluate = resolve_evaluate(args.evaluate) if args.evaluate else None
    try:
        report = run_ensemble(
            args.store, args.n, design=args.design, seed=args.seed, bounds=bounds,
            preset=args.preset, inflow=args.inflow, workers=args.workers,
            scheduler=args.scheduler, retry_failed=args.retry_failed, evaluate=evaluate,
            n_validation=args.n_validation, allow_outside_prior=args.allow_outside_prior,
            include_distal=not args.no_distal, dashboard_address=args.dashboard_address,
            progress=not args.quiet)
    except ConnectionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"interrupted: completed samples are kept in {args.store}; re-run the same "
              "command to resume", file=sys.stderr)
        return 130
    return 0 if report.done == report.planned else 1


def _cmd_status(args: argparse.Namespace) -> int:
    from .ensemble import ensemble_status, store_failures
    from .store import EnsembleStore

    status = ensemble_status(args.store)
    if args.json:
        print(json.dumps(status))
        return 0
    spec = EnsembleStore(args.store).read_spec()
    bounds = ", ".join(f"{k}=[{lo:g}, {hi:g}]" for k, (lo, hi) in spec["bounds"].items())
    print(f"store      {args.store}")
    print(f"design     {spec['design']}, seed {spec['seed']}, {spec['n_training']} training + "
          f"{spec['n_validation']} validation samples")
    print(f"model      {spec['evaluate']}, preset {spec['preset']}, inflow {spec['inflow']}")
    print(f"bounds     {bounds}")
    print(f"samples    {status['done']} done, {status['failed']} failed, "
          f"{status['pending']} pending of {status['planned']}")
    failures = store_failures(args.store)
    for sid, note in list(failures.items())[:10]:
        print(f"  failed {sid}: {(note.get('error') or '').splitlines()[:1]}")
    if len(failures) > 10:
        print(f"  ... and {len(failures) - 10} more in {args.store}/failed/")
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    from .study import run_study, write_comparison

    if args.compare:
        counts = write_comparison(args.output)
        for preset, c in counts.items():
            print(f"{preset}: " + ", ".join(f"{n} {k}" for k, n in c.items()))
        return 0
    if args.figures:
        from .study import render_shipped

        written = render_shipped(args.preset, args.output)
        print(f"{len(written)} figure files of {args.preset} in "
              f"{written[0].parent if written else args.output}")
        return 0

    try:
        summary = run_study(args.preset, quick=args.quick, store=args.store,
                            output=args.output, workers=args.workers, scheduler=args.scheduler,
                            ship=args.ship, retry_failed=args.retry_failed,
                            progress=not args.quiet)
    except KeyboardInterrupt:
        print("interrupted: completed runs are kept in the store; re-run the same command to "
              "resume", file=sys.stderr)
        return 130
    status = summary["status"]
    print(f"study {summary['preset']} ({summary['size']}): {status['done']} runs done, "
          f"{status['failed']} failed; degree {summary['degree']} surrogate and "
          f"{len(summary['figures'])} figure files in {summary['output']}")
    return 0


def _cmd_surrogate_build(args: argparse.Namespace) -> int:
    from .accurate import run_build

    try:
        summary = run_build(args.preset, n_train=args.n, n_test=args.n_test,
                            train_store=args.train_store, test_store=args.test_store,
                            output=args.output, workers=args.workers,
                            scheduler=args.scheduler, retry_failed=args.retry_failed,
                            ship=args.ship, progress=not args.quiet,
                            boundary=args.boundary,
                            multifidelity=not args.no_multifidelity,
                            multifidelity_only=args.multifidelity_only)
    except KeyboardInterrupt:
        print("interrupted: completed runs are kept in the stores; re-run the same command "
              "to resume", file=sys.stderr)
        return 130
    mpap = summary["test"].get("mpap", {})
    mf = (summary.get("multifidelity") or {}).get("test", {}).get("mpap", {})
    print(f"surrogate {summary['preset']} in {summary['output']}"
          + (" (shipped)" if summary["shipped"] else "")
          + f"; worst test mPAP error {100 * mpap.get('worst_relative', float('nan')):.1f} %"
          + (f" (multi-fidelity {100 * mf['worst_relative']:.1f} %)" if mf else ""))
    return 0


def _add_cluster_arguments(parser: argparse.ArgumentParser) -> None:
    """``--workers W | --scheduler ADDRESS``: where the ensemble runs."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="W",
                       help="worker processes of a local cluster (default: the cores)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="use a running Dask scheduler, e.g. tcp://HOST:8786")


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from .calibrate import CalibrationError, run_calibration

    say = (lambda _m: None) if args.quiet else (lambda m: print(m, flush=True))
    try:
        result = run_calibration(args.data, args.output, preset=args.preset,
                                 surrogate=args.surrogate, noise_sd=args.noise_sd,
                                 samples=args.samples, seed=args.seed,
                                 verify=not args.no_verify, verify_draws=args.verify_draws,
                                 workers=args.workers, mcmc_seconds=args.mcmc_seconds,
                                 progress=say)
    except CalibrationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name, p in result.parameters.items():
        verdict = p.get("verdict", "")
        print(f"{name:>17}: MAP {p['map']:.4g}, 90 % [{p['q05']:.4g}, {p['q95']:.4g}]"
              + (f", {verdict}" if verdict else ""))
    for k, v in result.verify.items():
        if k.endswith(("_mmHg", "_ml_s", "_dyn_cm2")):
            print(f"verify: {k} = {v:.3g}")
    diag = result.diagnostics
    print(f"MCMC: {diag['steps']} steps x {diag['walkers']} walkers, R-hat max "
          f"{diag['rhat_max']:.3f}, ESS min {diag['ess_min']:.0f}, converged "
          f"{diag['converged']}; {result.timings['total_s']:.1f} s; outputs in {args.output}")
    if not diag["converged"]:
        print("error: the MCMC did not converge (see summary.json diagnostics); the outputs "
              "are written but should not be trusted", file=sys.stderr)
        return 3
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``ensemble``, ``study``, ``surrogate`` and ``calibrate`` commands."""
    c = subparsers.add_parser(
        "calibrate", help="fit the model to measurements: posterior, identifiability, check",
        description="Calibrate the model parameters (and, with a ten-input surrogate, the "
                    "cardiac output and left-atrial pressure) to measurements on the "
                    "surrogate: MAP, MCMC posterior, profile likelihoods, and the full solver "
                    "at the MAP. DATA is the CSV that `simulate --output` writes (any subset "
                    "of rows and value columns) or a JSON of catheter summaries.")
    c.add_argument("--data", required=True, metavar="FILE", help="measurements (.csv or .json)")
    c.add_argument("--preset", choices=PRESETS, default=DEFAULT_PRESET,
                   help="shipped surrogate to use (default: %(default)s)")
    c.add_argument("--surrogate", default=None, metavar="DIR",
                   help="a surrogate directory instead of the shipped one")
    c.add_argument("--noise-sd", nargs="+", default=None, metavar="S|GROUP=S",
                   help="measurement noise sd (mmHg for pressure, mL/s for flow); default: "
                        "estimated with the parameters")
    c.add_argument("--samples", type=int, default=4000, metavar="N",
                   help="posterior samples written (default %(default)s)")
    c.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    c.add_argument("--no-verify", action="store_true", help="skip the full-solver check")
    c.add_argument("--verify-draws", type=int, default=3, metavar="K",
                   help="posterior draws checked by the solver besides the MAP (default 3)")
    c.add_argument("--workers", type=int, default=2, metavar="W",
                   help="processes: independent MCMC ensembles and solver checks (default 2)")
    c.add_argument("--mcmc-seconds", type=float, default=45.0, metavar="T",  # MCMC_SECONDS
                   help="wall-time bound of each MCMC ensemble; a chain stopped by it before "
                        "it converges is reported as not converged (default %(default)s)")
    c.add_argument("--output", required=True, metavar="DIR", help="output directory")
    c.add_argument("--quiet", action="store_true", help="no progress messages")
    c.set_defaults(func=_cmd_calibrate)

    st = subparsers.add_parser(
        "study", help="the paper's UQ study: ensembles, PCEs, figures 2-10, surrogate",
        description="Run or resume the 1900 + 100 run ensembles of a preset, fit PCEs of "
                    "degree 2-4, and write figures 2-10 (PNG + HTML), the comparison table "
                    "and the surrogate.")
    st.add_argument("--preset", choices=PRESETS, default=DEFAULT_PRESET,
                    help="numerical settings preset (default: %(default)s)")
    st.add_argument("--quick", action="store_true",
                    help="small design (64 + 16 runs, degrees 1-2): minutes on 2 cores")
    st.add_argument("--store", default=None, metavar="DIR",
                    help="ensemble store (default runs/PRESET[-quick])")
    st.add_argument("--output", default=None, metavar="DIR",
                    help="figures, table and surrogate (default out/study-PRESET[-quick])")
    _add_cluster_arguments(st)
    st.add_argument("--retry-failed", action="store_true",
                    help="re-run the ensemble samples recorded as failed")
    st.add_argument("--ship", action="store_true",
                    help="copy the surrogate to assets/surrogates/paper-PRESET (full study only)")
    st.add_argument("--quiet", action="store_true", help="no progress bar or messages")
    st.add_argument("--compare", action="store_true",
                    help="only regenerate comparison.md/.csv (every claim of the paper's "
                         "Results, with tolerance and verdict) from the shipped paper-study "
                         "surrogates, into --output (default docs/study); runs nothing")
    st.add_argument("--figures", action="store_true",
                    help="only redraw figures 2-10 of --preset from the shipped data (surrogate, "
                         "Fig. 2 errors, Fig. 10 realisation) into --output (default "
                         "docs/study/PRESET); runs nothing")
    st.set_defaults(func=_cmd_study)

    sg = subparsers.add_parser(
        "surrogate", help="the accurate (shipped) surrogates: build, test, ship",
        description="Accurate surrogates for the dashboard and calibration (not the paper's "
                    "OLS study, see `study`).")
    sgs = sg.add_subparsers(dest="surrogate_command", required=True)
    b = sgs.add_parser(
        "build", help="run/resume training and test ensembles, fit, test, optionally ship",
        description="Run or resume a scrambled-Sobol' training ensemble and an independent "
                    "random test ensemble on Dask, fit the accurate surrogate on the training "
                    "runs only, and measure the stored surrogate on the test runs and over "
                    "the prior (all written to its metadata.json).")
    b.add_argument("--preset", choices=PRESETS, default=DEFAULT_PRESET,
                   help="numerical settings preset (default: %(default)s)")
    b.add_argument("--n", type=int, default=4096, metavar="N",
                   help="training runs (default %(default)s)")
    b.add_argument("--n-test", type=int, default=256, metavar="M",
                   help="test runs (default %(default)s)")
    b.add_argument("--train-store", default=None, metavar="DIR",
                   help="training store (default runs/acc-PRESET-train)")
    b.add_argument("--test-store", default=None, metavar="DIR",
                   help="test store (default runs/acc-PRESET-test)")
    b.add_argument("--output", default=None, metavar="DIR",
                   help="surrogate directory (default out/surrogate-PRESET)")
    _add_cluster_arguments(b)
    b.add_argument("--retry-failed", action="store_true",
                   help="re-run the ensemble samples recorded as failed")
    b.add_argument("--boundary", action="store_true",
                   help="ten inputs: the cardiac output and the mean left-atrial pressure "
                        "vary over their priors too (stores runs/acc10-PRESET-*)")
    b.add_argument("--no-multifidelity", action="store_true",
                   help="fit the direct surrogate only (by default the multi-fidelity one, "
                        "linear model + PCE of solver - linear, is fitted and measured too)")
    b.add_argument("--multifidelity-only", action="store_true",
                   help="keep the shipped direct surrogate and fit only the multi-fidelity "
                        "delta on this command's training runs (e.g. --n 512)")
    b.add_argument("--ship", action="store_true",
                   help="copy the surrogate to assets/surrogates/PRESET (with --boundary: "
                        "assets/surrogates/boundary-PRESET)")
    b.add_argument("--quiet", action="store_true", help="no progress bar or messages")
    b.set_defaults(func=_cmd_surrogate_build)

    p = subparsers.add_parser(
        "ensemble", help="resumable ensembles of full model solves on Dask",
        description="Plan a design, store it, and evaluate it on a Dask cluster; re-running "
                    "the same command resumes.")
    sub = p.add_subparsers(dest="ensemble_command", required=True)

    r = sub.add_parser("run", help="create or resume an ensemble",
                       description="Evaluate the missing samples of an ensemble store.")
    r.add_argument("--store", required=True, metavar="DIR", help="store directory")
    r.add_argument("--n", type=int, required=True, metavar="N", help="training samples (> 0)")
    r.add_argument("--n-validation", type=int, default=0, metavar="M",
                   help="validation samples from an independent random stream (default 0)")
    r.add_argument("--design", choices=DESIGNS, default=DESIGNS[0],
                   help="training design (default: %(default)s)")
    r.add_argument("--seed", type=_seed, default=0, metavar="S",
                   help="root seed of the design, or 'none' for fresh entropy (default 0)")
    r.add_argument("--bounds", nargs="+", action="extend", metavar="NAME=LO:HI",
                   help="sampling bounds of some parameters (others: the Table-2 prior); "
                        "must lie inside the prior unless --allow-outside-prior")
    r.add_argument("--allow-outside-prior", action="store_true",
                   help="accept bounds outside the prior (still physically possible ones)")
    r.add_argument("--preset", choices=PRESETS, default=DEFAULT_PRESET,
                   help="numerical settings preset (default: %(default)s)")
    r.add_argument("--inflow", default="reconstructed",
                   help="MPA inflow: reconstructed (default), generic or a file path")
    _add_cluster_arguments(r)
    r.add_argument("--retry-failed", action="store_true",
                   help="also re-run the samples recorded as failed")
    r.add_argument("--no-distal", action="store_true",
                   help="leave the distal-tree profiles out of the records")
    r.add_argument("--evaluate", default=None, metavar="MODULE:FUNCTION",
                   help="evaluate this module-level params -> record function instead of "
                        "the model (for tests and analytic functions)")
    r.add_argument("--dashboard-address", default=":8787", metavar="[HOST]:PORT",
                   help="local cluster dashboard address (default %(default)s; :0 = any "
                        "free port)")
    r.add_argument("--quiet", action="store_true", help="no progress bar or messages")
    r.set_defaults(func=_cmd_run)

    s = sub.add_parser("status", help="counts of done, failed and pending samples")
    s.add_argument("--store", required=True, metavar="DIR", help="store directory")
    s.add_argument("--json", action="store_true",
                   help='one line: {"planned": .., "done": .., "failed": .., "pending": ..}')
    s.set_defaults(func=_cmd_status)
