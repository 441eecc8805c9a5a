"""The confrontation of the model with data, in three layers.

(a) Adapters turn the DEM campaigns' tables into :class:`~granflow.measurements.Measurements`
    (:func:`plane_measurements`, :func:`heap_measurements`).
(b) :func:`confront` fits xi and D to each dataset and their joint set, compares models and weighs the
    paper's claims; it returns a :class:`Confrontation`, which holds the parameters it used, the fits,
    the residuals, the comparisons and the claims (as lmfit's ``ModelResult`` holds a fit).
(c) :func:`render_markdown` (also ``Confrontation.markdown()``) writes the report from a
    Confrontation alone; it computes nothing new.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from granflow import measurements
from granflow.angles import large_thickness_limits
from granflow.fitting import FitError, compare_ansatz, fit, fit_constant_angles, model_angles
from granflow.dem.analysis import GUARD_MIN, INTERMITTENT_CV, INTERMITTENT_STALLED, PARALLEL_SIGMAS
from granflow.parameters import DEFAULT_PARAMETERS
from granflow.units import vertical_thickness

#: Thicknesses at which the published stop law is sampled for fitting. [d]
LAW_THICKNESSES = np.array([1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0])

#: The paper's parameter set (Soulard et al., Fig. 3 caption: mu_eff = tan 20 deg, a = 0.5,
#: phi_sol = 23.4 deg at the lower edge of its band, xi = 4.7, D = 0.94, exponential N_flu).
PAPER_PARAMETERS = DEFAULT_PARAMETERS

#: Name of the joint fit of the DEM plane and heap points.
JOINT = "DEM plane + heap (joint)"
#: Forms of N_flu compared on the same data.
ANSATZ_COMPARED = ("exponential", "tanh", "rational", "algebraic")
#: Floor of theta_heap's error where a heap run has too few time blocks for a spread (this project's
#: choice, not a measurement). [deg]
HEAP_THETA_FLOOR = 0.5


# --------------------------------------------------------------------------------------------------
# (a) adapters: DEM tables -> Measurements


def plane_measurements(summary, source="granflow DEM, inclined plane"):
    """Stop-angle points from a plane campaign's summary (:func:`granflow.dem.campaign.summarize`).

    theta_err is the statistical part, half the width of the union of the brackets combined with the
    spread over seeds, and the systematic part (what the observation time still moved, the converged
    protocol's `systematic_error`) added in quadrature where the summary knows it. Where it is unknown
    (None or missing: bisection, descent, tables from before it) nothing is added: the error bar is
    the statistical part alone, as for every table shipped before the converged protocol, rather than
    a guessed systematic part. [deg]
    The measured thickness is that of the settled layer, normal to the plane; R is counted vertically
    at the stop angle (:func:`granflow.units.vertical_thickness`), the model's convention.
    """
    theta = [float(row["theta_stop"]) for row in summary]
    err = [math.hypot(float(row["error"]), float(row["seed_std"]), _number(row.get("systematic_error"), 0.0))
           for row in summary]
    radius = [float(vertical_thickness(float(row["R_measured"]), t)) for row, t in zip(summary, theta)]
    return measurements.make(theta, radius, "stop", err, material="d = 1 mm spheres (DEM)", source=source)


def _flag(name, value):
    """A table's boolean as :func:`granflow.dem.campaign.read_table` types it: True, False or None
    (unknown). Anything else (the text "True" of an untyped table) is refused by name."""
    if value is None or isinstance(value, bool):
        return value
    raise ValueError(f"{name} = {value!r} must be True, False or None: read the table with "
                     "granflow.dem.campaign.read_table")


def _number(value, default=math.nan):
    """A table's number as a float; `default` where it is empty, not a number, or not finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


def _parallel(row):
    """Whether a run's interface runs parallel to its surface: the table's flag, or for tables from before
    it (filled boxes analysed with theta_heap = surface angle) the same test on their columns."""
    if "parallel" in row and row["parallel"] is not None:
        return _flag("parallel", row["parallel"])
    gap = abs(_number(row.get("theta_interface")) - _number(row.get("theta_surface")))
    combined = math.hypot(_number(row.get("theta_interface_err")), _number(row.get("theta_surface_std"), 0.0))
    return bool(math.isfinite(gap) and gap <= PARALLEL_SIGMAS * combined)


def usable_heap_rows(rows):
    """The heap runs that give a point: steady, not intermittent, interface parallel to the surface,
    flow clear of the glued base (where the table records it), with a finite R and theta_heap."""
    return [r for r in rows if _flag("steady", r["steady"]) is True and _flag("intermittent", r["intermittent"]) is False
            and _parallel(r) and _flag("guard_ok", r.get("guard_ok")) is not False
            and math.isfinite(_number(r["R"])) and math.isfinite(heap_theta(r))]


def heap_unusable_reasons(row):
    """Why a heap run gives no point: one phrase per test of :func:`usable_heap_rows` that it fails.

    The tests, in order: steady; not intermittent (the surface speed's CV and stalled share against
    their limits); the flow clear of the glued or frozen bed by the guard's GUARD_MIN; interface
    parallel to the surface; a finite R and theta_heap. A run's own ``usable`` flag decides where it
    has one, as :mod:`granflow.dem.compare` takes it; runs from before the flag are judged on their
    columns, as the report judges them.

    Parameters
    ----------
    row : dict
        A run's result (``results/<key>.json``) or its typed table row. A value of the wrong type
        counts as unknown: this never raises on a malformed result.

    Returns
    -------
    list of str
        Empty where the run gives a point.
    """
    def flag(name):
        value = row.get(name)
        return value if isinstance(value, bool) else None

    if flag("usable") is True:
        return []
    if flag("steady") is not True:
        return ["never steady"]
    reasons = []
    if flag("intermittent") is None:
        reasons.append("intermittency not judged")
    elif flag("intermittent"):
        stats = row.get("intermittency") if isinstance(row.get("intermittency"), dict) else {}
        cv, stalled = _number(stats.get("cv")), _number(stats.get("stalled_fraction"))
        tripped = ([f"surface-speed CV {cv:.2f}, above {INTERMITTENT_CV:g}"] if cv > INTERMITTENT_CV else []) + (
            [f"stalled {100.0 * stalled:.0f} % of the time, over {100.0 * INTERMITTENT_STALLED:.0f} %"]
            if stalled > INTERMITTENT_STALLED else [])
        reasons.append(f"intermittent ({'; '.join(tripped)})" if tripped else "intermittent")
    if flag("guard_ok") is False:
        guard = _number(row.get("guard_distance"))
        reasons.append(f"the flow came {guard:.1f} d from the glued or frozen bed (under {GUARD_MIN:g} d)"
                       if math.isfinite(guard) else "the flow reached the glued or frozen bed")
    parallel = row.get("parallel")
    if isinstance(parallel, bool) or parallel is None:
        if not _parallel(row):
            interface = _number(row.get("theta_interface"))
            reasons.append("no interface fitted" if not math.isfinite(interface) else
                           f"interface {interface:.2f} ± {_number(row.get('theta_interface_err')):.2f}° not "
                           f"parallel to the surface {_number(row.get('theta_surface')):.2f}°")
    else:
        reasons.append("its parallel flag does not read")
    if not math.isfinite(_number(row.get("R"))):
        reasons.append("no flowing thickness R")
    if not math.isfinite(_number(row.get("theta_interface" if "parallel" not in row else "theta_heap"))):
        reasons.append("no theta_heap")
    if flag("usable") is False and not reasons:
        return ["not usable (its usable flag says so, no recorded check does)"]
    return reasons


def heap_theta(row):
    """theta_heap: the interface angle (the paper's). Tables from before the interface became theta_heap
    carry the surface angle in that column; their interface angle is in theta_interface."""
    return _number(row["theta_interface"]) if "parallel" not in row else _number(row["theta_heap"])


def _heap_radius(row):
    """The flowing thickness counted vertically (the model's convention)."""
    if math.isfinite(_number(row.get("R_vertical"))):
        return _number(row["R_vertical"])
    return float(vertical_thickness(_number(row["R"]), _number(row["theta_surface"])))


def _seed(row):
    """A run's seed as an int, None where its row has none (a table made by hand)."""
    seed = _number(row.get("seed"))
    return int(seed) if math.isfinite(seed) else None


def heap_measurements(rows, source="granflow DEM, heap"):
    """Heap points from a heap campaign's rows: one point per (box length, rate), averaged over seeds.

    Only :func:`usable_heap_rows` count. theta_err combines the spread of theta_heap over time blocks
    (mean over seeds) with the spread over seeds (sample standard deviation, when there are several);
    R_err likewise. Where a run has too few blocks for a spread, :data:`HEAP_THETA_FLOOR` stands in.
    Neither catches systematic errors such as the fit range (about 1 deg in short boxes). This is one
    run's scatter about the point, not the standard error of the seeds' mean that
    :func:`granflow.dem.compare.heap_points` gives (about sqrt(seeds) times smaller).

    Returns
    -------
    Measurements or None
        None when no run is usable. Its ``meta["points"]`` says, per point in order, the box length,
        the rate, the seeds averaged and the runs at that point in all (usable or not);
        ``meta["left_out"]`` each run that gives no point, with :func:`heap_unusable_reasons`.
    """
    keep = usable_heap_rows(rows)
    if not keep:
        return None
    def point(row):
        return _number(row["length"]), _number(row["rate"])

    runs = collections.Counter(map(point, rows))
    groups = {}
    for r in keep:
        groups.setdefault(point(r), []).append(r)
    used = {id(r) for r in keep}
    left_out = [dict(zip(("length", "rate"), point(r)), seed=_seed(r), reasons=heap_unusable_reasons(r))
                for r in rows if id(r) not in used]
    theta, radius, theta_err, radius_err, points = [], [], [], [], []
    for (length, rate), group in groups.items():
        points.append({"length": length, "rate": rate, "runs": runs[(length, rate)],
                       "seeds": sorted(seed for r in group if (seed := _seed(r)) is not None)})
        t = np.array([heap_theta(r) for r in group])
        h = np.array([_heap_radius(r) for r in group])
        seeds_t = float(np.std(t, ddof=1)) if len(t) > 1 else 0.0
        seeds_h = float(np.std(h, ddof=1)) if len(h) > 1 else 0.0
        theta.append(float(t.mean()))
        radius.append(float(h.mean()))
        blocks_t = np.mean([_number(r["theta_interface_err"], HEAP_THETA_FLOOR) for r in group])
        blocks_h = np.mean([_number(r["R_std"], 0.0) for r in group])
        theta_err.append(math.hypot(blocks_t, seeds_t))
        radius_err.append(math.hypot(blocks_h, seeds_h))
    return measurements.make(theta, radius, "heap", theta_err, radius_err,
                             material="d = 1 mm spheres (DEM)", source=source,
                             meta={"points": points, "left_out": left_out})


# --------------------------------------------------------------------------------------------------
# (b) the result of a confrontation


def paper_differences(params):
    """Names of the parameters of `params` that differ from the paper's (:data:`PAPER_PARAMETERS`)."""
    return tuple(f.name for f in dataclasses.fields(params)
                 if getattr(params, f.name) != getattr(PAPER_PARAMETERS, f.name))


def describe_parameters(params):
    """The parameter set in one line, e.g. ``mu_eff = 0.364 (tan 20°), a = 0.5, ..., ansatz `exponential```."""
    ansatz = params.to_dict()["ansatz"]
    return (f"mu_eff = {params.mu_eff:.4g} (tan {params.friction_angle:.3g}°), a = {params.a:g}, "
            f"phi_sol = {params.phi_sol:g}°, xi = {params.xi:g}, D = {params.D:g}, ansatz `{ansatz}`")


@dataclasses.dataclass(frozen=True)
class AtParameters:
    """The model at fixed parameters against one dataset: residuals (model - data) and their summary."""

    residuals: np.ndarray  # [deg], NaN where the model has no angle
    rms: float  # [deg]
    largest: float  # largest |residual| [deg]
    mean: float  # [deg]
    unsolved: int  # points where the model has no angle


def at_parameters(data, params):
    """Residuals of the model at `params` on `data` (no fit)."""
    r = model_angles(data, params) - data.theta
    ok = np.isfinite(r)
    if not ok.any():
        return AtParameters(r, math.nan, math.nan, math.nan, int(len(r)))
    return AtParameters(r, float(np.sqrt(np.mean(r[ok] ** 2))), float(np.max(np.abs(r[ok]))),
                        float(np.mean(r[ok])), int(np.sum(~ok)))


@dataclasses.dataclass(frozen=True)
class Claim:
    """One of the paper's claims, the evidence on this data, and whether the data support it."""

    statement: str
    evidence: str
    supported: bool
    verdict: str  # the conclusion in words, e.g. "Supported."


@dataclasses.dataclass(frozen=True)
class Confrontation:
    """Everything a confrontation of the model with data found, and the parameters it used.

    Attributes
    ----------
    params : ModelParameters
        The parameters used: the model "at the parameters" is evaluated with them, and every fit starts
        from them and holds fixed those it does not free.
    datasets : dict
        Name -> Measurements, as given.
    at_params : dict
        Name -> :class:`AtParameters`, the model at `params` on each dataset.
    fits : dict
        Name -> FitResult, or the FitError that refused it.
    fit_data : dict
        Name -> Measurements each fit was run on.
    fit_free : dict
        Name -> tuple of the free parameters of each fit.
    ansatz : dict
        Form -> FitResult of (xi, D) with that N_flu form on `comparison_label`'s data; empty if refused.
    ansatz_error : FitError or None
    bcre, two_constants : ConstantAngles
        One neutral angle; one constant angle per kind.
    comparison_label : str
        The dataset the model comparisons were made on.
    claims : list of Claim
    bootstrap : int
        Bootstrap refits per fit.
    hysteresis : tuple of dict
        The DEM hysteresis test, one row per heap point approached from above and from below
        (:func:`granflow.dem.compare.hysteresis_rows`, with a ``source`` naming the two campaigns);
        empty where none was given.
    box_length : tuple of dict
        Fig. S2's points, per geometry and box length (:func:`granflow.reproduce.box_length_points`);
        empty where none was given.
    width : tuple of dict
        The width test, one row per heap point (geometry, length, refill rate per unit width) with a
        result on both sides (:func:`granflow.dem.compare.compare_rows` across widths, with a ``source``
        naming the two campaigns); empty where none was given.
    width_pending : tuple of str
        Sentences naming the width test's campaign pairs that have one side only
        (:func:`granflow.reproduce.width_pending`): the report says the test has not run there.
    """

    params: object
    datasets: dict
    at_params: dict
    fits: dict
    fit_data: dict
    fit_free: dict
    ansatz: dict
    ansatz_error: object
    bcre: object
    two_constants: object
    comparison_label: str
    claims: list
    bootstrap: int
    hysteresis: tuple = ()
    box_length: tuple = ()
    width: tuple = ()
    width_pending: tuple = ()

    @property
    def uses_paper_parameters(self):
        """True when every parameter used is the paper's."""
        return not paper_differences(self.params)

    @property
    def joint(self):
        """The joint (xi, D) fit of the DEM plane and heap, or None where it was not made or refused."""
        res = self.fits.get(JOINT)
        return None if res is None or isinstance(res, Exception) else res

    def parameters_phrase(self):
        """'the paper's ξ = 4.7, D = 0.94' only when every parameter is the paper's; otherwise the values
        used and what differs from the paper."""
        xi_d = f"ξ = {self.params.xi:g}, D = {self.params.D:g}"
        differ = paper_differences(self.params)
        if not differ:
            return f"the paper's {xi_d}"
        changed = ", ".join(f"{n} = {getattr(self.params, n) if n == 'ansatz' else format(getattr(self.params, n), 'g')}"
                            for n in differ if n not in ("xi", "D"))
        return xi_d + (f" with {changed}" if changed else "") + " (not the paper's parameters)"

    def markdown(self):
        """The report, as Markdown."""
        return render_markdown(self)


def _fit_plans(datasets):
    """(name, data, free parameters) of every fit a confrontation makes."""
    plans = [(name, data, ("xi", "D")) for name, data in datasets.items()]
    plane, heap = datasets.get("DEM plane"), datasets.get("DEM heap")
    if plane is not None and heap is not None:
        plans.append((JOINT, plane + heap, ("xi", "D")))
    plans += [(f"{name}, mu_eff free too", data, ("xi", "D", "mu_eff")) for name, data in datasets.items()
              if set(data.kind) == {"stop"}]
    return plans


def confront(datasets, params=DEFAULT_PARAMETERS, bootstrap=200, hysteresis=(), box_length=(), width=(),
             width_pending=()):
    """Confront the model with `datasets`: the model at `params`, fits, model comparisons and claims.

    Parameters
    ----------
    datasets : dict
        Name -> Measurements. "DEM plane" (stop points) and "DEM heap" (heap points) are also fitted
        jointly and weighed against the paper's claims.
    params : ModelParameters
        The parameters used: compared as they are, and the start and fixed values of every fit.
    bootstrap : int
        Bootstrap refits per fit (0 for none).
    hysteresis : sequence of dict
        Rows of the DEM hysteresis test (:func:`granflow.dem.compare.hysteresis_rows`), weighed as the
        paper's decisive claim; points missing a side are left out.
    box_length : sequence of dict
        Fig. S2's points (:func:`granflow.reproduce.box_length_points`): the report's box-length section
        and its saturation test (:func:`box_length_saturation`).
    width : sequence of dict
        Rows of the width test (:func:`granflow.dem.compare.compare_rows` across widths): the report's
        width section; rows missing a side are left out.
    width_pending : sequence of str
        Sentences on width pairs with one side only (:func:`granflow.reproduce.width_pending`), which the
        width section shows in place of a verdict it cannot give.

    Returns
    -------
    Confrontation
    """
    if not datasets:
        raise ValueError("datasets is empty: give at least one set of measurements")
    at = {name: at_parameters(data, params) for name, data in datasets.items()}
    fits, fit_data, fit_free = {}, {}, {}
    for name, data, names in _fit_plans(datasets):
        fit_data[name], fit_free[name] = data, names
        try:
            fits[name] = fit(data, names, params, bootstrap=bootstrap)
        except FitError as exc:
            fits[name] = exc
    plane, heap = datasets.get("DEM plane"), datasets.get("DEM heap")
    if plane is not None and heap is not None:
        label, comparison_data = "DEM plane + heap", plane + heap
    else:
        label, comparison_data = next(iter(datasets.items()))
    try:
        forms, forms_error = compare_ansatz(comparison_data, list(ANSATZ_COMPARED), params=params), None
    except FitError as exc:
        forms, forms_error = {}, exc
    one = fit_constant_angles(comparison_data)
    two = fit_constant_angles(comparison_data, per_kind=True)
    partial = Confrontation(params=params, datasets=dict(datasets), at_params=at, fits=fits, fit_data=fit_data,
                            fit_free=fit_free, ansatz=forms, ansatz_error=forms_error, bcre=one, two_constants=two,
                            comparison_label=label, claims=[], bootstrap=bootstrap,
                            hysteresis=tuple(r for r in hysteresis if r.get("two_angles") is not None),
                            box_length=tuple(box_length),
                            width=tuple(r for r in width if r.get("agree") is not None),
                            width_pending=tuple(width_pending))
    return dataclasses.replace(partial, claims=claims(partial))


#: AIC differences that grade a preference between two models (Burnham & Anderson, Model Selection and
#: Multimodel Inference, 2nd ed. 2002, sec. 2.6: within 2 both have substantial support, 4 to 7 the
#: worse one considerably less, above 10 essentially none).
AIC_PREFERRED, AIC_DECISIVE = 4.0, 10.0


def aicc(model):
    """AIC with the small-sample correction, AIC + 2 k (k + 1) / (n - k - 1) (Burnham & Anderson 2002,
    sec. 2.4, for n / k under about 40), of a fit with `aic`, `k` parameters and `residuals` (n points);
    inf where n <= k + 1."""
    n, k = len(model.residuals), model.k
    return model.aic + 2.0 * k * (k + 1) / (n - k - 1) if n > k + 1 else math.inf


def _aic_verdict(delta):
    """The verdict on two angles (one per process) against one (BCRE) from delta = AICc(one) - AICc(two)."""
    if not math.isfinite(delta):
        return "too few points to compare the two."
    if delta > AIC_DECISIVE:
        return f"yes, two angles are decisively preferred (ΔAICc above {AIC_DECISIVE:g})."
    if delta > AIC_PREFERRED:
        return (f"two angles are preferred, not decisively (ΔAICc between {AIC_PREFERRED:g} and "
                f"{AIC_DECISIVE:g}: one angle keeps some support).")
    if delta < -AIC_DECISIVE:
        return f"no: one neutral angle is decisively preferred (ΔAICc below -{AIC_DECISIVE:g})."
    if delta < -AIC_PREFERRED:
        return "no: one neutral angle is preferred, not decisively."
    return "the difference is not decisive on this data."


def _claim(statement, evidence, supported, yes="Supported.", no="Not supported as such."):
    return Claim(statement, evidence, bool(supported), yes if supported else no)


def claims(result):
    """Each of the paper's claims that the data of `result` bear on, with the evidence in numbers."""
    out = []
    params = result.params
    plane = result.datasets.get("DEM plane")
    heap = result.datasets.get("DEM heap")
    sed_inf, ero_inf = large_thickness_limits(params)
    if plane is not None:
        order = np.argsort(plane.R)
        theta, radius = plane.theta[order], plane.R[order]
        steps = np.diff(theta)
        falls = int(np.sum(steps < 0))
        out.append(_claim("θ_stop decreases with R (θ_sed does)",
                          f"{falls} of {len(steps)} steps between successive thicknesses go down; θ_stop from "
                          f"{theta[0]:.2f}° at R = {radius[0]:.2f} to {theta[-1]:.2f}° at R = {radius[-1]:.2f}.",
                          falls >= len(steps) - 1, no="Not clearly supported."))
        gap = theta[-1] - params.friction_angle
        out.append(_claim(f"Thick layers stop near arctan μ_eff = {params.friction_angle:.1f}°",
                          f"(model: θ_sed(∞) = {sed_inf:.2f}°) the thickest DEM layer stops at {theta[-1]:.2f}° ± "
                          f"{plane.theta_err[order][-1]:.2f}°, {gap:+.2f}° from arctan μ_eff.", abs(gap) < 1.5,
                          no="Not supported at this precision: this DEM material's large-R stop angle differs "
                             f"from {params.friction_angle:.1f}°."))
        rms = result.at_params["DEM plane"].rms
        out.append(_claim(f"θ_stop ≃ θ_sed with {result.parameters_phrase()}",
                          f"RMS residual {rms:.2f}° on the DEM plane.", rms < 1.0,
                          no=f"Not supported as such: the DEM points sit off the curve by {rms:.1f}° RMS."))
    if heap is not None:
        rms = result.at_params["DEM heap"].rms
        out.append(_claim(f"θ_heap ≃ θ_ero with {result.parameters_phrase()}",
                          f"RMS residual {rms:.2f}° on {len(heap)} heap point(s) (model θ_ero(∞) = {ero_inf:.2f}°).",
                          rms < 1.0))
    if plane is not None and heap is not None:
        order = np.argsort(plane.R)
        above = [t - float(np.interp(r, plane.R[order], plane.theta[order])) for r, t in zip(heap.R, heap.theta)]
        out.append(_claim("Two distinct angles, θ_sed < θ_ero",
                          "heap angles exceed the stop angle at the same R by "
                          f"{', '.join(f'{a:+.2f}°' for a in above)}.", all(a > 0 for a in above),
                          no="Not supported on every point."))
        one, two = result.bcre, result.two_constants
        delta = aicc(one) - aicc(two)
        stop, heap_angle = two.values.get("stop", math.nan), two.values.get("heap", math.nan)
        verdict = _aic_verdict(delta)
        # Two angles the other way round (the heap's under the plane's) are not the paper's two.
        reversed_ = delta > AIC_PREFERRED and heap_angle < stop
        if reversed_:
            verdict += (f" But the heap's angle lies {stop - heap_angle:.2f}° under the stop angle, the reverse of "
                        "the paper's order (θ_heap ≃ θ_ero above θ_stop ≃ θ_sed): not the paper's two angles.")
        out.append(_claim("Does the data need two angles?",
                          f"one neutral angle (BCRE) AIC {one.aic:.1f} against one per process {two.aic:.1f} "
                          f"(stop {stop:.2f}°, heap {heap_angle:.2f}°) on {len(one.residuals)} points; with the "
                          f"small-sample correction (AICc) ΔAICc {delta:+.1f}:",
                          delta > AIC_PREFERRED and not reversed_, yes=verdict, no=verdict))
    if result.hysteresis:
        out.append(_hysteresis_claim(result.hysteresis))
    return out


def _hysteresis_claim(rows):
    """The decisive test: a heap approached from below settles at theta_sed, from above at theta_ero."""
    def angle(value, sigma):
        return f"{value:+.2f}° ± {sigma:.2f}°" if math.isfinite(value) and math.isfinite(sigma) else "-"

    parts = []
    for r in rows:
        parts.append(f"L = {r['length']:g} d, Q = {r['rate']:g}: gap {angle(r['gap'], r['sigma'])} "
                     f"({r['significance']:+.1f}σ; surfaces {angle(r['surface_gap'], r['surface_sigma'])}"
                     + (f"; two angles predict {r['theta_ero'] - r['theta_sed']:.1f}°" if "theta_ero" in r else "")
                     + ")")
    from granflow.dem.compare import HYSTERESIS_SIGMAS

    two = [bool(r["two_angles"]) for r in rows]
    # From below settling higher than from above by more than 2 sigma is neither picture.
    reversed_ = [not t and r["gap"] < -HYSTERESIS_SIGMAS * r["sigma"] for t, r in zip(two, rows)]
    met = [not t and not rev for t, rev in zip(two, reversed_)]
    if all(two):
        verdict = "two angles at every point"
    elif all(met):
        verdict = "one angle at every point (gaps within 2σ)"
    else:
        verdict = "; ".join(f"{label} at {sum(flags)} of {len(rows)} points" for label, flags in
                            (("two angles", two), ("one angle", met), ("reversed (below settles higher)", reversed_))
                            if any(flags))
    no = ("Not supported: one neutral angle (BCRE) fits these heaps." if all(met)
          else "Not supported on every point.")
    return _claim("A heap settles at θ_ero from above and at θ_sed from below (two angles, not one)",
                  "heap approached from above and from below, θ_heap(above) − θ_heap(below): "
                  + "; ".join(parts) + f". Verdict: {verdict}.", all(two), no=no)


# --------------------------------------------------------------------------------------------------
# (c) Markdown rendering


def _parameters_section(result):
    p = result.params
    lines = [f"Model parameters used: {describe_parameters(p)}."]
    differ = paper_differences(p)
    if not differ:
        lines.append("These are the paper's (Fig. 3: xi = 4.7, D = 0.94, phi_sol at the lower edge of its band).")
    else:
        paper = PAPER_PARAMETERS
        was = ", ".join(f"{n} = {getattr(paper, n) if n == 'ansatz' else format(getattr(paper, n), 'g')}"
                        for n in differ)
        lines.append(f"Not the paper's parameters: the paper has {was} "
                     f"(its best fit: xi = {paper.xi:g}, D = {paper.D:g}).")
    lines.append("Every fit starts from these values and holds fixed the parameters it does not free.")
    return [" ".join(lines), ""]


def _data_section(result):
    lines = ["## Data", "", "| dataset | kind | points | R range [d] | theta range [deg] | errors | source |",
             "|---|---|---|---|---|---|---|"]
    for name, data in result.datasets.items():
        errs = "given" if np.isfinite(data.theta_err).all() else "none (scatter sets the weights)"
        source = "; ".join(sorted({str(s) for s in data.source if str(s)})) or "-"
        lines.append(f"| {name} | {', '.join(sorted(set(data.kind)))} | {len(data)} | {data.R.min():.2g}–{data.R.max():.3g} "
                     f"| {data.theta.min():.2f}–{data.theta.max():.2f} | {errs} | {source} |")
    return lines + [""]


def _heap_points_section(result):
    """Each DEM heap point with the seeds behind it: a point of one seed has only its time blocks'
    spread for an error, so a reader weighs it so."""
    data = result.datasets.get("DEM heap")
    points = data.meta.get("points") if data is not None else None
    if not points or len(points) != len(data):
        return []
    lines = ["## DEM heap points", "", "| L [d] | Q [grains/s] | R vertical [d] | θ_heap [deg] | seeds averaged "
             "| runs at the point |", "| --- | --- | --- | --- | --- | --- |"]
    for p, theta, theta_err, r, r_err in zip(points, data.theta, data.theta_err, data.R, data.R_err):
        seeds = f"{len(p['seeds'])} ({', '.join(map(str, p['seeds']))})" if p["seeds"] else "-"
        lines.append(f"| {p['length']:g} | {p['rate']:g} | {r:.2f} ± {r_err:.2f} | {theta:.2f} ± {theta_err:.2f} "
                     f"| {seeds} | {p['runs']} |")
    few = sum(len(p["seeds"]) == 1 for p in points)
    if few < len(points):  # a point of one seed has no seeds' mean to set its error beside
        lines += ["", "θ_heap's error here is one run's scatter about the point (its time blocks' spread, mean over "
                  "the seeds, and the spread over seeds, combined), which the fits weigh the point by; the standard "
                  "error of the seeds' mean, which `granflow dem compare` and data/dem/README.md give, is about "
                  "√(seeds) times smaller."]
    if few:
        lines += ["", f"{few} of {len(points)} point(s) rest on one seed: their error is the spread over time "
                  "blocks alone, with no spread over seeds."]
    left_out = data.meta.get("left_out") or []
    if left_out:
        lines += ["", "Runs that give no point: " + "; ".join(
            f"L = {r['length']:g} d, Q = {r['rate']:g}, seed {r['seed'] if r['seed'] is not None else '-'} "
            f"({', '.join(r['reasons']) or 'not usable'})"
            for r in left_out) + "."]
    return lines + [""]


def _at_params_section(result):
    title = ("## The paper's parameters on this data" if result.uses_paper_parameters
             else f"## The model at the parameters used (xi = {result.params.xi:g}, D = {result.params.D:g}) on this data")
    lines = [title, "", "| dataset | RMS residual [deg] | largest [deg] | mean residual [deg] | no model angle |",
             "|---|---|---|---|---|"]
    for name, a in result.at_params.items():
        lines.append(f"| {name} | {a.rms:.2f} | {a.largest:.2f} | {a.mean:+.2f} | {a.unsolved} |")
    return lines + ["", "(residual = model − data: negative means the data lie above the model curve)", ""]


def _fits_section(result):
    lines = ["## Fits", "", "| data | free | values | standard errors | 95 % bootstrap | corr(xi, D) | χ²/dof | RMS [deg] "
             "| points without a model angle |", "|---|---|---|---|---|---|---|---|---|"]
    for name, res in result.fits.items():
        names = result.fit_free[name]
        if isinstance(res, Exception):
            lines.append(f"| {name} | {', '.join(names)} | refused: {res} | | | | | | |")
            continue
        vals = ", ".join(f"{n} = {res.values[n]:.3g}" + (" (at its bound)" if n in res.at_bound else "") for n in names)
        errs = ", ".join(f"{res.errors[n]:.2g}" for n in names)
        boot = ", ".join(f"[{res.bootstrap[n][0]:.3g}, {res.bootstrap[n][1]:.3g}]" for n in names) if res.bootstrap else "–"
        corr = f"{res.correlation[0, 1]:+.2f}" if len(names) > 1 else "–"
        lines.append(f"| {name} | {', '.join(names)} | {vals} | {errs} | {boot} | {corr} | {res.reduced_chi2:.2f} | {res.rms:.2f} "
                     f"| {res.n_excluded} (left out) |")
    return lines + [""]


def _residuals_section(result):
    lines = ["## Residuals of each (xi, D) fit", ""]
    for name, res in result.fits.items():
        if isinstance(res, Exception) or res.names != ("xi", "D"):
            continue
        data = result.fit_data[name]
        cells = ", ".join(f"R={r:.3g} ({k}): {e:+.2f}" for r, k, e in zip(data.R, data.kind, res.residuals))
        lines.append(f"- {name}: {cells}")
    return lines + [""]


def _comparisons_section(result):
    label = result.comparison_label
    lines = ["## Model comparisons (AIC, lower is better; differences above ~4 matter)", ""]
    if result.ansatz_error is not None:
        lines.append(f"Ansatz comparison refused: {result.ansatz_error}")
    else:
        lines.append(f"Ansatz forms on {label}: " + ", ".join(
            f"{k} AIC {v.aic:.1f} (xi {v.values['xi']:.3g}, D {v.values['D']:.3g})" for k, v in result.ansatz.items()))
    one, two, joint = result.bcre, result.two_constants, result.joint
    lines += ["", f"On {label}: one neutral angle (BCRE) theta* = {one.values['all']:.2f}°, AIC {one.aic:.1f}; "
              f"one constant angle per process {', '.join(f'{k} {v:.2f}°' for k, v in two.values.items())}, AIC {two.aic:.1f}"
              + (f"; the model (xi, D), AIC {joint.aic:.1f}." if joint is not None else "."), ""]
    return lines


def _claims_section(result):
    lines = ["## The paper's claims, on this data", ""]
    if not result.claims:
        return lines + ["- No DEM data were found; only the model and the published law are compared."]
    return lines + [f"- **{c.statement}**: {c.evidence} {c.verdict}" for c in result.claims]


def _hysteresis_section(result):
    if not result.hysteresis:
        return []
    from granflow.dem.compare import hysteresis_markdown

    sources = sorted({r.get("source", "") for r in result.hysteresis} - {""})
    return ["## The hysteresis test: the heap approached from above and from below", "",
            hysteresis_markdown(list(result.hysteresis)).rstrip("\n"), "",
            *([f"Campaigns (above + below): {', '.join(sources)}.", ""] if sources else [])]


#: Issue 10's saturation criterion: theta_heap changes by less than this between the two longest boxes. [deg]
SATURATION_TOLERANCE = 0.3
#: Seeds issue 10 asks for at each box length before its saturation verdict stands. [-]
SATURATION_MIN_SEEDS = 2


def _usable_by_length(points, geometry):
    """Fig. S2's usable points of one geometry, shortest box first."""
    return sorted((p for p in points if p["geometry"] == geometry and p["usable"]), key=lambda p: p["length"])


def box_length_saturation(points, geometry="wedge", tolerance=SATURATION_TOLERANCE):
    """Whether the heap angle has stopped changing with box length: the two longest usable boxes of one
    geometry, the change of theta_heap (the interface) and of the surface angle between them with their
    combined standard errors, and saturated = both changes under `tolerance` in size. None where the
    geometry has fewer than two usable lengths. [deg, d]

    Two flags qualify the verdict: provisional, where either length has fewer than
    SATURATION_MIN_SEEDS seeds; resolved, where twice the theta_heap change's error is under `tolerance`,
    so that a change of `tolerance` would lie 2 standard errors from none (otherwise the data cannot
    tell the two apart, whichever way the verdict goes). The surface angle, known to a tenth of a degree,
    is not flagged.
    """
    usable = _usable_by_length(points, geometry)
    if len(usable) < 2:
        return None
    a, b = usable[-2:]
    out = {"geometry": geometry, "lengths": (a["length"], b["length"]), "tolerance": tolerance,
           "n_seeds": (a["n_seeds"], b["n_seeds"])}
    for key in ("theta", "surface"):
        out[f"{key}_change"] = b[key] - a[key]
        out[f"{key}_change_err"] = math.hypot(a[f"{key}_err"], b[f"{key}_err"])
    out["saturated"] = bool(abs(out["theta_change"]) < tolerance and abs(out["surface_change"]) < tolerance)
    out["provisional"] = bool(min(out["n_seeds"]) < SATURATION_MIN_SEEDS)
    out["resolved"] = bool(2.0 * out["theta_change_err"] < tolerance)
    return out


#: Fewest usable box lengths :func:`box_length_extrapolation` fits (two parameters and one degree of freedom).
EXTRAPOLATION_MIN_LENGTHS = 3


def box_length_extrapolation(points, geometry="wedge", key="theta"):
    """theta(L) = theta_inf + A / L fitted to the usable box lengths of one geometry (`key` "theta",
    theta_heap, the interface; "surface", the surface angle), weighted by their errors: a finite-size
    form (an end effect of fixed size diluted over the box), an assumption of this project and not the
    paper's, whose chi^2 per degree of freedom (dof = lengths - 2) says whether the points follow it.
    An error that is not finite or not positive is taken as :data:`HEAP_THETA_FLOOR`. None with fewer
    than EXTRAPOLATION_MIN_LENGTHS usable lengths with a finite angle. [deg, deg d]

    Returns theta_inf and A with their standard errors (scaled by sqrt(chi^2/dof) where that exceeds
    1, and then scaled True), chi2_dof and dof, the lengths fitted, and step_change with its error:
    A (1/L_last - 1/L_before), the change the form gives between the two longest boxes (compare with
    the 0.3 deg saturation tolerance).
    """
    usable = [p for p in _usable_by_length(points, geometry) if math.isfinite(p[key])]
    if len({p["length"] for p in usable}) < EXTRAPOLATION_MIN_LENGTHS:
        return None
    inv = np.array([1.0 / p["length"] for p in usable])
    theta = np.array([p[key] for p in usable])
    err = np.array([e if math.isfinite(e) and e > 0.0 else HEAP_THETA_FLOOR for e in (p[f"{key}_err"] for p in usable)])
    design = np.column_stack([np.ones_like(inv), inv]) / err[:, None]
    coef, *_ = np.linalg.lstsq(design, theta / err, rcond=None)
    cov = np.linalg.inv(design.T @ design)
    dof = len(usable) - 2
    chi2 = float(np.sum(((theta - coef[0] - coef[1] * inv) / err) ** 2))
    scale = max(1.0, chi2 / dof)
    lengths = tuple(p["length"] for p in usable)
    step = 1.0 / lengths[-1] - 1.0 / lengths[-2]
    a_err = float(math.sqrt(cov[1, 1] * scale))
    return {"geometry": geometry, "key": key, "lengths": lengths, "theta_inf": float(coef[0]),
            "theta_inf_err": float(math.sqrt(cov[0, 0] * scale)), "A": float(coef[1]), "A_err": a_err,
            "chi2_dof": chi2 / dof, "dof": dof, "scaled": chi2 / dof > 1.0,
            "step_change": float(coef[1] * step), "step_change_err": a_err * abs(step)}


def _saturation_caveats(sat):
    """The qualifiers of a saturation verdict, as a clause (empty where it stands as is)."""
    notes = []
    if sat["provisional"]:
        few = ", ".join(f"{n} at L = {length:g} d" for length, n in zip(sat["lengths"], sat["n_seeds"])
                        if n < SATURATION_MIN_SEEDS)
        notes.append(f"provisional, seeds: {few} (the test asks {SATURATION_MIN_SEEDS} at each)")
    if not sat["resolved"]:
        notes.append(f"not resolved, twice the θ_heap change's error ({2 * sat['theta_change_err']:.2f}°) is not "
                     f"under {sat['tolerance']:g}°")
    return "".join(f"; {n}" for n in notes)


def _box_length_section(result):
    if not result.box_length:
        return []
    lines = ["## Box length (Fig. S2)", "",
             "| geometry | L [d] | seeds | θ_heap (interface) [deg] | surface [deg] | usable |",
             "| --- | --- | --- | --- | --- | --- |"]
    for p in result.box_length:
        lines.append(f"| {p['geometry']} | {p['length']:g} | {p['n_seeds']} | {p['theta']:.2f} ± {p['theta_err']:.2f} | "
                     f"{p['surface']:.2f} ± {p['surface_err']:.2f} | {'yes' if p['usable'] else 'no'} |")
    lines.append("")
    sat = box_length_saturation(result.box_length)
    if sat is None:
        lines += ["Saturation: fewer than two usable lengths of the reduced heap.", ""]
    else:
        (l1, l2), tol = sat["lengths"], sat["tolerance"]
        verdict = (f"saturated (both changes under {tol:g}° in size)" if sat["saturated"] else
                   f"not saturated (a change of {tol:g}° or more)")
        lines += [f"Saturation, reduced heap, L = {l1:g} → {l2:g} d: θ_heap changes by "
                  f"{sat['theta_change']:+.2f} ± {sat['theta_change_err']:.2f}°, the surface by "
                  f"{sat['surface_change']:+.2f} ± {sat['surface_change_err']:.2f}°: {verdict}{_saturation_caveats(sat)}.", ""]
    fits = [box_length_extrapolation(result.box_length, key=k) for k in ("theta", "surface")]
    if fits[0] is not None:
        first = fits[0]
        lines += [f"Finite-size form θ = θ_∞ + A / L (this project's assumption, not the paper's), fitted to the "
                  f"usable reduced heaps, L = {', '.join(f'{x:g}' for x in first['lengths'])} d; change: what the "
                  f"form gives from L = {first['lengths'][-2]:g} to {first['lengths'][-1]:g} d; errors scaled by "
                  "sqrt(χ²/dof) where it exceeds 1 (*):", "",
                  "| angle | θ_∞ [deg] | A [deg d] | χ²/dof (dof) | change [deg] |", "| --- | --- | --- | --- | --- |"]
        for name, fit in zip(("θ_heap (interface)", "surface"), fits):
            if fit is None:
                continue
            mark = " *" if fit["scaled"] else ""
            lines.append(f"| {name} | {fit['theta_inf']:.2f} ± {fit['theta_inf_err']:.2f}{mark} | {fit['A']:.0f} ± "
                         f"{fit['A_err']:.0f}{mark} | {fit['chi2_dof']:.2f} ({fit['dof']}) | "
                         f"{fit['step_change']:+.2f} ± {fit['step_change_err']:.2f} |")
        lines.append("")
        excess = ", ".join(f"{x:g} d {first['A'] / x:+.1f} ± {first['A_err'] / x:.1f}°" for x in first["lengths"])
        lines += [f"θ_heap above its limit θ_∞, as the form gives it (A / L), at each length: {excess}. A heap "
                  "point taken at one of these lengths (Fig. 3) carries that much finite-size excess.", ""]
        if fits[1] is not None:
            gap = fits[0]["theta_inf"] - fits[1]["theta_inf"]
            sigma = math.hypot(fits[0]["theta_inf_err"], fits[1]["theta_inf_err"])
            if abs(gap) > 2.0 * sigma:
                lines += [f"The two limits differ by {gap:+.2f} ± {sigma:.2f}° (more than 2σ), where a steady heap's "
                          "interface and surface are parallel: the form does not describe both angles, or the "
                          "longest boxes are not steady.", ""]
    return lines


#: Usable seeds a side issue 10's width test asks for before its verdict stands. [-]
WIDTH_MIN_SEEDS = 2


def width_verdict(rows):
    """The width test's verdict, as a sentence: whether theta_heap (the interface), its surface angle and R
    agree between the two widths at every point compared (within 2 sigma, no floor:
    :func:`granflow.dem.compare.compare_rows`). It names the points where one of them differs, where one
    could not be compared (NaN on a side), and where a side has no usable run (its steady runs stand
    in); agreement is claimed only where none of these is found. Where a side has fewer than
    WIDTH_MIN_SEEDS usable seeds, the verdict is provisional."""
    def where(row):
        return f"L = {row['length']:g} d, Q/W = {row['rate_per_width']:g} grains/(s d)"

    checks = (("θ_heap", "agree"), ("the surface angle", "agree_surface"), ("R", "agree_R"))
    apart = [f"{name} at {where(r)}" for name, key in checks for r in rows if r.get(key) is False]
    missing = [f"{name} at {where(r)}" for name, key in checks for r in rows if r.get(key) is None]
    unusable = [f"{where(r)} (W = {r[f'width_{s}']} d)" for r in rows for s in "ab" if r.get(f"usable_{s}") is False]
    parts = []
    if apart:
        parts.append(f"The heap depends on the width here, by more than 2σ: {', '.join(apart)}.")
    if missing:
        parts.append(f"Not compared (no value on one side): {', '.join(missing)}.")
    if unusable:
        parts.append("No usable run on one side, its steady runs standing in (not a test): "
                     + ", ".join(unusable) + ".")
    if not parts:
        parts.append(f"θ_heap, the surface angle and R agree between the widths (within 2σ) at the "
                     f"{len(rows)} point(s) compared: there the narrow box stands for the wide one.")
    few = [f"{where(r)} ({r['n_usable_a']} and {r['n_usable_b']})" for r in rows
           if min(r["n_usable_a"], r["n_usable_b"]) < WIDTH_MIN_SEEDS]
    if few:
        parts.append(f"Provisional: fewer than {WIDTH_MIN_SEEDS} usable seeds a side at " + ", ".join(few) + ".")
    return " ".join(parts)


def _width_section(result):
    if not (result.width or result.width_pending):
        return []
    from granflow.dem.compare import to_markdown

    lines = ["## Box width: a narrow heap against a wide one at the same refill rate per unit width", ""]
    if result.width:
        sources = sorted({r.get("source", "") for r in result.width} - {""})
        lines += [to_markdown(list(result.width)).rstrip("\n"), "", width_verdict(result.width), "",
                  *([f"Campaigns (narrow + wide): {', '.join(sources)}.", ""] if sources else [])]
    if result.width_pending:
        lines += [" ".join(result.width_pending), ""]
    return lines


def render_markdown(result):
    """The report of a :class:`Confrontation`, as Markdown (data, the heap points' seeds, the model at
    the parameters used, fits, residuals, model comparisons, box length and width, the hysteresis test, claims)."""
    lines = ["# granflow: the model against the data", ""]
    for section in (_parameters_section, _data_section, _heap_points_section, _at_params_section, _fits_section,
                    _residuals_section, _comparisons_section, _box_length_section, _width_section,
                    _hysteresis_section, _claims_section):
        lines += section(result)
    return "\n".join(lines) + "\n"
