"""One row's EDRES evaluation, compiled: :meth:`..stepper.RoverSim._evaluate_edres` per rover.

Statics of the weight with the lift-off set (:func:`.statics.solve_contact_forces`), the
first-order wheel response of each wheel (:func:`.wheel.wheel_response`), the
traction-limited re-solves (a saturated wheel gives only ``F(1, xi)`` along its demand; a
row iterates until no new wheel saturates and its capacities were refreshed once, exactly as
the numpy reference does row by row), the hub velocities and the least-squares twist
(:func:`twist_fit`, ``RoverSim._twist``), and the drive fields; everything lands in one
:data:`.layout.EVAL_DTYPE` record.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .statics import STATICS_WORK, chol_solve6, solve_contact_forces
from .wheel import _sign, saturation_force_at, wheel_response

__all__ = ["EDRES_WORK", "EDRES_FLAGS", "twist_fit", "evaluate_edres_row"]

#: float64 scratch of :func:`evaluate_edres_row` (statics work, then its own arrays).
EDRES_WORK = STATICS_WORK + 6 + 18 + 18 + 18 + 18 + 6 + 36 + 6
#: u1 scratch of :func:`evaluate_edres_row` (two loaded sets).
EDRES_FLAGS = 12


@nb.njit(cache=True)
def twist_fit(v_hub, hubs, com, loaded, M, rhs, out):
    """Least-squares rigid fit ``v_i = V + Omega x r_i`` (``r_i = hubs_i - com``) over the
    loaded wheels, normal equations with the relative Tikhonov floor ``1e-12 trace + 1e-300``
    (``RoverSim._twist``). ``M`` (6, 6), ``rhs`` (6,) scratch; ``out`` (6,): (V at G, Omega)."""
    for a in range(6):
        rhs[a] = 0.0
        for c in range(6):
            M[a, c] = 0.0
    for i in range(6):
        if not loaded[i]:
            continue
        r0 = hubs[i, 0] - com[0]
        r1 = hubs[i, 1] - com[1]
        r2 = hubs[i, 2] - com[2]
        # rows [I, X] with X = -[r]x (so X Omega = Omega x r)
        X00, X01, X02 = 0.0, r2, -r1
        X10, X11, X12 = -r2, 0.0, r0
        X20, X21, X22 = r1, -r0, 0.0
        v0, v1, v2 = v_hub[i, 0], v_hub[i, 1], v_hub[i, 2]
        M[0, 0] += 1.0
        M[1, 1] += 1.0
        M[2, 2] += 1.0
        # upper-right block I^T X = X, lower-left X^T
        M[0, 3] += X00
        M[0, 4] += X01
        M[0, 5] += X02
        M[1, 3] += X10
        M[1, 4] += X11
        M[1, 5] += X12
        M[2, 3] += X20
        M[2, 4] += X21
        M[2, 5] += X22
        M[3, 3] += X00 * X00 + X10 * X10 + X20 * X20
        M[3, 4] += X00 * X01 + X10 * X11 + X20 * X21
        M[3, 5] += X00 * X02 + X10 * X12 + X20 * X22
        M[4, 4] += X01 * X01 + X11 * X11 + X21 * X21
        M[4, 5] += X01 * X02 + X11 * X12 + X21 * X22
        M[5, 5] += X02 * X02 + X12 * X12 + X22 * X22
        rhs[0] += v0
        rhs[1] += v1
        rhs[2] += v2
        rhs[3] += X00 * v0 + X10 * v1 + X20 * v2
        rhs[4] += X01 * v0 + X11 * v1 + X21 * v2
        rhs[5] += X02 * v0 + X12 * v1 + X22 * v2
    for a in range(6):
        for c in range(a + 1, 6):
            M[c, a] = M[a, c]
    tr = 0.0
    for a in range(6):
        tr += M[a, a]
    eps = 1e-12 * tr + 1e-300
    for a in range(6):
        M[a, a] += eps
    chol_solve6(M, rhs, out)


@nb.njit(cache=True)
def evaluate_edres_row(rover, opts, soils, pl, omega, ev, work, flags):
    """EDRES evaluation of one rover at its placement ``pl`` (PLACEMENT_DTYPE record) with
    wheel rates ``omega`` (6,) rad/s: writes every field of the EVAL_DTYPE record ``ev``.
    ``rover``: ROVER_DTYPE record; ``opts``: OPTIONS_DTYPE record; ``soils``: SOIL_DTYPE
    table (``pl.soil_index`` indexes it); ``work``: EDRES_WORK floats, ``flags``: EDRES_FLAGS uint8."""
    R = rover.radius
    b = rover.width
    g = rover.g
    slide = opts.slide_speed
    sw = work[0:STATICS_WORK]
    o = STATICS_WORK
    wrench = work[o : o + 6]
    o += 6
    fval = work[o : o + 18].reshape(6, 3)
    o += 18
    fmask = work[o : o + 18].reshape(6, 3)
    o += 18
    tf = work[o : o + 18].reshape(6, 3)
    o += 18
    bal_f = work[o : o + 18].reshape(6, 3)
    o += 18
    tact = flags[0:6]
    bal_loaded = flags[6:12]
    fixed = work[o : o + 6]
    o += 6
    M = work[o : o + 36].reshape(6, 6)
    o += 36
    rhs = work[o : o + 6]
    for k in range(6):
        wrench[k] = 0.0
    wrench[2] = rover.mass * g
    forces = ev.forces
    loaded = ev.loaded
    for i in range(6):
        loaded[i] = pl.in_reach[i]
        fixed[i] = 0.0
        for c in range(3):
            fmask[i, c] = 0.0
            fval[i, c] = 0.0
    stable, res = solve_contact_forces(
        pl.contacts, pl.com, pl.frames, wrench, loaded, fmask, fval, forces, sw
    )
    ev.stable = stable
    ev.residual = res
    for i in range(6):
        wheel_response(
            forces[i, 0],
            forces[i, 1],
            forces[i, 2],
            omega[i],
            soils[pl.soil_index[i]],
            R,
            b,
            g,
            slide,
            False,
            ev,
            i,
        )
    # the balanced solution (the last traction solve that held the wrench)
    bal_stable = stable
    for i in range(6):
        bal_loaded[i] = loaded[i]
        for c in range(3):
            bal_f[i, c] = forces[i, c]
    limited = False
    for it in range(opts.traction_iters):
        newsat = False
        anyfixed = False
        for i in range(6):
            if ev.saturated[i] and loaded[i] and fixed[i] == 0.0:
                newsat = True
            if fixed[i] != 0.0:
                anyfixed = True
        if not newsat and (it > 1 or not anyfixed):
            break
        for i in range(6):
            if ev.saturated[i] and loaded[i]:
                fixed[i] = 1.0
        # what each fixed wheel can give, along its demand
        for i in range(6):
            fts = ev.F_t_shear[i]
            fls = ev.F_l_shear[i]
            Fs = math.hypot(fts, fls)
            soil = soils[pl.soil_index[i]]
            cap = saturation_force_at(ev.xi[i], forces[i, 0], ev.sinkage[i], soil, R, b)
            unit_t = fts / Fs if Fs > 0 else 0.0
            unit_l = fls / Fs if Fs > 0 else 0.0
            fval[i, 0] = 0.0
            fval[i, 1] = cap * unit_t - ev.R_r[i] * _sign(omega[i])
            fval[i, 2] = cap * unit_l + _sign(fls) * ev.R_b[i] if fls != 0 else forces[i, 2]
            fmask[i, 0] = 0.0
            fmask[i, 1] = fixed[i]
            fmask[i, 2] = fixed[i]
            tact[i] = pl.in_reach[i]
        tstable, tres = solve_contact_forces(
            pl.contacts, pl.com, pl.frames, wrench, tact, fmask, fval, tf, sw
        )
        ok = tstable or not bal_stable  # infeasible: fall back to the balanced loads
        if not ok:
            limited = True
        for i in range(6):
            if ok:
                loaded[i] = tact[i]
                for c in range(3):
                    forces[i, c] = tf[i, c]
            else:
                loaded[i] = bal_loaded[i]
                forces[i, 0] = bal_f[i, 0]
                for c in range(1, 3):
                    forces[i, c] = fval[i, c] if fixed[i] != 0.0 else 0.0
            if not loaded[i]:
                for c in range(3):
                    forces[i, c] = 0.0
        if ok:
            ev.stable = tstable
            ev.residual = tres
            bal_stable = tstable
            for i in range(6):
                bal_loaded[i] = tact[i]
                for c in range(3):
                    bal_f[i, c] = tf[i, c]
        else:
            ev.stable = False
            if math.isnan(tres):
                ev.residual = 0.0
            elif math.isinf(tres):
                ev.residual = 1.7976931348623157e308
            else:
                ev.residual = tres
        for i in range(6):
            wheel_response(
                forces[i, 0],
                forces[i, 1],
                forces[i, 2],
                omega[i],
                soils[pl.soil_index[i]],
                R,
                b,
                g,
                slide,
                fixed[i] != 0.0 and loaded[i] != 0,
                ev,
                i,
            )
    ev.stable = ev.stable and not limited
    ev.traction_limited = limited
    # hub velocities along (t, l) of the loaded wheels, and the rigid twist at G
    hv = ev.hub_velocity
    for i in range(6):
        for c in range(3):
            if loaded[i]:
                hv[i, c] = ev.v_t[i] * pl.frames[i, 1, c] + ev.v_l[i] * pl.frames[i, 2, c]
            else:
                hv[i, c] = 0.0
    twist_fit(hv, pl.hubs, pl.com, loaded, M, rhs, ev.twist)
    for i in range(6):
        tq = R * ev.F_t_shear[i]
        ev.torque[i] = tq
        ev.wheel_rate[i] = omega[i]
        ev.power[i] = tq * omega[i]
        ev.motor_limited[i] = 0
        ev.dig_in_target[i] = 0.0
        ev.dig_in_speed[i] = 0.0
        ev.dig_in_length[i] = 0.0
        ev.dig_in_capped[i] = 0
    ev.newton_iterations = 0


@nb.njit(cache=True)
def evaluate_edres_rows(rovers, opts1, soils, pls, omega, evs):
    """:func:`evaluate_edres_row` over the rows of a batch (for tests and the numpy bridge);
    ``opts1`` a 1-element OPTIONS_DTYPE array."""
    work = np.empty(EDRES_WORK)
    flags = np.empty(EDRES_FLAGS, dtype=np.uint8)
    o = opts1[0]
    for r in range(pls.shape[0]):
        evaluate_edres_row(rovers[r], o, soils, pls[r], omega[r], evs[r], work, flags)
