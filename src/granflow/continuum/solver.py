"""Conservative finite-volume solver of the depth-averaged erosion-deposition equations.

Along the horizontal coordinate x (the heap descends towards +x), the static bed height h(x, t) and
the rolling-layer thickness R(x, t), both counted vertically in grain diameters, obey

    dh/dt = -Gamma,    dR/dt + d(q(R))/dx = Gamma + S,    q(R) = u(R) R,

with Gamma(theta, R) from a :class:`~granflow.continuum.closures.Closure`, theta = arctan(-dh/dx)
the local bed angle and S an optional feed. The scheme (Godunov, first order):

- R: upwind fluxes (u >= 0, so the flux through face i+1/2 is q(R_i)), forward Euler;
- h: the slope of cell i is taken on its downhill face, s_i = (h_i - h_{i+1}) / dx. Every rate law is
  increasing in the slope, so the bed's characteristics run uphill and this one-sided difference
  is the upwind (monotone) one for the Hamilton-Jacobi equation dh/dt = -Gamma(-dh/dx);
- the exchange moves the same amount between h and R in each cell, so h + R is conserved to
  round-off; deposition is capped at the rolling grains present (R >= 0) and no step carries a
  cell across its threshold (the amount is capped at dx |s_i - tan theta_c|);
- time step dt = cfl dx / max(q'(R), c_h), c_h the bed's characteristic speed (v_ero, v_dep).

Units: d and sqrt(d/g).
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from granflow.continuum.closures import Closure, CyclesTable, threshold_table

BOTTOMS = ("edge", "open", "wall")
METHODS = ("auto", "numba", "numpy")
#: With a progress bar, the compiled path reports back about every this many cells*steps (~0.03 s).
PROGRESS_WORK = 5_000_000


def _kernel():
    """The compiled kernel module, or None where numba does not import."""
    try:
        from granflow.continuum import _kernel
    except ImportError:
        return None
    return _kernel


class _Lookup:
    """Linear interpolation on a uniform grid starting at 0, clamped at both ends (faster than np.interp)."""

    def __init__(self, grid, values):
        self.inv = (len(grid) - 1) / float(grid[-1] - grid[0])
        self.start = float(grid[0])
        self.last = len(grid) - 2
        self.values = np.asarray(values, dtype=float)
        self.steps = np.diff(self.values)

    def locate(self, r):
        """(index, fraction) of each r in the grid, shared by tables on the same grid."""
        pos = (r - self.start) * self.inv
        np.clip(pos, 0.0, self.last + 1.0, out=pos)
        i = pos.astype(np.intp)
        np.minimum(i, self.last, out=i)
        pos -= i
        return i, pos

    def at(self, where):
        i, frac = where
        out = self.steps[i]
        out *= frac
        out += self.values[i]
        return out

    def __call__(self, r):
        return self.at(self.locate(r))


def _power(r, p):
    """r**p, by square roots and products where 4 p is a small whole number (the common exponents)."""
    quarters = 4.0 * p
    if quarters != int(quarters) or not 0 <= quarters <= 16:
        return np.power(r, p)
    quarters = int(quarters)
    whole, rest = divmod(quarters, 4)
    out = np.ones_like(r) if whole == 0 else r.copy()
    for _ in range(whole - 1):
        out *= r
    if rest:
        root = np.sqrt(r)
        if rest >= 2:
            out *= root
        if rest % 2:
            out *= np.sqrt(root)
        if rest == 3:
            pass
    return out


@dataclasses.dataclass(frozen=True)
class FlowResult:
    """Fields on the grid at the saved times, and the mass budget.

    Attributes
    ----------
    x : numpy.ndarray
        Cell centres. [d]
    times : numpy.ndarray
        Saved times. [sqrt(d/g)]
    h, R : numpy.ndarray
        Static bed height and rolling thickness, shape (len(times), len(x)). [d]
    mass : numpy.ndarray
        Integral of h + R over the domain at each saved time. [d^2]
    inflow, outflow : numpy.ndarray
        Mass that entered (feed) and left (bottom) by each saved time. [d^2]
    steps : int
        Time steps taken.
    closure : Closure
    bottom : str
    """

    x: np.ndarray
    times: np.ndarray
    h: np.ndarray
    R: np.ndarray
    mass: np.ndarray
    inflow: np.ndarray
    outflow: np.ndarray
    steps: int
    closure: Closure
    bottom: str

    @property
    def dx(self):
        return float(self.x[1] - self.x[0])

    def mass_error(self):
        """Largest |mass(t) - mass(0) - inflow(t) + outflow(t)|, relative to mass(0) + inflow. [-]"""
        balance = self.mass - self.mass[0] - self.inflow + self.outflow
        return float(np.max(np.abs(balance)) / max(self.mass[0] + self.inflow[-1], 1e-300))

    def bed_angle(self, index=-1):
        """Local bed angle on each cell's downhill face at a saved time (last cell: NaN). [deg]"""
        h = self.h[index]
        out = np.full(h.shape, np.nan)
        out[:-1] = np.degrees(np.arctan((h[:-1] - h[1:]) / self.dx))
        return out

    def slope_angle(self, x_range, index=-1, *, surface=True):
        """Angle of a straight-line fit of h + R (or h) over x_range at a saved time. [deg]"""
        lo, hi = x_range
        m = (self.x >= lo) & (self.x <= hi)
        if m.sum() < 2:
            raise ValueError(f"x_range = {x_range} holds fewer than 2 cells")
        y = self.h[index] + (self.R[index] if surface else 0.0)
        return float(-np.degrees(np.arctan(np.polyfit(self.x[m], y[m], 1)[0])))

    def to_csv(self, path):
        """Write t, x, h, R as long-format CSV, atomically."""
        from granflow.continuum.io import write_fields_csv

        return write_fields_csv(self, path)

    def to_netcdf(self, path):
        """Write h(t, x), R(t, x) and the mass budget as NetCDF-3, atomically."""
        from granflow.continuum.io import write_fields_netcdf

        return write_fields_netcdf(self, path)


def _check_fields(h0, r0):
    h = np.array(h0, dtype=float, copy=True)
    r = np.array(r0, dtype=float, copy=True)
    if h.ndim != 1 or h.size < 3:
        raise ValueError(f"h0 must be a 1-d array of at least 3 cells, got shape {h.shape}")
    if r.shape != h.shape:
        raise ValueError(f"R0 has shape {r.shape}, h0 has {h.shape}: they must match")
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(r))):
        raise ValueError("h0 and R0 must be finite")
    if np.any(r < 0):
        raise ValueError(f"R0 has a negative thickness ({r.min():g}); R must be >= 0")
    return h, r


class _Progress:
    """A one-line progress bar on stderr for long runs (silent when disabled)."""

    def __init__(self, enabled, t_end):
        self.enabled = enabled
        self.t_end = t_end
        self.shown = -1

    def update(self, t):
        if not self.enabled:
            return
        pct = int(100 * t / self.t_end)
        if pct != self.shown:
            self.shown = pct
            bar = "#" * (pct // 4)
            print(f"\r[{bar:<25}] {pct:3d}%  t = {t:.4g}", end="", file=sys.stderr, flush=True)

    def close(self):
        if self.enabled:
            print(file=sys.stderr, flush=True)


def _kernel_arguments(closure, n, dx, cfl, inflow, src, src_total, bottom, floor, tail, look_sed, look_ero, table):
    """(scratch buffers and feed, fixed arguments) of :func:`granflow.continuum._kernel.advance` for this run."""
    buffers = (np.empty(n + 1), np.empty(n), np.empty(n), np.zeros(n), np.empty(n, dtype=np.int32), np.empty(n),
               np.ascontiguousarray(src, dtype=float))  # src is 0 without a feed: the kernel adds dt * 0 there
    expo = float(closure.exponent)
    quarters = 4.0 * (expo + 1.0)
    whole, rest = divmod(int(quarters), 4) if quarters == int(quarters) and 0 <= quarters <= 16 else (-1, 0)
    single = closure.angles == "single"
    cycles = closure.deposition == "cycles"
    tan_star = math.tan(math.radians(closure.theta_star)) if single else 0.0
    # per interval of the thresholds' grid: tan theta_sed, its step, tan theta_ero, its step
    thresholds = np.stack([look_sed.values[:-1], look_sed.steps, look_ero.values[:-1], look_ero.steps], axis=1)
    if cycles:
        grid = table.grid
        cycle_tables = (float(grid[0]), (grid.size - 1) / float(grid[-1] - grid[0]), grid.size - 2,
                        table.alpha, table.e0, table.tau)
    else:
        cycle_tables = (0.0, 0.0, 0, np.zeros(2), np.zeros(2), np.zeros(2))
    setup = (float(dx), float(cfl), float(inflow), float(src_total), BOTTOMS.index(bottom), float(floor), float(tail),
             float(closure.velocity), expo, int(whole), int(rest), float(closure.erosion_rate),
             float(closure.deposition_rate), closure.scaling == "bcre", cycles, single, tan_star, tan_star,
             look_sed.start, look_sed.inv, look_sed.last, thresholds, float(closure.r_floor), *cycle_tables,
             float(closure.params.mu_eff), float(closure.params.phi_sol))
    return buffers, setup


def simulate(h0, R0, dx, t_end, closure=Closure(), *, inflow=0.0, feed=None, bottom="edge", floor=0.0,
             bottom_slope=None, cfl=0.9, saves=101, progress=False, max_steps=50_000_000, method="auto"):
    """Integrate the depth-averaged equations from (h0, R0) to t_end.

    Parameters
    ----------
    h0, R0 : array-like
        Initial bed height and rolling thickness in each cell (x = (i + 1/2) dx). [d]
    dx : float
        Cell width, > 0. [d]
    t_end : float
        Final time, > 0. [sqrt(d/g)]
    closure : Closure
    inflow : float
        Flux Q >= 0 entering through the top face x = 0. [d sqrt(g d)]
    feed : array-like, optional
        Source S_i >= 0 per cell added to R (a refill region), [d / sqrt(d/g)]; counted as inflow.
    bottom : {"edge", "open", "wall"}
        The face at x = N dx. "edge": free outflow over a drop to a floor at height ``floor`` (a heap
        on a table, the DEM box's exit); "open": free outflow, the bed continuing beyond at
        ``bottom_slope`` (default: the initial slope of the last face); "wall": no outflow, grains
        reaching the wall stop there (they join the bed of the last cell).
    floor : float
        Height of the floor beyond an "edge". [d]
    bottom_slope : float, optional
        tan of the bed angle beyond an "open" bottom. [-]
    cfl : float
        Courant number in (0, 1].
    saves : int
        Number of equally spaced saved times (t = 0 and t_end included), >= 2.
    progress : bool
        Show a progress bar on stderr.
    max_steps : int
        Refuse to run past this many steps.
    method : {"auto", "numba", "numpy"}
        How the steps are computed; the same scheme either way, results equal to round-off.
        "numba": the steps compiled, a few passes over the cells each (``granflow.continuum._kernel``;
        about 5x the numpy path per CPU second; the first call in a fresh environment compiles it,
        a few seconds, cached on disk). "numpy": whole-array operations, the reference. "auto":
        numba where it imports.

    Returns
    -------
    FlowResult

    Raises
    ------
    ValueError
        A parameter out of range (named with its value), or a run needing more than max_steps.
    """
    h, r = _check_fields(h0, R0)
    n = h.size
    for name, value in (("dx", dx), ("t_end", t_end)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r} must be a finite number > 0")
    if not (0.0 < cfl <= 1.0):
        raise ValueError(f"cfl = {cfl!r} must lie in (0, 1]")
    if not (math.isfinite(inflow) and inflow >= 0):
        raise ValueError(f"inflow = {inflow!r} must be a finite flux >= 0")
    if bottom not in BOTTOMS:
        raise ValueError(f"bottom = {bottom!r} must be one of {BOTTOMS}")
    if method not in METHODS:
        raise ValueError(f"method = {method!r} must be one of {METHODS}")
    if int(saves) != saves or saves < 2:
        raise ValueError(f"saves = {saves!r} must be an integer >= 2")
    src = np.zeros(n) if feed is None else np.asarray(feed, dtype=float)
    if src.shape != (n,) or np.any(src < 0) or not np.all(np.isfinite(src)):
        raise ValueError("feed must hold one finite source >= 0 per cell")
    if bottom == "open":
        tail = (h[-2] - h[-1]) / dx if bottom_slope is None else float(bottom_slope)
    dx = float(dx)
    u0, expo = closure.velocity, closure.exponent
    grid, tsed, tero = threshold_table(closure)
    single = closure.angles == "single"
    look_sed, look_ero = _Lookup(grid, tsed), _Lookup(grid, tero)
    if single:
        tsed_c = tero_c = math.tan(math.radians(closure.theta_star))
    bcre = closure.scaling == "bcre"
    cycles = closure.deposition == "cycles"
    table = CyclesTable(closure.params, closure.r_floor) if cycles else None
    v_ero, v_dep = closure.erosion_rate, closure.deposition_rate
    src_total = float(src.sum()) * dx

    save_t = np.linspace(0.0, float(t_end), int(saves))
    hs = np.empty((saves, n))
    rs = np.empty((saves, n))
    mass = np.empty(saves)
    ins = np.empty(saves)
    outs = np.empty(saves)
    flux = np.empty(n + 1)
    ghost = np.empty(n + 1)  # h_{i+1} for i = 0..n-1, then unused
    t = 0.0
    mass_in = 0.0
    mass_out = 0.0
    steps = 0
    k = 0
    bar = _Progress(progress, float(t_end))

    def record(k):
        hs[k] = h
        rs[k] = r
        mass[k] = (h.sum() + r.sum()) * dx
        ins[k] = mass_in
        outs[k] = mass_out

    record(0)
    k = 1
    kernel = None if method == "numpy" else _kernel()
    if method == "numba" and kernel is None:
        raise ValueError("method = 'numba' needs numba, which does not import here; use method='numpy'")
    if kernel is not None and cycles and closure.r_floor >= table.grid[-1]:
        kernel = None  # the cycles table's grid is empty or reversed: only the reference handles it
    if kernel is not None:
        buffers, setup = _kernel_arguments(closure, n, dx, cfl, inflow, src, src_total, bottom, floor,
                                           tail if bottom == "open" else 0.0, look_sed, look_ero, table)
        # with a progress bar, the compiled loop returns every `chunk` steps to show it (it resumes
        # exactly where it stopped: the same steps as one call)
        chunk = max(100, PROGRESS_WORK // n) if progress else int(max_steps) + 1
        while k < saves:
            t, steps, mass_in, mass_out, status = kernel.advance(
                h, r, *buffers, t, float(save_t[k]), steps, min(int(max_steps), steps + chunk), mass_in, mass_out,
                *setup)
            if status == kernel.MAX_STEPS:
                if steps >= max_steps:
                    bar.close()
                    raise ValueError(f"max_steps = {max_steps} reached at t = {t:g} of t_end = {t_end:g}")
                bar.update(t)
                continue
            record(k)
            k += 1
            bar.update(t)
    while k < saves:
        # fluxes through the faces: inflow at x = 0, upwind q(R_i) at face i+1/2
        flux[0] = inflow
        q = _power(r, expo + 1.0)
        q *= u0
        flux[1:] = q
        if bottom == "wall":
            flux[n] = 0.0
        # characteristic speeds and the time step
        rmax = float(r.max())
        c_r = (expo + 1.0) * u0 * rmax ** expo if rmax > 0 else (u0 if expo == 0 else 0.0)
        c_h = max(v_ero, 0.0 if cycles else v_dep) * (max(rmax, 1.0) if bcre else 1.0)
        c = max(c_r, c_h, 1e-12)
        dt = cfl * dx / c
        last = False
        if t + dt >= save_t[k] - 1e-12 * max(1.0, save_t[k]):
            dt = save_t[k] - t
            last = True
        if steps >= max_steps:
            bar.close()
            raise ValueError(f"max_steps = {max_steps} reached at t = {t:g} of t_end = {t_end:g}")
        # transport (and feed)
        rstar = r - (dt / dx) * (flux[1:] - flux[:-1])
        if feed is not None:
            rstar += dt * src
        # bed slope on each cell's downhill face
        ghost[:-2] = h[1:]
        if bottom == "edge":
            ghost[n - 1] = floor
        elif bottom == "open":
            ghost[n - 1] = h[-1] - dx * tail
        else:
            ghost[n - 1] = h[-1]
        s = (h - ghost[:n]) / dx
        if single:
            ts, te = tsed_c, tero_c
        else:
            where = look_sed.locate(r)
            ts = look_sed.at(where)
            te = look_ero.at(where)
        # erosion: rate v_ero (s - tan theta_ero), never past the threshold in one step
        excess = s - te
        np.maximum(excess, 0.0, out=excess)
        ero = excess * (v_ero * dt)
        if bcre:
            ero *= r
        np.minimum(ero, excess * dx, out=ero)
        # deposition: never past the threshold, never more than the rolling grains present
        deficit = ts - s
        np.maximum(deficit, 0.0, out=deficit)
        if cycles:
            dep = np.zeros(n)
            m = (deficit > 0) & (r > 0)
            if m.any():
                theta = np.degrees(np.arctan(s[m]))
                rate = table.rate(theta, np.maximum(r[m], closure.r_floor), v_dep)
                dep[m] = np.nan_to_num(rate, nan=0.0, posinf=0.0) * dt
        else:
            dep = deficit * (v_dep * dt)
            if bcre:
                dep *= r
        np.minimum(dep, deficit * dx, out=dep)
        np.minimum(dep, np.maximum(rstar, 0.0), out=dep)
        exchange = ero - dep
        h -= exchange
        r = rstar + exchange
        if bottom == "wall":  # grains reaching the wall stop there
            h[-1] += r[-1]
            r[-1] = 0.0
        np.maximum(r, 0.0, out=r)  # clears round-off negatives (below 1e-15 d)
        mass_in += dt * (inflow + src_total)
        mass_out += dt * flux[n]
        t = save_t[k] if last else t + dt
        steps += 1
        bar.update(t)
        if last:
            record(k)
            k += 1
            bar.update(t)
    bar.close()
    x = (np.arange(n) + 0.5) * dx
    return FlowResult(x=x, times=save_t, h=hs, R=rs, mass=mass, inflow=ins, outflow=outs, steps=steps,
                      closure=closure, bottom=bottom)
