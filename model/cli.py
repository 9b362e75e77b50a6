"""Command-line interface: ``python -m model`` and the ``pulmo`` console script.

Every subcommand validates its parameters before any work starts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import params as _params
from .settings import DEFAULT_PRESET, PRESETS


def _add_param_args(p: argparse.ArgumentParser, boundary: bool = False) -> None:
    names = ", ".join(f"{s.name} [{s.lower:g}, {s.upper:g}]" for s in _params.PARAMETERS)
    if boundary:
        from .boundary import BOUNDARY_SPECS

        names += "; boundary inputs (default: the waveforms as loaded): " + ", ".join(
            f"{s.name} [{s.lower:g}, {s.upper:g}] {s.unit}" for s in BOUNDARY_SPECS.values())
    p.add_argument("assignments", nargs="*", metavar="NAME=VALUE",
                   help=f"parameter values (others nominal): {names}")
    p.add_argument("--preset", choices=PRESETS, default=DEFAULT_PRESET,
                   help="numerical settings preset (default: %(default)s)")
    p.add_argument("--allow-outside-prior", action="store_true",
                   help="accept parameter values outside the Table-2 prior")


def _validated(args, network=None, boundary: bool = False):
    from . import boundary as _boundary
    from .io import load_network
    from .settings import preset

    settings = preset(args.preset)
    net = network or load_network(settings.network)
    extra = _boundary.BOUNDARY_NAMES if boundary else ()
    values = _params.parse_assignments(args.assignments, extra=extra)
    values, given = _boundary.split_boundary(values)
    point = _params.validate(values, allow_outside_prior=args.allow_outside_prior,
                             min_root_radius=net.min_tree_root_radius())
    if not boundary:
        return point, settings, net
    inputs = _boundary.validate_boundary(given, allow_outside_prior=args.allow_outside_prior)
    return point, settings, net, inputs


def _cmd_tree(args) -> int:
    import numpy as np

    from .structured_tree import grand_admittance

    point, settings, _ = _validated(args)
    if not (args.root_radius > 0 and np.isfinite(args.root_radius)):
        raise _params.ParameterError(f"--root-radius = {args.root_radius!r} must be positive")
    if point.r_min >= args.root_radius:
        raise _params.ParameterError(
            f"parameter r_min = {point.r_min:g} cm must be below --root-radius "
            f"{args.root_radius:g} cm")
    omega, Y = grand_admittance(args.root_radius, point, settings)
    k = np.arange(omega.size)
    cols = [k, omega]
    for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)):
        cols += [Y[:, i, j].real, Y[:, i, j].imag]
    table = np.column_stack(cols)
    header = "k,omega_rad_s,Y11_re,Y11_im,Y12_re,Y12_im,Y21_re,Y21_im,Y22_re,Y22_im"
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    fmt = ["%d"] + ["%.17e"] * 9
    np.savetxt(out, table, delimiter=",", header=header, comments="", fmt=fmt)
    print(f"wrote {out}: {omega.size} harmonics, Y in cm^3/s per dyn/cm^2")
    return 0


def _cmd_simulate(args) -> int:
    point, settings, net, inputs = _validated(args, boundary=True)
    import warnings

    from . import io as _io
    from .solver import simulate

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", _io.WaveformResampled)
        result = simulate(point, settings=settings, inflow=args.inflow, la=args.la,
                          allow_outside_prior=args.allow_outside_prior,
                          **inputs.as_dict())
    for w in caught:
        print(f"note: {w.message}", file=sys.stderr)
    if args.output:
        _io.write_simulation_csv(result, args.output)
        print(f"wrote {args.output}")
    if args.output_dir:
        _io.write_output_dir(result, args.output_dir)
        print(f"wrote {args.output_dir}")
    print(result.summary())
    return 0


def _cmd_demo(args) -> int:
    """The main job until the dashboard exists: a nominal simulation, summarised."""
    from .solver import simulate
    from .structured_tree import grand_admittance

    sol = simulate(preset=args.preset)
    net = sol.network
    print(f"nominal simulation, preset {args.preset} (network: {net.source})")
    print(sol.summary())
    cs = sol.cyclic_stretch_percent()
    wss = sol.wall_shear_stress()
    print(f"{'vessel':8s} {'p sys/dia/mean [mmHg]':>22s} {'mean flow [mL/s]':>17s} "
          f"{'CS [%]':>7s} {'mean WSS [dyn/cm^2]':>20s}")
    for v, name in enumerate(net.names):
        p = sol.pressure_mmhg[:, 1, v]
        print(f"{name:8s} {p.max():8.1f} {p.min():6.1f} {p.mean():6.1f} "
              f"{sol.blood_flow_ml_s[:, 1, v].mean():17.2f} {cs[1, v]:7.2f} "
              f"{wss[:, 1, v].mean():20.2f}")
    for a in net.terminal_arteries:
        _, Y = grand_admittance(float(net.radius[a]), sol.params, sol.settings)
        print(f"structured tree at {net.names[a]:7s} (root radius {net.radius[a]:.3f} cm): "
              f"resistance {1.0 / Y[0, 0, 0].real:8.1f} dyn s/cm^5")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pulmo",
        description="Multiscale pulmonary arterial and venous hemodynamics with uncertainty "
                    "quantification (Colebank & Chesler).")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("tree", help="grand admittance of one structured tree, per harmonic")
    p.add_argument("--root-radius", type=float, required=True, help="root radius [cm]")
    p.add_argument("--output", required=True, help="CSV file to write")
    _add_param_args(p)
    p.set_defaults(func=_cmd_tree)

    p = sub.add_parser("simulate", help="run the full multiscale model")
    _add_param_args(p, boundary=True)
    p.add_argument("--inflow", default="reconstructed",
                   help="MPA inflow: reconstructed (default), generic or a file path")
    p.add_argument("--la", default=None, help="left-atrial pressure file (default: shipped)")
    p.add_argument("--output", default=None, help="CSV of the last cycle (512 samples)")
    p.add_argument("--output-dir", default=None, help="directory for all output files")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("demo", help="nominal simulation with a summary (main job for now)")
    p.add_argument("--preset", choices=PRESETS, default=DEFAULT_PRESET)
    p.set_defaults(func=_cmd_demo)

    try:
        from .uq import cli as _uqcli
    except ImportError:
        _uqcli = None
    if _uqcli is not None:
        _uqcli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except _params.ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
