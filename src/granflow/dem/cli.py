"""The `granflow dem` commands: inclined-plane and heap campaigns.

Every option is checked as it is parsed (a bad value is a one-line error, exit status 2), and every
set-up against its decks before a run starts. Exit status: 0 when every run is done, 1 when some run
failed (the others are saved; rerun the same command to retry), 128 + the signal's number when the
campaign was stopped by SIGTERM or SIGINT (rerun to resume).

The engine comes from ``--engine`` / ``--binary`` / ``--ranks`` when given, else from the
environment (``GRANFLOW_ENGINE``, ``GRANFLOW_ENGINE_BINARY``, ``GRANFLOW_RANKS``,
``GRANFLOW_LAUNCHER``, ``GRANFLOW_TIMEOUT``), else from the TOML file named by ``--engine-config`` or
``GRANFLOW_CONFIG`` (an ``[engine]`` table), else the defaults (LIGGGHTS, one rank).
"""

from __future__ import annotations

import argparse
import math
import re
import sys

from granflow.dem.errors import Interrupted

#: Exit status of a campaign in which some run failed.
EXIT_FAILED_RUNS = 1


_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _number(text):
    if not _DECIMAL.fullmatch(text.strip()):
        raise argparse.ArgumentTypeError(f"invalid number: {text!r}")
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def positive(text):
    """argparse type: a finite number > 0."""
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return value


def non_negative(text):
    """argparse type: a finite number >= 0."""
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} must be >= 0")
    return value


def count(text):
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be >= 1")
    return value


def angle(text):
    """argparse type: an angle in [0, 90) degrees."""
    value = _number(text)
    if not 0.0 <= value < 90.0:
        raise argparse.ArgumentTypeError(f"{text} is outside [0, 90) degrees")
    return value


def fraction(text):
    """argparse type: a number in (0, 1)."""
    value = _number(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"{text} is outside (0, 1)")
    return value


def coverage(text):
    """argparse type: a base area fraction in (0, 0.54] (random sequential adsorption jams at 0.547)."""
    value = _number(text)
    if not 0.0 < value <= 0.54:
        raise argparse.ArgumentTypeError(f"{text} is outside (0, 0.54]")
    return value


def nonnegative(text):
    """argparse type: a finite number >= 0."""
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} must be >= 0")
    return value


def poisson_ratio(text):
    """argparse type: a Poisson ratio in (0, 0.5)."""
    value = _number(text)
    if not 0.0 < value < 0.5:
        raise argparse.ArgumentTypeError(f"{text} is outside (0, 0.5)")
    return value


#: Defaults of the plane options that only some protocols use (None on the command line: not given).
DEFAULT_RATE = 1.0  # descent [deg/s]
DEFAULT_PRECISION = 0.5  # bisection and converged [deg]

#: The grain options of every `dem` command: option name -> (GrainMaterial field, argparse type, help).
MATERIAL_OPTIONS = {
    "--diameter": ("diameter", positive, "grain diameter, m"),
    "--density": ("density", positive, "grain density, kg/m^3 (glass; the paper gives none)"),
    "--youngs": ("youngs", positive, "Young's modulus, Pa"),
    "--poisson": ("poisson", poisson_ratio, "Poisson ratio, in (0, 0.5)"),
    "--restitution": ("restitution", fraction, "coefficient of restitution, in (0, 1)"),
    "--friction": ("friction", nonnegative, "sliding friction coefficient, >= 0"),
    "--rolling": ("rolling", nonnegative, "rolling friction coefficient, >= 0"),
    "--dt": ("dt", positive, "integration time step, s (1e-5 is about 7 %% of these grains' Rayleigh time; "
             "data/dem/dt-convergence-*.md check 2e-5)"),
}


def material(args):
    """The grain fields of the parsed options, for a set-up (PlaneSetup, HeapSetup)."""
    fields = {name: getattr(args, name) for name, _, _ in MATERIAL_OPTIONS.values()}
    return fields | {"rolling_model": args.rolling_model}


def _profile(args):
    from granflow.dem.engine import EngineProfile

    return EngineProfile.from_config(args.engine_config, engine=args.engine, binary=args.binary, ranks=args.ranks)


def _finish(campaign, rows, table):
    from granflow.dem.campaign import failed_runs

    print(f"{len(rows)} results in {campaign.out_dir / table}")
    failed = getattr(campaign, "failed", [])
    if failed:
        print(f"granflow: {failed_runs(failed)}; their errors are in "
              f"{campaign.out_dir / 'results'}/<key>.error.txt; rerun the same command to retry them",
              file=sys.stderr)
        return EXIT_FAILED_RUNS
    return 0


def _interrupted(exc):
    print(f"granflow: {exc}", file=sys.stderr)
    return 128 + exc.signum


def descent_rate(text):
    """argparse type: a descent rate in (0, 100] deg/s."""
    from granflow.dem.plane import MAX_RATE

    value = _number(text)
    if not 0.0 < value <= MAX_RATE:
        raise argparse.ArgumentTypeError(f"{text} is outside (0, {MAX_RATE:g}] deg/s")
    return value


def cmd_plane(args):
    from granflow.dem.campaign import Campaign
    from granflow.dem.plane import LONGEST_DWELL, PROTOCOL_OPTIONS, PlaneSetup, check_protocol_options

    # An option the chosen protocol does not use is refused, not ignored: the run would not be what was asked.
    check_protocol_options(args.protocol, {n for n in PROTOCOL_OPTIONS if getattr(args, n) is not None},
                           spell=lambda name: "--" + name.replace("_", "-"))
    rate = args.rate if args.rate is not None else DEFAULT_RATE
    precision = args.precision if args.precision is not None else DEFAULT_PRECISION
    max_dwell = args.max_dwell if args.max_dwell is not None else max(PlaneSetup.max_dwell, args.dwell)
    longest = args.longest_dwell if args.longest_dwell is not None else max(LONGEST_DWELL, args.dwell)
    setup = PlaneSetup(length=args.length, width=args.width, base=args.base, base_coverage=args.base_coverage,
                       dwell=args.dwell, max_dwell=max_dwell, flow_angle=args.flow_angle, ke_stop=args.ke_stop,
                       stop_energy=args.stop_energy, **material(args))
    campaign = Campaign(args.out, tuple(args.R), tuple(args.seeds), setup, _profile(args), low=args.low,
                        precision=precision, protocol=args.protocol, longest_dwell=longest, rate=rate)
    campaign.command = getattr(args, "command_line", None)
    try:
        rows = campaign.run(workers=args.workers)
    except Interrupted as exc:
        return _interrupted(exc)
    return _finish(campaign, rows, "stop_angles.csv")


def cmd_heap(args):
    from granflow.dem.campaign import HeapCampaign
    from granflow.dem.heap import HeapSetup

    setup = HeapSetup(width=args.width, flow_time=args.flow_time, feed_length=args.feed_length,
                      geometry=args.geometry, bed_depth=args.bed_depth, wedge_angle=args.wedge_angle,
                      initial_angle=args.initial_angle, exit_height=args.exit_height,
                      freeze_depth=args.freeze_depth, freeze_interval=args.freeze_interval,
                      freeze_line=args.freeze_line if args.freeze_line is not None else HeapSetup.freeze_line,
                      base=args.base, checkpoint_interval=args.checkpoint_interval, **material(args))
    campaign = HeapCampaign(args.out, tuple(args.lengths), tuple(args.rates), tuple(args.seeds), setup,
                            _profile(args))
    campaign.command = getattr(args, "command_line", None)
    try:
        rows = campaign.reanalyse() if args.reanalyse else campaign.run(workers=args.workers)
    except Interrupted as exc:
        return _interrupted(exc)
    return _finish(campaign, rows, "heap.csv")


def _campaign_options(parser_class):
    from granflow.dem.engine import ENGINES
    from granflow.dem.material import GrainMaterial

    parent = parser_class(add_help=False)
    p = parent.add_argument_group("campaign")
    p.add_argument("--seeds", type=count, nargs="+", default=[1], help="seeds, integers >= 1 [1]")
    p.add_argument("--out", required=True, help="campaign folder (rerun to resume)")
    p.add_argument("--workers", type=count, default=1, help="runs at once [%(default)s]")
    g = parent.add_argument_group("grains (defaults: the paper's; recorded in every result table)")
    for option, (name, kind, text) in MATERIAL_OPTIONS.items():
        g.add_argument(option, type=kind, default=getattr(GrainMaterial, name), help=f"{text} [%(default)s]")
    g.add_argument("--rolling-model", default="epsd2", help="rolling friction model; the decks provide epsd2 "
                   "and cdt [%(default)s]")
    e = parent.add_argument_group("engine (default: GRANFLOW_* environment variables, then the config file)")
    e.add_argument("--engine", choices=sorted(ENGINES), help="engine family, recorded in the table's engine "
                   "column [$GRANFLOW_ENGINE, else liggghts]")
    e.add_argument("--binary", help="engine executable [the family's: liggghts, or the lammps wheel's lmp]")
    e.add_argument("--ranks", type=count, help="MPI ranks per run, started by the family's own launcher (LIGGGHTS: "
                   "Open MPI's mpirun; LAMMPS: the wheel's MPICH mpiexec) unless GRANFLOW_LAUNCHER is set [1]")
    e.add_argument("--engine-config", metavar="FILE", help="TOML file with an [engine] table [$GRANFLOW_CONFIG]")
    return parent


def add_dem_parser(subparsers, parents=()):
    """Add `dem plane`, `dem heap` and `dem compare` to a command's subparsers (argparse's add_subparsers object).

    The subcommands' parsers are of the subparsers' parser class; each sets `func` to a callable that
    takes the parsed arguments and returns the exit status.
    """
    dem = subparsers.add_parser("dem", parents=list(parents), help="discrete-element campaigns (LIGGGHTS or LAMMPS)",
                                description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser_class = type(dem)
    campaign = _campaign_options(parser_class)
    dem_sub = dem.add_subparsers(dest="dem_command", required=True, parser_class=parser_class)

    p = dem_sub.add_parser("plane", parents=[campaign], help="stop angle theta_stop(R) on a rough inclined plane")
    p.add_argument("--R", type=positive, nargs="+", required=True, help="nominal thicknesses, in grain diameters")
    p.add_argument("--length", type=positive, default=20.0, help="footprint along the flow, in d [%(default)s]")
    p.add_argument("--width", type=positive, default=10.0, help="footprint across, in d [%(default)s]")
    p.add_argument("--protocol", choices=("converged", "bisection", "descent"), default="converged",
                   help="converged: bisections with the dwell doubled from --dwell until theta_stop moves less "
                   "than --precision (up to --longest-dwell); bisection: one bisection at --dwell (the tables "
                   "shipped before); descent: the paper's, the angle lowered at --rate from --flow-angle "
                   "[%(default)s]")
    p.add_argument("--base", choices=("rsa", "jammed"), default="rsa",
                   help="glued base: rsa, random grains up to --base-coverage; jammed, random grains until "
                   "none fits (coverage about 0.54) [%(default)s]")
    p.add_argument("--base-coverage", type=coverage, default=0.5,
                   help="rsa base: glued area fraction, in (0, 0.54] [%(default)s]")
    p.add_argument("--dwell", type=positive, default=1.0, help="one probe's dwell (converged: the first "
                   "pass's), in s [%(default)s]")
    p.add_argument("--max-dwell", type=positive, help="a decelerating probe's dwells in all, s [max(3, dwell)]")
    p.add_argument("--longest-dwell", type=positive, help="converged: the longest dwell a pass may have, s "
                   "[max(4, dwell)]")
    p.add_argument("--rate", type=descent_rate, help="descent: how fast the angle falls, deg/s, "
                   f"in (0, 100] [{DEFAULT_RATE:g}]")
    p.add_argument("--ke-stop", type=positive, default=1e-4, help="stopped below this kinetic energy per grain "
                   "(what --stop-energy counts), m g d [%(default)s]")
    p.add_argument("--stop-energy", choices=("total", "translational"), default="total",
                   help="the kinetic energy --ke-stop bounds: total, translational plus rotational; translational, "
                   "the rule of the folders shipped before issue 11 (a folder keeps its rule) [%(default)s]")
    p.add_argument("--flow-angle", type=angle, default=30.0, help="angle of the saved flowing state [%(default)s]")
    p.add_argument("--low", type=angle, default=15.0, help="an angle where the layer stops (descent: where it "
                   "gives up) [%(default)s]")
    p.add_argument("--precision", type=positive, help="final bracket width, deg; converged: also the change "
                   "between passes that ends it; not for descent (its bracket is rate x 0.02 s) "
                   f"[{DEFAULT_PRECISION:g}]")
    p.set_defaults(func=cmd_plane)

    p = dem_sub.add_parser("heap", parents=[campaign], help="heap with refill: heap angle and flowing thickness")
    p.add_argument("--lengths", type=positive, nargs="+", default=[45.0], help="box lengths, in d [45]")
    p.add_argument("--rates", type=positive, nargs="+", required=True, help="refill rates Q, in grains/s")
    p.add_argument("--width", type=positive, default=5.0, help="periodic width, in d [%(default)s]")
    p.add_argument("--flow-time", type=positive, default=4.0, help="simulated time after opening, s; a longer one into a folder of "
                   "checkpointed heaps lengthens their runs [%(default)s]")
    p.add_argument("--feed-length", type=positive, default=10.0, help="refill region length, in d [%(default)s]")
    p.add_argument("--geometry", choices=("box", "wedge"), default="box",
                   help="box: the paper's filled box; wedge: an erodible bed over a glued wedge, whose cost "
                   "follows the flowing layer [%(default)s]")
    p.add_argument("--bed-depth", type=positive, default=14.0,
                   help="wedge: smallest vertical depth of the erodible bed, in d [%(default)s]")
    p.add_argument("--wedge-angle", type=angle, default=20.0,
                   help="wedge: inclination of the glued wedge, deg; keep it below theta_stop [%(default)s]")
    p.add_argument("--initial-angle", type=angle, default=28.0,
                   help="wedge: the bed's initial surface, deg; above theta_heap approaches from erosion, "
                   "below it from deposition [%(default)s]")
    p.add_argument("--exit-height", type=positive, default=5.0,
                   help="wedge: initial surface height at the exit, in d [%(default)s]")
    p.add_argument("--freeze-depth", type=non_negative, default=0.0,
                   help="wedge: freeze grains deeper than this (vertically, in d) below the surface, renewed every "
                   "--freeze-interval; at least 8 d; each run's guard checks the flow stays 2 d clear of them; "
                   "0: no freezing [%(default)s]")
    p.add_argument("--freeze-interval", type=positive, default=0.25,
                   help="wedge, with --freeze-depth: how often the frozen set is renewed, s [%(default)s]")
    p.add_argument("--freeze-line", choices=("linear", "bins"), default=None,
                   help="wedge, with --freeze-depth: the freeze line straight between the x bins' centres, or "
                   "flat per bin (as folders from before this option ran) [linear]")
    p.add_argument("--base", choices=("rsa", "sealed"), default="rsa",
                   help="wedge: glued base; rsa, random grains (area fraction 0.5) over a wall under the wedge; sealed, "
                   "the wedge's glued grains laid (overlapping) until no gap a grain passes is left, so the wedge "
                   "needs no wall (cheaper); the floor's stay rsa [%(default)s]")
    p.add_argument("--checkpoint-interval", type=non_negative, default=0.0,
                   help="wedge: run the flow as engine runs of this many simulated s, each writing a restart, so "
                   "that a stopped run's rerun goes on from its last finished one (on the machine that holds the "
                   "run folder); a multiple of the freeze interval, 0.05 s dumps and 0.01 s thermo; 0: one engine "
                   "run [%(default)s]")
    p.add_argument("--reanalyse", action="store_true", help="only analyse the finished runs again from their dumps")
    p.set_defaults(func=cmd_heap)

    p = dem_sub.add_parser("compare", help="cross-engine check: two campaign tables, point by point",
                           description="Per thickness (plane) or heap point: each engine's mean angle over seeds "
                           "and its standard error, the difference B - A, its combined sigma, and whether "
                           "|delta| <= max(0.5 deg, 2 sigma) (granflow.dem.compare). Prints the Markdown table.")
    p.add_argument("a", help="campaign table (stop_angles.csv, heap.csv) or a campaign folder holding one")
    p.add_argument("b", help="the other engine's table or folder, of the same kind")
    p.add_argument("--out", help="also write OUT.csv and OUT.md")
    p.add_argument("--any-setup", action="store_true", help="compare even if the tables' set-ups differ")
    p.add_argument("--across-geometry", action="store_true",
                   help="heap tables: match points by length, width and rate whatever the geometry (reduced "
                   "heap against filled box), agreement within 2 sigma")
    p.add_argument("--across-width", action="store_true",
                   help="heap tables: match points by geometry, length and refill rate per unit width whatever the "
                   "width (W = 5 d against 15 d at the same grains/(s d)), agreement within 2 sigma")
    p.set_defaults(func=cmd_compare)

    p = dem_sub.add_parser("hysteresis", help="the hysteresis test: one heap approached from above and from below",
                           description="Per heap point: the steady angle from a steep start (above) and from a "
                           "shallow one (below), their gap, its combined sigma and the verdict (two angles where "
                           "gap > 2 sigma), beside the model's theta_sed and theta_ero at the points' R "
                           "(granflow.dem.compare.hysteresis_rows). Prints the Markdown table.")
    p.add_argument("above", help="heap table (heap.csv) or campaign folder started steeper than the heap angle")
    p.add_argument("below", help="the same set-up's table or folder started shallower")
    p.add_argument("--out", help="also write OUT.csv and OUT.md")
    p.set_defaults(func=cmd_hysteresis)

    p = dem_sub.add_parser("sweep", help="one knob, several plane campaigns: theta_stop(R) side by side",
                           description="Per thickness: each campaign's mean stop angle over its seeds and its "
                           "standard error, named by the set-up columns in which the campaigns differ, the spread "
                           "of the means and, with --against, the trend per doubling of that knob and the last "
                           "step (granflow.dem.sweep); then each campaign's mean simulated time per run (what it costs). "
                           "Prints the two Markdown tables.")
    p.add_argument("campaigns", nargs="+", help="two or more stop-angle tables (stop_angles.csv) or campaign folders")
    p.add_argument("--against", help="a numeric set-up column that varies (dwell, length, ke_stop, ...): order by "
                   "it and fit theta_stop against its log2")
    p.add_argument("--out", help="also write OUT.csv and OUT.md")
    p.set_defaults(func=cmd_sweep)

    p = dem_sub.add_parser("status", help="where campaign folders stand: runs done, running, stopped, to run, failed",
                           description="Reads each folder's campaign.json, results and run folders (writes "
                           "nothing, never waits on a runner): per folder a summary line and one line per run "
                           "not done, and for a heap folder how many finished runs give a point (usable) and a "
                           "line per one that does not, saying why (never steady, intermittent, the guard, not "
                           "parallel); a running heap run with its engine step, the time it has left at the pace "
                           "of its last finished engine run, and during the flow the grains in its box and their "
                           "change per simulated second (near zero once steady); a running plane run with how long "
                           "it has run, its probes so far and its last logged step. A stopped run (started, no "
                           "runner now) is resumed by rerunning its command: a plane run or a checkpointed heap run "
                           "of the same job, at the same path, goes on after its finished stages (the line says "
                           "how many), a heap run without checkpoints starts again.")
    p.add_argument("folders", nargs="+", help="campaign folders (--out of dem plane / dem heap)")
    p.add_argument("--format", choices=("text", "json"), default="text", help="[%(default)s]")
    p.set_defaults(func=cmd_status)
    return dem


def cmd_status(args):
    import json

    from granflow.dem.campaign import campaign_status, status_text

    # Every readable folder is reported; the ones that are not campaigns are named together at the end
    # (one line, exit 2), so that a mistyped folder does not hide the others' state.
    statuses, bad = [], []
    for folder in args.folders:
        try:
            statuses.append(campaign_status(folder))
        except ValueError as exc:
            bad.append(str(exc))
    if statuses:
        if args.format == "json":
            print(json.dumps(statuses, indent=2))
        else:
            print("\n".join(status_text(s) for s in statuses))
    if bad:
        raise ValueError("; ".join(bad))
    return 0


def cmd_hysteresis(args):
    from granflow.dem import compare
    from granflow.dem.campaign import read_table
    from granflow.parameters import DEFAULT_PARAMETERS

    a, b = compare._table_path(args.above), compare._table_path(args.below)
    rows = compare.hysteresis_rows(read_table(a), read_table(b), params=DEFAULT_PARAMETERS, names=(str(a), str(b)))
    print(compare.hysteresis_markdown(rows), end="")
    if args.out:
        for path in compare.write_hysteresis(rows, args.out):
            print(f"wrote {path}")
    return 0


def cmd_sweep(args):
    from granflow.dem import sweep

    table = sweep.sweep_tables(args.campaigns, against=args.against)
    print(sweep.to_markdown(table), end="")
    if args.out:
        for path in sweep.write_sweep(table, args.out):
            print(f"wrote {path}")
    return 0


def cmd_compare(args):
    from granflow.dem import compare

    rows = compare.compare_tables(args.a, args.b, check_setup=not args.any_setup,
                                  across_geometry=args.across_geometry, across_width=args.across_width)
    print(compare.to_markdown(rows), end="")
    if args.out:
        for path in compare.write_comparison(rows, args.out):
            print(f"wrote {path}")
    return 0
