"""`granflow flow ...`: the depth-averaged solver from the command line (``granflow continuum`` is an alias).

    granflow flow heap --Q 1 --length 100 --start-angle 35 --out flow-heap
    granflow flow release --slope 22.5 --mass 100 --out flow-release
    granflow flow compare --out flow-compare        # hysteresis and release, two angles vs one
    granflow flow compare --Q 1.76 3.52 7.05 10.57 --out flow-compare --json data/continuum/compare.json
    granflow flow fit-dem --out data/continuum/dem_fit.json

Every run writes its fields (``fields.csv``, ``fields.nc``), the space-time diagrams and profiles of
h and R (``spacetime_profiles.png``) and ``summary.json`` into ``--out``; a progress bar goes to stderr
unless ``--quiet``.
"""

from __future__ import annotations

import io
import pathlib
import shlex

from matplotlib.figure import Figure

from granflow.continuum.closures import ANGLE_MODELS, DEPOSITION_LAWS, SCALINGS, Closure
from granflow.continuum.io import write_bytes


def _closure(args):
    from granflow.cli import _params

    return Closure(params=_params(args), angles=args.angles, theta_star=args.theta_star,
                   erosion_rate=args.erosion_rate,
                   deposition=args.deposition if args.angles == "two" else "linear",
                   deposition_rate=(args.deposition_rate if args.deposition_rate is not None
                                    else (1.0 if args.angles == "two" and args.deposition == "cycles" else args.erosion_rate)),
                   scaling=args.scaling, velocity=args.velocity, exponent=args.exponent)


def _write_outputs(result, out, title):
    from granflow.continuum.figures import fields_figure
    from granflow.continuum.io import write_json

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [result.to_csv(out / "fields.csv"), result.to_netcdf(out / "fields.nc")]
    fig = fields_figure(result, title)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    written.append(write_bytes(buffer.getvalue(), out / "spacetime_profiles.png"))
    summary = {"closure": {k: v for k, v in result.closure.__dict__.items() if k != "params"},
               "params": result.closure.params.to_dict(), "steps": result.steps, "mass_error": result.mass_error(),
               "t_end": float(result.times[-1]), "outflow": float(result.outflow[-1])}
    written.append(write_json(summary, out / "summary.json"))
    return summary, written


def _cmd_heap(args):
    from granflow.continuum.scenarios import fed_heap

    closure = _closure(args)
    res = fed_heap(args.Q, length=args.length, closure=closure, bottom=args.bottom, start_angle=args.start_angle,
                   t_end=args.t_end, dx=args.dx, saves=args.saves, progress=not args.quiet)
    summary, written = _write_outputs(res, args.out, f"fed heap, Q = {args.Q:g}, {closure.label()}")
    lo, hi = 0.25 * args.length, 0.75 * args.length
    print(f"steps {res.steps}, mass error {summary['mass_error']:.1e}, bed angle over [{lo:g}, {hi:g}] d: "
          f"{res.slope_angle((lo, hi), surface=False):.3f} deg, R mid-heap {res.R[-1][len(res.x) // 2]:.3f} d")
    print(f"wrote {len(written)} files into {args.out}/")


def _cmd_release(args):
    from granflow.continuum.scenarios import front_position, released_mass, rolling_mass

    closure = _closure(args)
    res = released_mass(closure=closure, slope=args.slope, mass=args.mass, width=args.width, length=args.length,
                        t_end=args.t_end, dx=args.dx, saves=args.saves, progress=not args.quiet)
    _, written = _write_outputs(res, args.out, f"released mass on {args.slope:g} deg, {closure.label()}")
    m = rolling_mass(res)
    front = front_position(res)[-1]
    print(f"rolling mass {m[0]:.4g} -> {m[-1]:.4g} d^2 (+ {res.outflow[-1]:.4g} left), "
          + (f"front at {front:.4g} d" if front == front else "no rolling layer left (R < 0.1 d everywhere)"))
    print(f"wrote {len(written)} files into {args.out}/")


def _changed_options(args, skip=()):
    """The options of this subcommand that differ from their defaults, as words of a command line. list"""
    words = []
    for action in args.flow_parser._actions:
        if not action.option_strings or action.dest in ("help", *skip):
            continue
        value = getattr(args, action.dest, None)
        if value is None or value == action.default:
            continue
        flag = action.option_strings[0]
        if action.nargs == 0:
            words.append(flag)
        else:
            values = value if isinstance(value, (list, tuple)) else [value]
            words += [flag, *(repr(v) if isinstance(v, float) else str(v) for v in values)]  # repr: every digit
    return words


def _command_line(args):
    """The `granflow flow compare` line that gives these arguments: every option that differs from its
    default, then --out (and --json where given). str"""
    return shlex.join(["granflow", "flow", "compare", *_changed_options(args, ("out", "json")), "--out", str(args.out),
                       *(["--json", str(args.json)] if args.json else [])])


def _steadiness_note(hyst, name, side, i):
    if hyst[f"{name}_{side}_steady"][i]:
        return f"{hyst[f'{name}_{side}'][i]:.2f}"
    return (f"NOT STEADY by t = {hyst[f'{name}_{side}_t_end'][i]:g} (last {hyst[f'{name}_{side}_last_angle'][i]:.2f}, "
            f"drift {hyst[f'{name}_{side}_drift'][i]:.2g} deg, outflow off Q by {hyst[f'{name}_{side}_flux_error'][i]:.1%})")


def _cmd_compare(args):
    from granflow import __version__
    from granflow.continuum.figures import heap_hysteresis, plot_hysteresis, release_comparison, unsteady_points
    from granflow.continuum.io import write_json

    closure = _closure(args)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    json_path = pathlib.Path(args.json) if args.json else out / "compare.json"
    hyst = heap_hysteresis(args.Q, closure, t_end=args.t_end, t_max=args.t_max, angle_tol=args.angle_tol)
    ax = plot_hysteresis(hyst)
    ax.figure.tight_layout()
    ax.figure.savefig(out / "heap_hysteresis.png", dpi=120)
    rel = release_comparison(closure, slope=args.slope)
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    for name, case in rel["cases"].items():
        ax.plot(case["result"].times, case["rolling_mass"], label=name)
    ax.set_xlabel(r"t [$\sqrt{d/g}$]")
    ax.set_ylabel(r"rolling mass $\int R\,dx$ [d$^2$]")
    ax.set_title(f"mass released on a {rel['slope']:.2f} deg slope")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "release.png", dpi=120)
    bad = unsteady_points(hyst)
    numbers = {"made_by": {"command": _command_line(args), "granflow": __version__},
               "closure": {k: v for k, v in closure.__dict__.items() if k != "params"},
               "params": closure.params.to_dict(),
               "hysteresis": {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in hyst.items()},
               "all_steady": not bad,
               "release": {"slope": rel["slope"], **{n: {"final_over_initial": c["final_over_initial"],
                                                        "front_final": float(c["front"][-1]),
                                                        **{k: c[k] for k in ("half_life", "stop_time", "run_out",
                                                                             "outflow")}}
                                                    for n, c in rel["cases"].items()}}}
    write_json(numbers, json_path)
    for i, q in enumerate(hyst["flux"]):
        print(f"Q = {q:.3g}: R_Q = {hyst['R'][i]:.2f}; two angles: from above {_steadiness_note(hyst, 'two', 'above', i)}, "
              f"from below {_steadiness_note(hyst, 'two', 'below', i)} (band {hyst['theta_sed'][i]:.2f}-"
              f"{hyst['theta_ero'][i]:.2f}); one angle {_steadiness_note(hyst, 'single', 'above', i)} / "
              f"{_steadiness_note(hyst, 'single', 'below', i)}")
    rule = hyst["steadiness"]
    total = 4 * len(hyst["flux"])
    print(f"steady: {total - len(bad)} of {total} heap angles (continued by {rule['continued_by']:.0%} of the run, "
          f"the angle stays within {rule['angle_tol_deg']:g} deg and the outflow within {rule['flux_tol']:.0e} of Q; "
          f"checked from t = {rule['t_end']:g}, doubling up to {rule['t_max']:g} sqrt(d/g))"
          + ("" if not bad else "; the others are NaN (null in the JSON)"))
    for name, c in rel["cases"].items():
        print(f"release on {rel['slope']:.2f} deg, {name}: rolling mass (incl. outflow) x{c['final_over_initial']:.3g}, "
              f"half-life {c['half_life']:.4g}, stopped (< 1 %) at {c['stop_time']:.4g} sqrt(d/g), "
              f"run-out {c['run_out']:.4g} d")
    print(f"wrote heap_hysteresis.png, release.png into {out}/ and {json_path}")
    return 1 if bad and args.require_steady else 0


def _cmd_fit_dem(args):
    from granflow import __version__
    from granflow.continuum.dem import fit_dem
    from granflow.continuum.io import write_json

    result = fit_dem(args.data, _closure(args))
    write_json({"made_by": {"command": shlex.join(["granflow", "flow", "fit-dem", *_changed_options(args, ("out",)),
                                                    "--out", str(args.out)]),
                            "granflow": __version__}, **result}, args.out)
    v, w = result["velocity"], result["velocity_at_exponent"]
    print(f"u(R) = u0 R^n (R vertical): u0 = {v['u0']:.3f} +- {v['u0_err']:.3f}, n = {v['exponent']:.3f} +- "
          f"{v['exponent_err']:.3f}; at n = {w['exponent']:g}: u0 = {w['u0']:.4f} +- {w['u0_err']:.4f}")
    for r in result["runs"]:
        print(f"{r['key']}: v_ero = {r['erosion_rate']:.3f} +- {r['erosion_rate_err']:.3f} (chi2/pt {r['chi2_per_point']:.2f})")
    print(f"v_ero = {result['erosion_rate_weighted_mean']:.3f} +- {result['erosion_rate_scaled_err']:.3f} "
          f"(statistical {result['erosion_rate_weighted_err']:.3f} scaled by sqrt(chi2/dof = "
          f"{result['erosion_rate_chi2_per_dof']:.2f}); spread {result['erosion_rate_spread']:.3f}) sqrt(g d); "
          f"wrote {args.out}")


def add_parser(subparsers, parents):
    """Register `flow` (alias `continuum`) and its subcommands (heap, release, compare, fit-dem) on the granflow CLI."""
    from granflow.cli import _Parser, finite

    closure = _Parser(add_help=False)
    g = closure.add_argument_group("continuum closure")
    g.add_argument("--angles", choices=ANGLE_MODELS, default="two", help="two angles or one (BCRE) [%(default)s]")
    g.add_argument("--theta-star", type=finite, help="neutral angle of the single-angle closure, deg")
    g.add_argument("--erosion-rate", type=finite, default=Closure.erosion_rate, help="v_ero, sqrt(g d) [%(default)s]")
    g.add_argument("--deposition", choices=DEPOSITION_LAWS, default="cycles", help="deposition law [%(default)s]")
    g.add_argument("--deposition-rate", type=finite, help="k_dep (cycles, 1) or v_dep (linear, = v_ero)")
    g.add_argument("--scaling", choices=SCALINGS, default="brdg", help="rate scaling with R [%(default)s]")
    g.add_argument("--velocity", type=finite, default=Closure.velocity, help="u0 in u = u0 R^n, sqrt(g d) [%(default)s]")
    g.add_argument("--exponent", type=finite, default=Closure.exponent, help="n in u = u0 R^n [%(default)s]")
    run = _Parser(add_help=False)
    g = run.add_argument_group("run")
    g.add_argument("--out", required=True, help="output folder")
    g.add_argument("--t-end", type=finite, default=2000.0, help="final time, sqrt(d/g) [%(default)s]")
    g.add_argument("--dx", type=finite, default=0.5, help="cell width, d [%(default)s]")
    g.add_argument("--saves", type=int, default=101, help="saved times [%(default)s]")
    g.add_argument("--quiet", action="store_true", help="no progress bar")

    p = subparsers.add_parser("flow", aliases=["continuum"],
                              help="depth-averaged erosion-deposition flows, two angles or one (alias: continuum)")
    sub = p.add_subparsers(dest="continuum_command", required=True, parser_class=_Parser)
    both = [*parents, closure]
    s = sub.add_parser("heap", parents=[*both, run], help="a heap fed at Q from a straight start")
    s.add_argument("--Q", type=finite, required=True, help="feed flux, d sqrt(g d) per unit width")
    s.add_argument("--length", type=finite, default=100.0, help="heap length, d [%(default)s]")
    s.add_argument("--start-angle", type=finite, default=35.0, help="initial bed angle, deg [%(default)s]")
    s.add_argument("--bottom", choices=("edge", "open", "wall"), default="edge", help="bottom boundary [%(default)s]")
    s.set_defaults(func=_cmd_heap)
    s = sub.add_parser("release", parents=[*both, run], help="a mass released on an erodible slope")
    s.add_argument("--slope", type=finite, default=22.5, help="bed angle, deg [%(default)s]")
    s.add_argument("--mass", type=finite, default=100.0, help="released amount, d^2 [%(default)s]")
    s.add_argument("--width", type=finite, default=10.0, help="released length, d [%(default)s]")
    s.add_argument("--length", type=finite, default=200.0, help="slope length, d [%(default)s]")
    s.set_defaults(func=_cmd_release)
    s = sub.add_parser("compare", parents=both, help="hysteresis and released mass: two angles vs one")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--Q", type=finite, nargs="+", default=[0.5, 1.0, 2.0, 4.0], help="feed fluxes")
    s.add_argument("--slope", type=finite, help="release slope, deg [mid-band at R = inf]")
    s.add_argument("--json", help="where the numbers go [OUT/compare.json]")
    s.add_argument("--t-end", type=finite, default=1500.0,
                   help="time at which a heap's angle is first taken, sqrt(d/g) [%(default)s]")
    s.add_argument("--t-max", type=finite, default=12000.0,
                   help="latest such time: a heap not steady by then is reported NaN [%(default)s]")
    s.add_argument("--angle-tol", type=finite, default=0.01,  # figures.STEADY_ANGLE_TOL
                   help="steady: the angle changes by less than this over a further 20 %% of the run, deg [%(default)s]")
    s.add_argument("--require-steady", action="store_true", help="exit 1 if any heap angle is not steady")
    s.set_defaults(func=_cmd_compare, flow_parser=s)
    s = sub.add_parser("fit-dem", parents=both, help="fit u(R) and v_ero to the committed DEM heap runs")
    s.add_argument("--data", default="data", help="data folder holding dem/heap-* [%(default)s]")
    s.add_argument("--out", default="data/continuum/dem_fit.json", help="JSON written [%(default)s]")
    s.set_defaults(func=_cmd_fit_dem, flow_parser=s)
    return p
