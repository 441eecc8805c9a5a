"""The `granflow` command. A user error prints one line and exits with status 2; --traceback shows more."""

from __future__ import annotations

import argparse
import math
import os
import re
import shlex
import sys

import numpy as np

from granflow import __version__
from granflow.angles import KINDS, critical_angles, minimum_thickness, no_solution_reason, regime, Regime
from granflow.cooperativity import ANSATZ_FORMS
from granflow.parameters import DEFAULT_PARAMETERS, ModelParameters
from granflow.dem.errors import DEMError
from granflow.tables import FORMATS, to_text


class UserError(Exception):
    """Something the user can fix; printed as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UserError(message)


#: Most thicknesses one `angles` command tabulates (a --range beyond it is refused).
MAX_GRID_POINTS = 1_000_000
_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _real(text, *, allow_inf):
    """A number from the command line: plain decimals only (no NaN, no '2_5'); inf only where it means something."""
    word = text.strip().lower()
    if word in ("inf", "+inf", "infinity", "+infinity", "-inf", "-infinity"):
        if allow_inf and not word.startswith("-"):
            return math.inf
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number")
    if not _DECIMAL.fullmatch(word):
        raise argparse.ArgumentTypeError(f"{text!r} is not a number" + (" (NaN is refused)" if "nan" in word else ""))
    value = float(word)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is beyond the range of a float")
    return value


def finite(text):
    """argparse type: a finite number."""
    return _real(text, allow_inf=False)


def finite_or_inf(text):
    """argparse type: a finite number, or inf for the large-thickness limit."""
    return _real(text, allow_inf=True)


def _model_options():
    group = _Parser(add_help=False)
    opts = group.add_argument_group("model parameters (defaults: the paper's)")
    friction = opts.add_mutually_exclusive_group()
    friction.add_argument("--mu-eff", type=finite, help=f"effective friction coefficient [{DEFAULT_PARAMETERS.mu_eff:.4f}]")
    friction.add_argument("--friction-angle", type=finite, metavar="DEG", help="arctan(mu_eff) instead, in degrees [20]")
    opts.add_argument("--a", type=finite, default=DEFAULT_PARAMETERS.a, help="collision transfer fraction [%(default)s]")
    opts.add_argument("--phi-sol", type=finite, default=DEFAULT_PARAMETERS.phi_sol, metavar="DEG",
                      help="interface roughness angle [%(default)s]")
    opts.add_argument("--xi", type=finite, default=DEFAULT_PARAMETERS.xi, help="bulk cooperative size [%(default)s]")
    opts.add_argument("--D", type=finite, default=DEFAULT_PARAMETERS.D, help="fractal dimension [%(default)s]")
    opts.add_argument("--ansatz", choices=sorted(ANSATZ_FORMS), default="exponential", help="N_flu(R) form [%(default)s]")
    return group


def _params(args):
    mu = args.mu_eff
    if args.friction_angle is not None:
        if not 0.0 < args.friction_angle < 90.0:
            raise ValueError(f"friction angle = {args.friction_angle:g} is outside its allowed range (0, 90)")
        mu = math.tan(math.radians(args.friction_angle))
    return ModelParameters(
        mu_eff=DEFAULT_PARAMETERS.mu_eff if mu is None else mu,
        a=args.a, phi_sol=args.phi_sol, xi=args.xi, D=args.D, ansatz=args.ansatz,
    )


def _thicknesses(args):
    values = list(args.R or [])
    if args.range:
        start, stop, step = args.range
        if step <= 0:
            raise UserError(f"--range step = {step:g} must be > 0")
        count = math.floor((stop - start) / step + 0.5) + 1 if stop >= start else 0
        if count > MAX_GRID_POINTS:
            raise UserError(f"--range {start:g} {stop:g} {step:g} gives {count} thicknesses, "
                            f"more than MAX_GRID_POINTS = {MAX_GRID_POINTS}; use a larger step")
        values += np.arange(start, stop + 0.5 * step, step).tolist()
    if not values:
        raise UserError("give thicknesses: R values and/or --range START STOP STEP")
    return np.array(values, dtype=float)


def _cmd_reproduce(args):
    from granflow.reproduce import collect, reproduce

    written = reproduce(args.out, collect(args.data, _params(args)))
    print(f"wrote {len(written)} files into {args.out}/")


def _cmd_angles(args):
    params = _params(args)
    r = _thicknesses(args)
    sed, ero = critical_angles(r, params)
    columns = {
        "R": r.tolist(),
        "theta_sed": np.atleast_1d(sed).tolist(),
        "theta_ero": np.atleast_1d(ero).tolist(),
    }
    if np.isnan(sed).any() or np.isnan(ero).any():
        columns["note"] = [
            "; ".join(filter(None, (no_solution_reason(k, x, params) for k in KINDS))) for x in r
        ]
    meta = {"parameters": params.to_dict(), "units": {"R": "grain diameters", "theta": "degrees"},
            "minimum_thickness": {k: minimum_thickness(k, params) for k in KINDS}}
    sys.stdout.write(to_text(columns, args.format, meta))


def _cmd_regime(args):
    params = _params(args)
    codes = np.atleast_1d(regime(args.theta, args.R, params, erodible=not args.non_erodible))
    theta, r = np.broadcast_arrays(np.asarray(args.theta, float), np.asarray(args.R, float))
    columns = {"theta": theta.tolist(), "R": r.tolist(), "regime": [Regime(int(c)).name.lower() for c in codes]}
    sys.stdout.write(to_text(columns, args.format, {"parameters": params.to_dict()}))


def _cmd_grain(args):
    from granflow.dynamics import grain_cycles

    params = _params(args)
    tr = grain_cycles(args.theta, args.R, args.energy, params, max_cycles=args.cycles)
    columns = {"cycle": list(range(len(tr.energies))), "energy": tr.energies.tolist()}
    meta = {"parameters": params.to_dict(), "theta": tr.theta, "R": tr.thickness, "stopped": tr.stopped,
            "stop_cycle": tr.stop_cycle, "barrier": tr.barrier, "gain": tr.gain, "alpha": tr.alpha,
            "limit": tr.limit, "units": {"energy": "m g d"}}
    if args.format == "json":
        sys.stdout.write(to_text(columns, "json", meta))
        return
    sys.stdout.write(to_text(columns, args.format))
    fate = f"stopped at cycle {tr.stop_cycle}" if tr.stopped else f"still moving after {tr.cycles} cycles"
    print(f"# barrier {tr.barrier:.6g}, gain {tr.gain:.6g}, alpha {tr.alpha:.6g}, fixed point {tr.limit:.6g} m g d;"
          f" {fate}", file=sys.stderr)


def _cmd_layer(args):
    from granflow.dynamics import layer_evolution

    params = _params(args)
    h = layer_evolution(args.theta, args.R0, params, erodible=args.substrate == "erodible",
                        max_thickness=args.max_thickness)
    columns = {"step": list(range(len(h.thicknesses))), "R": h.thicknesses.tolist()}
    meta = {"parameters": params.to_dict(), "theta": h.theta, "substrate": args.substrate,
            "state": h.state, "final_R": h.final_thickness}
    if args.format == "json":
        sys.stdout.write(to_text(columns, "json", meta))
        return
    sys.stdout.write(to_text(columns, args.format))
    print(f"# {args.substrate} bed at {h.theta:g} deg: {h.state} at R = {h.final_thickness}", file=sys.stderr)


def _cmd_fit(args):
    from granflow import measurements
    from granflow.fitting import fit

    seen = {}
    for path in args.files:
        key = os.path.realpath(path)
        if key in seen:
            raise UserError(f"{path}: the same file is given twice (also as {seen[key]}); each point would count twice")
        seen[key] = path
    data = None
    for path in args.files:
        part = measurements.load(path)
        data = part if data is None else data + part
    if args.kind:
        data = data.select(args.kind)
    result = fit(data, tuple(args.free), _params(args), bootstrap=args.bootstrap, seed=args.seed)
    columns = {
        "parameter": list(result.names),
        "value": [result.values[n] for n in result.names],
        "std_error": [result.errors[n] for n in result.names],
        "boot_2.5%": [result.bootstrap.get(n, (math.nan, math.nan))[0] for n in result.names],
        "boot_97.5%": [result.bootstrap.get(n, (math.nan, math.nan))[1] for n in result.names],
    }
    meta = {"n_points": result.n_points, "n_excluded": result.n_excluded, "chi2": result.chi2, "dof": result.dof, "reduced_chi2": result.reduced_chi2,
            "p_value": result.p_value, "aic": result.aic, "rms_deg": result.rms,
            "correlation": result.correlation.tolist(), "errors_from": "theta_err" if result.absolute_sigma else "scatter"}
    sys.stdout.write(to_text(columns, args.format, meta))
    if args.format != "json":
        print(f"# {result.n_points} points, chi2/dof = {result.reduced_chi2:.3g}, RMS {result.rms:.3g} deg, "
              f"AIC {result.aic:.4g}", file=sys.stderr)
    if result.n_excluded:
        print(f"# {result.n_excluded} point(s) excluded: the model has no angle there at the best parameters",
              file=sys.stderr)


def _read_ints(text):
    value = finite(text)
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"{text} is not a whole number of layers")
    return int(value)


def build_parser():
    model = _model_options()
    parser = _Parser(prog="granflow", description=__doc__)
    parser.add_argument("--version", action="version", version=f"granflow {__version__}")
    parser.add_argument("--traceback", action="store_true", help="show the full traceback on errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("reproduce", parents=[model], help="regenerate the paper's figures and tables")
    p.add_argument("--out", default="paper-output", help="output folder [%(default)s]")
    p.add_argument("--data", help="folder of DEM results [the repository's data/]")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("angles", parents=[model], help="theta_sed and theta_ero for given thicknesses")
    p.add_argument("R", type=finite_or_inf, nargs="*", help="thicknesses, in grain diameters (inf: the bulk limit)")
    p.add_argument("--range", type=finite, nargs=3, metavar=("START", "STOP", "STEP"), help="a grid of R")
    p.add_argument("--format", choices=FORMATS, default="table")
    p.set_defaults(func=_cmd_angles)

    p = sub.add_parser("regime", parents=[model], help="sedimentation, stationary flow or erosion at (theta, R)")
    p.add_argument("--theta", type=finite, nargs="+", required=True, help="interface angles, in degrees")
    p.add_argument("--R", type=finite_or_inf, nargs="+", required=True, help="thicknesses (one, or one per angle)")
    p.add_argument("--non-erodible", action="store_true", help="glued solid phase (inclined plane): no erosion")
    p.add_argument("--format", choices=FORMATS, default="table")
    p.set_defaults(func=_cmd_regime)

    p = sub.add_parser("grain", parents=[model], help="a grain's energy cycle by cycle (Eq. 5) at (theta, R)")
    p.add_argument("--theta", type=finite, required=True, help="interface angle, in degrees")
    p.add_argument("--R", type=finite, required=True, help="fluid-layer thickness, > 0, in grain diameters")
    p.add_argument("--energy", type=finite, help="initial kinetic energy in m g d [the fixed point]")
    p.add_argument("--cycles", type=int, default=200, help="most cycles [%(default)s]")
    p.add_argument("--format", choices=FORMATS, default="table")
    p.set_defaults(func=_cmd_grain)

    p = sub.add_parser("layer", parents=[model], help="the layer rules at a fixed angle: thinning or thickening")
    p.add_argument("--theta", type=finite, required=True, help="interface angle, in degrees")
    p.add_argument("--R0", type=_read_ints, required=True, help="initial number of flowing layers")
    p.add_argument("--substrate", choices=("erodible", "glued"), default="erodible",
                   help="erodible (heap) or glued (inclined plane, never erodes) [%(default)s]")
    p.add_argument("--max-thickness", type=_read_ints, default=1000, help="erosion is followed up to this R [%(default)s]")
    p.add_argument("--format", choices=FORMATS, default="table")
    p.set_defaults(func=_cmd_layer)

    p = sub.add_parser("fit", parents=[model], help="fit xi and D (or more) to measured critical angles")
    p.add_argument("files", nargs="+", help="measurement files (CSV: theta, R, kind[, theta_err, ...])")
    p.add_argument("--free", nargs="+", default=["xi", "D"], help="parameters to fit [xi D]")
    p.add_argument("--kind", choices=("stop", "heap"), help="use only these points")
    p.add_argument("--bootstrap", type=int, default=0, help="bootstrap refits [0]")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed [0]")
    p.add_argument("--format", choices=FORMATS, default="table")
    p.set_defaults(func=_cmd_fit)

    from granflow.dem.cli import add_dem_parser

    add_dem_parser(sub)
    from granflow.study import add_study_parser

    add_study_parser(sub)
    from granflow.continuum.cli import add_parser as add_continuum_parser
    add_continuum_parser(sub, [model])
    return parser


def _stdout_reader_left():
    """Whether standard output's reader has gone (its pipe broken: poll reports an error on it). If so,
    stdout is pointed at /dev/null, so that Python's own flush at exit does not fail again; a
    BrokenPipeError from any other pipe leaves stdout alone and is an error like any other."""
    import select

    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        broken = any(events & select.POLLERR for _, events in poller.poll(0))
    except (OSError, ValueError, AttributeError):  # no real descriptor behind sys.stdout
        return False
    if broken:
        os.dup2(os.open(os.devnull, os.O_WRONLY), fd)
    return broken


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    # --traceback is honoured anywhere on the line (before "--"), not only before the subcommand
    end = argv.index("--") if "--" in argv else len(argv)
    show_traceback = "--traceback" in argv[:end]
    argv = [a for a in argv[:end] if a != "--traceback"] + argv[end:]
    try:
        args = parser.parse_args(argv)
        args.command_line = shlex.join(["granflow", *argv])  # what campaign folders record
        status = args.func(args)
    except BrokenPipeError as exc:
        if not _stdout_reader_left():
            if show_traceback:
                raise
            print(f"granflow: error: {exc}", file=sys.stderr)
            return 2
        return 141  # the reader left (`granflow ... | head`): 128 + SIGPIPE, as a shell reports it
    except (UserError, ValueError, OSError, DEMError) as exc:
        if show_traceback:
            raise
        print(f"granflow: error: {exc}", file=sys.stderr)
        return 2
    return status or 0


if __name__ == "__main__":
    sys.exit(main())
