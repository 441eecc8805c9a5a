"""The solver's time steps compiled with numba: a few simple passes over the cells per step.

The same scheme, step for step and operation for operation, as the numpy reference path of
:func:`granflow.continuum.solver.simulate` (``method="numpy"``): the results agree to round-off
(tests/test_continuum.py checks 1e-12 on fed heaps, a release and a fed box; most runs agree to the
last bit). It exists for speed only. Where the reference spends its time (profiled with py-spy on
10^4 cells: some forty whole-array operations per step, none above 8 %, the fancy-indexed table
look-ups the largest), this path has no temporary arrays, keeps the time loop between two saved
times in compiled code, computes the fluxes inside the update (at 10^4 cells the arrays outgrow
the L2 cache: fewer passes move less memory), and writes each pass so that LLVM vectorizes it: no
branch inside the loops except loop-invariant ones (absent factors are multiplications by an exact
1.0, a missing feed an exact + 0), table positions as int32 (AVX2 converts those, not int64), and
the scalar work (the table gather, the cycles law's logarithms) in a pass of its own.

Imported lazily by the solver; importing it needs numba (a dependency of granflow). The first call
in a fresh environment compiles the kernel (about 3 s of CPU), cached on disk afterwards.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# bottom codes (the order of granflow.continuum.solver.BOTTOMS)
EDGE, OPEN, WALL = 0, 1, 2

# what advance() reports
DONE, MAX_STEPS = 0, 1


@numba.njit(cache=True, error_model="numpy", inline="always")
def _exchange(ri, s, rstar, ts, te, ero_dt, dep_dt, dx, bcre, cycles, dep_cycles):
    """Amount moved from the bed to the rolling layer in one cell and one step (the reference's rules)."""
    # erosion: rate v_ero (s - tan theta_ero), never past the threshold in one step
    excess = s - te
    if excess < 0.0:
        excess = 0.0
    ero = excess * ero_dt
    ero *= ri if bcre else 1.0
    cap = excess * dx
    if cap < ero:
        ero = cap
    # deposition: never past the threshold, never more than the rolling grains present
    deficit = ts - s
    if deficit < 0.0:
        deficit = 0.0
    dep = deficit * dep_dt
    dep *= ri if bcre else 1.0
    dep = dep_cycles if cycles else dep
    cap = deficit * dx
    if cap < dep:
        dep = cap
    present = rstar if rstar > 0.0 else 0.0
    if present < dep:
        dep = present
    return ero - dep


@numba.njit(cache=True, error_model="numpy")
def _cycles_rate(s, r, k_dep, c_start, c_inv, c_last, alpha_t, e0_t, tau_t, sin_sol, sol, atan_mu, hypot_mu, mu_eff):
    """Deposition rate of the cycles law at bed slope s and (floored) thickness r, 0 where it is NaN or inf.

    The reference's CyclesTable.rate (alpha, E0, tau interpolated in R; n_c of arrest_cycles from
    Eq. (5) iterated; kinetic gain Eq. (3), barrier Eq. (1) clipped at the cycle's ends), then
    nan_to_num(nan=0, posinf=0). sol = phi_sol in radians, sin_sol its sine, atan_mu = arctan(mu_eff),
    hypot_mu = sqrt(1 + mu_eff^2).
    """
    theta = math.degrees(math.atan(s))
    if theta < 0.0:
        theta = 0.0
    elif theta > 90.0:
        theta = 90.0
    pos = (r - c_start) * c_inv
    if pos < 0.0:
        pos = 0.0
    elif pos > c_last + 1.0:
        pos = c_last + 1.0
    j = int(pos)
    if j > c_last:
        j = c_last
    frac = pos - j
    alpha = alpha_t[j] + (alpha_t[j + 1] - alpha_t[j]) * frac
    e0 = e0_t[j] + (e0_t[j + 1] - e0_t[j]) * frac
    tau = tau_t[j] + (tau_t[j + 1] - tau_t[j]) * frac
    if not (math.isfinite(e0) and alpha > 0.0 and alpha < 1.0):
        return 0.0  # no cycle count: NaN, cleared to 0
    t = math.radians(theta)
    gain = 2.0 * r * (math.sin(t) - mu_eff * math.cos(t)) * sin_sol  # Eq. (3)
    e_inf = alpha * gain / (1.0 - alpha)
    shifted = t - atan_mu
    scale = r * hypot_mu
    if shifted < -sol:
        barrier = -2.0 * scale * math.sin(shifted) * sin_sol
    else:
        barrier = scale * (1.0 - math.cos(sol - min(shifted, sol)))  # Eq. (1)
    if e_inf >= barrier:
        return 0.0  # never stops
    if barrier >= e0:
        n_c = 0.0
    else:
        n_c = math.log((barrier - e_inf) / (e0 - e_inf)) / math.log(alpha)
    rate = k_dep / ((n_c + 1.0) * tau)
    if not math.isfinite(rate):
        return 0.0
    return rate


@numba.njit(cache=True, error_model="numpy")
def _largest(r):
    """max(0, max r)."""
    m = 0.0
    for i in range(r.size):
        if r[i] > m:
            m = r[i]
    return m


@numba.njit(cache=True, error_model="numpy", inline="always")
def _power_quarters(ri, use0, use2, use3, use4, use_root, use_quarter):
    """r^p as the reference's _power: whole factors r, then sqrt(r), sqrt(sqrt(r)); absent ones are exact * 1.0."""
    root = math.sqrt(ri)
    out = ri if use0 else 1.0
    out *= ri if use2 else 1.0
    out *= ri if use3 else 1.0
    out *= ri if use4 else 1.0
    out *= root if use_root else 1.0
    out *= math.sqrt(root) if use_quarter else 1.0
    return out


@numba.njit(cache=True, error_model="numpy", inline="always")
def _update(h, r, src, sed, ero, work, i, s, face_in, face_out, dt, lam, ero_dt, dep_dt, dx, bcre, cycles):
    """One cell of the update: transport through its two faces, feed, exchange at bed slope s; returns R before clearing."""
    ri = r[i]
    rstar = ri - lam * (face_out - face_in)
    rstar += dt * src[i]  # src is 0 without a feed: adds an exact 0
    exchange = _exchange(ri, s, rstar, sed[i], ero[i], ero_dt, dep_dt, dx, bcre, cycles, work[i] * dt)
    h[i] -= exchange
    raw = rstar + exchange
    r[i] = raw if raw > 0.0 else 0.0  # clears round-off negatives (below 1e-15 d)
    return raw


@numba.njit(cache=True, error_model="numpy")
def advance(h, r, q, sed, ero, work, row, frac, src, t, t_stop, steps, max_steps, mass_in, mass_out,
            dx, cfl, inflow, src_total, bottom, floor, tail, u0, expo, whole, rest, v_ero, v_dep,
            bcre, cycles, single, tsed_c, tero_c, start, inv, last, table,
            r_floor, c_start, c_inv, c_last, alpha_t, e0_t, tau_t, mu_eff, phi_sol):
    """Step (h, r) in place from t to t_stop, exactly as the reference loop does between two saves.

    Scratch buffers: q (n + 1 faces; used where p is no whole number of quarters), sed, ero, work,
    frac (float, n cells), row (int32, n cells). ``table`` holds, per interval of the thresholds' R
    grid (start, 1 / spacing ``inv``, ``last + 1`` intervals): tan theta_sed, its step to the next
    node, tan theta_ero, its step.

    Each step, from the old R: its largest value (the time step); the table positions (vectorized);
    the thresholds gathered from the table and, for the cycles law, its deposition rate where it
    acts (one scalar pass); then the update (vectorized), which computes the fluxes q(R) as it goes.
    Returns (t, steps, mass_in, mass_out, status): status DONE at t = t_stop, MAX_STEPS where
    ``steps`` reached ``max_steps`` first (t is then the time reached).
    """
    n = h.size
    p = expo + 1.0
    top = last + 1.0
    c_h_rate = max(v_ero, 0.0 if cycles else v_dep)
    sol = math.radians(phi_sol)
    sin_sol = math.sin(sol)
    atan_mu = math.atan(mu_eff)
    hypot_mu = math.hypot(1.0, mu_eff)
    general = whole < 0
    use0, use2, use3, use4 = whole >= 1, whole >= 2, whole >= 3, whole >= 4
    use_root, use_quarter = rest >= 2, rest % 2 == 1
    if single:  # the single-angle closure needs no table (and has no cycles law: Closure refuses it)
        for i in range(n):
            sed[i] = tsed_c
            ero[i] = tero_c
    if not cycles:
        for i in range(n):
            work[i] = 0.0
    while True:
        if bottom == EDGE:
            below = floor
        elif bottom == OPEN:
            below = h[n - 1] - dx * tail
        else:
            below = h[n - 1]
        # pass 1, from the old R: its largest value; tan theta_sed(R), tan theta_ero(R) interpolated;
        # the cycles law's deposition rate (per unit time) where it acts (below theta_sed, R > 0)
        rmax = _largest(r)
        if not single:
            for i in range(n):  # vectorized: positions in int32 (AVX2 converts those, not int64)
                pos = (r[i] - start) * inv
                if pos < 0.0:
                    pos = 0.0
                if pos > top:
                    pos = top
                j = np.int32(pos)
                if j > last:
                    j = np.int32(last)
                row[i] = j
                frac[i] = pos - j
            for i in range(n):
                j = row[i]
                f = frac[i]
                ts = table[j, 1] * f + table[j, 0]
                sed[i] = ts
                ero[i] = table[j, 3] * f + table[j, 2]
                if cycles:
                    rate = 0.0
                    ri = r[i]
                    if ri > 0.0:
                        s = (h[i] - (h[i + 1] if i < n - 1 else below)) / dx
                        if ts - s > 0.0:
                            rate = _cycles_rate(s, max(ri, r_floor), v_dep, c_start, c_inv, c_last, alpha_t,
                                                e0_t, tau_t, sin_sol, sol, atan_mu, hypot_mu, mu_eff)
                    work[i] = rate
        # time step from the characteristic speeds
        if rmax > 0:
            c_r = p * u0 * rmax ** expo
        else:
            c_r = u0 if expo == 0 else 0.0
        c_h = c_h_rate * (max(rmax, 1.0) if bcre else 1.0)
        dt = cfl * dx / max(c_r, c_h, 1e-12)
        final = False
        if t + dt >= t_stop - 1e-12 * max(1.0, t_stop):
            dt = t_stop - t
            final = True
        if steps >= max_steps:
            return t, steps, mass_in, mass_out, MAX_STEPS
        lam = dt / dx
        ero_dt = v_ero * dt
        dep_dt = v_dep * dt
        if general:
            for i in range(n):
                q[i + 1] = r[i] ** p * u0
        # pass 2, the update: the flux q(R_i) through face i+1/2 from the old R_i (carried to the next
        # cell as its inflow), the slope on the downhill face from h[i + 1] before its own update
        face_in = inflow
        if general:
            for i in range(n - 1):
                _update(h, r, src, sed, ero, work, i, (h[i] - h[i + 1]) / dx, face_in, q[i + 1], dt, lam,
                        ero_dt, dep_dt, dx, bcre, cycles)
                face_in = q[i + 1]
        else:
            for i in range(n - 1):
                face_out = _power_quarters(r[i], use0, use2, use3, use4, use_root, use_quarter) * u0
                _update(h, r, src, sed, ero, work, i, (h[i] - h[i + 1]) / dx, face_in, face_out, dt, lam,
                        ero_dt, dep_dt, dx, bcre, cycles)
                face_in = face_out
        i = n - 1
        if bottom == WALL:
            face_out = 0.0
        elif general:
            face_out = q[n]
        else:
            face_out = _power_quarters(r[i], use0, use2, use3, use4, use_root, use_quarter) * u0
        raw = _update(h, r, src, sed, ero, work, i, (h[i] - below) / dx, face_in, face_out, dt, lam,
                      ero_dt, dep_dt, dx, bcre, cycles)
        if bottom == WALL:  # grains reaching the wall stop there (all of them: mass to round-off)
            h[i] += raw
            r[i] = 0.0
        mass_in += dt * (inflow + src_total)
        mass_out += dt * face_out
        t = t_stop if final else t + dt
        steps += 1
        if final:
            return t, steps, mass_in, mass_out, DONE
