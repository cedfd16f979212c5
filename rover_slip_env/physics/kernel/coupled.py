"""Compiled coupled-model evaluation (``-v1``), one rover (row) per call.

:func:`coupled_eval_row` is one row of :meth:`..stepper.RoverSim._evaluate_coupled`: the
weight-only statics (the initial lift-off set and the rest start's loads), the warm start from
``STATE_DTYPE.warm_*`` (under a changed command its twist or rest, whichever leaves the smaller
residual) or the cold start from the EDRES evaluation, the motor-limit keep rule,
:func:`..coupled.solve_coupled` (Levenberg-Marquardt passes over the lift-off active set, the
restart from rest, the undamped Newton polish, the slide-back rule, ``traction_limited``,
``motor_limited``, residual and iteration count), the drive fields and the dig-in law, the hub
velocities and the twist. It reproduces the numpy reference's control flow per row; the model,
its equations and its departures from the paper are documented once, in
:mod:`..coupled` and ``docs/coupled-model.md``. Per-wheel law: :mod:`.wheel_forward`.

All functions are ``@nb.njit(cache=True, error_model="numpy")`` (no fastmath; numpy's
semantics for a division by zero, as the reference). The record scratch (one context record,
four iterate records, ~6 kB: :func:`make_scratch`) is the caller's, one per thread, reused row
after row; a call allocates only a few small float arrays. (Allocating the record scratch inside
the callee breaks when the caller is a cached function: numba 0.68 then reads out of bounds.)

Agreement with the numpy reference: the two differ only in rounding (summation order, the
12 x 12 solves: Gaussian elimination with partial pivoting here, LAPACK there), so converged
rows agree to rounding after the polish step (the solver stops at 1e-10 of M g, the polish
takes converged rows to ~1e-15; ``tests/test_kernel_coupled.py`` compares twist, loads and
rates to 1e-9); rows that end on a least-squares point (``traction_limited`` by the
slide-back rule) may take another accept/reject path at the rounding level of the merit and so
report a different iteration count and best residual (their slide-back twist and loads are
solved from rest and agree). ``tests/test_kernel_coupled.py`` states the tolerances.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..coupled import _FD_F, _FD_V, FB_EPS, LIMIT_TOL, MAX_ITER, NEWTON_TOL  # the reference's constants
from .statics import STATICS_WORK, solve_contact_forces
from .wheel_forward import (
    NW_FORCES,
    W_FL,
    W_FLS,
    W_FT,
    W_FTS,
    W_LAT,
    W_RB,
    W_RR,
    W_SAT,
    W_SIG,
    W_SLIP,
    W_TAU,
    W_Z,
    dig_in_target,
    kinematic_forces,
    kinematic_part,
    load_part,
    motor_torque_limit,
    relaxation_length,
    row_uses_stress_law,
)

__all__ = [
    "OK",
    "STRESS_LAW",
    "CTX_DTYPE",
    "ITER_DTYPE",
    "coupled_eval_row",
    "coupled_eval_rows",
    "fit_multipliers",
    "make_scratch",
]

#: Return codes of :func:`coupled_eval_row`.
OK = 0
#: A wheel of the row stands on a stress-law soil (``LAW_WONG_REECE``): nothing was written
#: (``out`` and the warm start are untouched); the caller evaluates the row with numpy.
STRESS_LAW = 1

_FMAX = 1.7976931348623157e308  # np.nan_to_num's replacement of inf

#: Per-row constants of one evaluation (:class:`..coupled._Ctx` of one row).
CTX_DTYPE = np.dtype(
    [
        ("bx", "f8", (3,)),
        ("by", "f8", (3,)),
        ("nz", "f8", (3,)),
        ("p", "f8", (6, 3)),  # m, contact points relative to G
        ("fr", "f8", (6, 3, 3)),  # rows n, t, l per wheel
        ("Kt", "f8", (6, 3)),  # contact velocity along t per unit (v_x, v_y, omega_z)
        ("Kl", "f8", (6, 3)),
        ("G", "f8", (3, 6)),  # out-of-plane rows of the Fn columns
        ("cmd", "f8", (6,)),  # rad/s
        ("sc", "f8", (6,)),  # sign of the command
        ("dig", "f8", (6,)),  # m, dig-in
        ("sidx", "i8", (6,)),  # soil-table index per wheel
        ("mg", "f8"),  # N
        ("L", "f8"),  # m
        ("R", "f8"),  # m
        ("b", "f8"),  # m
        ("g", "f8"),  # m/s^2
        ("v_eps", "f8"),  # m/s
        ("kappa", "f8"),  # -
        ("w_ref", "f8"),  # rad/s
        ("tau_ref", "f8"),  # N m
        ("hF", "f8"),  # N
        ("stall", "f8"),  # N m
        ("noload", "f8"),  # rad/s
        ("power", "f8"),  # W
    ]
)

#: One iterate of the solver: unknowns, scaled residuals, Jacobian and the per-wheel results.
ITER_DTYPE = np.dtype(
    [
        ("q", "f8", (12,)),  # v_x, v_y [m/s], omega_z [rad/s], lambda (3) [N], omega (6) [rad/s]
        ("r", "f8", (12,)),
        ("J", "f8", (12, 12)),
        ("W", "f8", (NW_FORCES, 6)),  # wheel_forward.W_* rows
        ("Fn", "f8", (6,)),  # N, G^T lambda over the active set
        ("vt", "f8", (6,)),  # m/s, contact-point velocity along t
        ("vl", "f8", (6,)),  # m/s, along l
        ("F", "f8", (3,)),  # N, net force minus the weight (world frame)
        ("LP", "f8", (6, 6)),  # the wheels' load parts (Fn+, z, R_r, R_b, F_m, l_c): wheel_forward.load_part
    ]
)


@nb.njit(cache=True, error_model="numpy")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@nb.njit(cache=True, error_model="numpy")
def _solve(A, b, n, x):
    """Solve ``A[:n, :n] x = b[:n]`` by Gaussian elimination with partial pivoting (A and b
    are overwritten); a zero pivot gives inf/nan, as LAPACK's gesv result would be unusable."""
    for k in range(n):
        piv = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                piv = i
        if piv != k:
            for j in range(n):
                A[k, j], A[piv, j] = A[piv, j], A[k, j]
            b[k], b[piv] = b[piv], b[k]
        akk = A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] / akk
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
                b[i] -= f * b[k]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * x[j]
        x[i] = s / A[i, i]


@nb.njit(cache=True, error_model="numpy")
def fit_multipliers(G, Fn, active, lam):
    """:func:`..coupled.fit_multipliers` for one row: the multipliers ``lam`` (3,) [N] whose
    minimum-norm loads ``G^T lam`` best fit ``Fn`` (6,) over the ``active`` wheels."""
    GG = np.empty((3, 3))
    rhs = np.empty(3)
    for i in range(3):
        for j in range(3):
            s = 0.0
            for w in range(6):
                if active[w]:
                    s += G[i, w] * G[j, w]
            GG[i, j] = s
        s = 0.0
        for w in range(6):
            if active[w]:
                s += G[i, w] * Fn[w]
        rhs[i] = s
    tr = GG[0, 0] + GG[1, 1] + GG[2, 2]
    for i in range(3):
        GG[i, i] += 1e-12 * tr
    _solve(GG, rhs, 3, lam)


@nb.njit(cache=True, error_model="numpy")
def _context(c, rover, opts, pl, state, omega):
    """Fill the context record ``c`` (:data:`CTX_DTYPE`) of one row (:class:`..coupled._Ctx`)."""
    rot = pl.rotation
    for x in range(3):
        c.bx[x] = rot[x, 0]
        c.by[x] = rot[x, 1]
        c.nz[x] = rot[x, 2]
    c.mg = rover.mass * rover.g
    c.R = rover.radius
    c.b = rover.width
    c.g = rover.g
    c.v_eps = opts.v_eps
    c.kappa = opts.compaction_fraction
    c.w_ref = rover.max_wheel_rate
    c.tau_ref = c.R * c.mg / 6.0
    c.hF = _FD_F * c.mg / 6.0
    c.stall = rover.stall_torque
    c.noload = rover.no_load_speed
    c.power = rover.motor_power
    L = 0.0
    for w in range(6):
        dx = pl.hubs[w, 0] - pl.origin[0]
        dy = pl.hubs[w, 1] - pl.origin[1]
        L = max(L, math.sqrt(dx * dx + dy * dy))
    c.L = max(L, 1e-3)
    for w in range(6):
        for x in range(3):
            c.p[w, x] = pl.contacts[w, x] - pl.com[x]
            for k in range(3):
                c.fr[w, k, x] = pl.frames[w, k, x]
        p0, p1, p2 = c.p[w, 0], c.p[w, 1], c.p[w, 2]
        u0, u1, u2 = _cross(c.nz[0], c.nz[1], c.nz[2], p0, p1, p2)  # nz x p
        for comp, K in ((1, c.Kt), (2, c.Kl)):
            e0, e1, e2 = c.fr[w, comp, 0], c.fr[w, comp, 1], c.fr[w, comp, 2]
            K[w, 0] = e0 * c.bx[0] + e1 * c.bx[1] + e2 * c.bx[2]
            K[w, 1] = e0 * c.by[0] + e1 * c.by[1] + e2 * c.by[2]
            K[w, 2] = e0 * u0 + e1 * u1 + e2 * u2
        n0, n1, n2 = c.fr[w, 0, 0], c.fr[w, 0, 1], c.fr[w, 0, 2]
        q0, q1, q2 = _cross(p0, p1, p2, n0, n1, n2)  # p x n
        c.G[0, w] = n0 * c.nz[0] + n1 * c.nz[1] + n2 * c.nz[2]
        c.G[1, w] = (q0 * c.bx[0] + q1 * c.bx[1] + q2 * c.bx[2]) / c.L
        c.G[2, w] = (q0 * c.by[0] + q1 * c.by[1] + q2 * c.by[2]) / c.L
        c.cmd[w] = omega[w]
        c.sc[w] = np.sign(omega[w])
        c.sidx[w] = pl.soil_index[w]
        c.dig[w] = state.dig_in[w]


@nb.njit(cache=True, error_model="numpy")
def _rows(c, f0, f1, f2, m0, m1, m2, out, col):
    """Project a (force, moment) pair to the six scaled equilibrium rows (in-plane first):
    ``out[0:6, col]``."""
    mg, mgL = c.mg, c.mg * c.L
    bx, by, nz = c.bx, c.by, c.nz
    out[0, col] = (f0 * bx[0] + f1 * bx[1] + f2 * bx[2]) / mg
    out[1, col] = (f0 * by[0] + f1 * by[1] + f2 * by[2]) / mg
    out[2, col] = (m0 * nz[0] + m1 * nz[1] + m2 * nz[2]) / mgL
    out[3, col] = (f0 * nz[0] + f1 * nz[1] + f2 * nz[2]) / mg
    out[4, col] = (m0 * bx[0] + m1 * bx[1] + m2 * bx[2]) / mgL
    out[5, col] = (m0 * by[0] + m1 * by[1] + m2 * by[2]) / mgL


@nb.njit(cache=True, error_model="numpy")
def _residual(c, soils, it, active, wk):
    """Residual and per-wheel results at ``it.q`` (:func:`..coupled._evaluate` with
    ``jac=False``), written into the iterate record ``it`` (with the wheels' load parts,
    ``it.LP``, which :func:`_jacobian` reads). ``wk`` (5, NW_FORCES) is scratch."""
    q = it.q
    x0, x1, x2 = q[0], q[1], q[2]
    lam0, lam1, lam2 = q[3], q[4], q[5]
    R, v_eps, kappa, g = c.R, c.v_eps, c.kappa, c.g
    F0 = F1 = F2 = 0.0
    M0 = M1 = M2 = 0.0
    for w in range(6):
        vt = c.Kt[w, 0] * x0 + c.Kt[w, 1] * x1 + c.Kt[w, 2] * x2
        vl = c.Kl[w, 0] * x0 + c.Kl[w, 1] * x1 + c.Kl[w, 2] * x2
        act = 1.0 if active[w] else 0.0
        Fn = (c.G[0, w] * lam0 + c.G[1, w] * lam1 + c.G[2, w] * lam2) * act
        held = c.cmd[w] == 0
        rim = R * (0.0 if held else q[6 + w])
        soil = soils[c.sidx[w]]
        Fs0 = Fn if active[w] else 0.0
        Fp, z, Rr, Rb, Fm, lc = load_part(Fs0, soil, R, c.b, g, c.dig[w], kappa)
        it.LP[0, w], it.LP[1, w], it.LP[2, w] = Fp, z, Rr
        it.LP[3, w], it.LP[4, w], it.LP[5, w] = Rb, Fm, lc
        kinematic_part(Fp, z, Rr, Rb, Fm, lc, soil, R, vt, vl, rim, v_eps, wk[0])
        for k in range(NW_FORCES):
            it.W[k, w] = wk[0, k]
        it.Fn[w] = Fn
        it.vt[w] = vt
        it.vl[w] = vl
        Ft, Fl = wk[0, W_FT], wk[0, W_FL]
        n, t, l = c.fr[w, 0], c.fr[w, 1], c.fr[w, 2]
        f0 = Fn * n[0] + Ft * t[0] + Fl * l[0]
        f1 = Fn * n[1] + Ft * t[1] + Fl * l[1]
        f2 = Fn * n[2] + Ft * t[2] + Fl * l[2]
        F0 += f0
        F1 += f1
        F2 += f2
        m0, m1, m2 = _cross(c.p[w, 0], c.p[w, 1], c.p[w, 2], f0, f1, f2)
        M0 += m0
        M1 += m1
        M2 += m2
    F2 -= c.mg
    it.F[0], it.F[1], it.F[2] = F0, F1, F2
    # the residual: the six scaled equilibrium rows (in-plane first), then the motor rows
    r = it.r
    mg, mgL = c.mg, c.mg * c.L
    bx, by, nz = c.bx, c.by, c.nz
    r[0] = (F0 * bx[0] + F1 * bx[1] + F2 * bx[2]) / mg
    r[1] = (F0 * by[0] + F1 * by[1] + F2 * by[2]) / mg
    r[2] = (M0 * nz[0] + M1 * nz[1] + M2 * nz[2]) / mgL
    r[3] = (F0 * nz[0] + F1 * nz[1] + F2 * nz[2]) / mg
    r[4] = (M0 * bx[0] + M1 * bx[1] + M2 * bx[2]) / mgL
    r[5] = (M0 * by[0] + M1 * by[1] + M2 * by[2]) / mgL
    # motor rows (smoothed Fischer-Burmeister; a wheel commanded to 0 is held at rest)
    for w in range(6):
        om = q[6 + w]
        if c.cmd[w] == 0:
            r[6 + w] = om / c.w_ref
        else:
            a, m, _, _, rho = _motor_terms(c, w, om, it.W[W_TAU, w])
            s = a + m
            if s > 0:
                r[6 + w] = (2 * a * m - FB_EPS**2) / (s + rho)
            else:
                r[6 + w] = s - rho


@nb.njit(cache=True, error_model="numpy", inline="always")
def _motor_terms(c, w, om, tau):
    """Wheel ``w``'s Fischer-Burmeister terms at rate ``om`` and torque ``tau``: ``(a, m,
    m_raw, dtlim, rho)`` (:func:`..coupled._evaluate`'s motor rows)."""
    sc = c.sc[w]
    tlim, dtlim = motor_torque_limit(om, c.stall, c.noload, c.power)
    a = (abs(c.cmd[w]) - sc * om) / c.w_ref
    m_raw = (tlim - sc * tau) / c.tau_ref
    m = 1e3 if np.isnan(m_raw) else min(m_raw, 1e3)
    rho = math.sqrt(a * a + m * m + FB_EPS**2)
    return a, m, m_raw, dtlim, rho


@nb.njit(cache=True, error_model="numpy")
def _jacobian(c, soils, it, active, wk, dF):
    """The Jacobian ``it.J`` at the iterate ``it`` that :func:`_residual` evaluated (its load
    parts, per-wheel results and velocities): forward differences of the wheel law in its
    four per-wheel inputs (Fn, v_t, v_l, R omega), analytic in the rest
    (:func:`..coupled._evaluate` with ``jac=True``). ``wk`` (5, NW_FORCES) and ``dF`` (3, 5,
    6) are scratch (the difference stack and the derivatives of Ft, Fl, torque)."""
    q = it.q
    R, v_eps, kappa, g = c.R, c.v_eps, c.kappa, c.g
    J = it.J
    for i in range(12):
        for j in range(12):
            J[i, j] = 0.0
    steps = (0.0, c.hF, _FD_V, _FD_V, _FD_V)
    for w in range(6):
        vt, vl, Fn = it.vt[w], it.vl[w], it.Fn[w]
        held = c.cmd[w] == 0
        rim = R * (0.0 if held else q[6 + w])
        soil = soils[c.sidx[w]]
        Fs1 = Fn + c.hF if active[w] else 0.0
        Fp, Rr, Rb, Fm, lc = it.LP[0, w], it.LP[2, w], it.LP[3, w], it.LP[4, w], it.LP[5, w]
        # the finite differences read Ft, Fl and the torque only
        Fp1, _, Rr1, Rb1, Fm1, lc1 = load_part(Fs1, soil, R, c.b, g, c.dig[w], kappa)
        kinematic_forces(Fp1, Rr1, Rb1, Fm1, lc1, soil, R, vt, vl, rim, v_eps, wk[1])
        kinematic_forces(Fp, Rr, Rb, Fm, lc, soil, R, vt + _FD_V, vl, rim, v_eps, wk[2])
        kinematic_forces(Fp, Rr, Rb, Fm, lc, soil, R, vt, vl + _FD_V, rim, v_eps, wk[3])
        kinematic_forces(Fp, Rr, Rb, Fm, lc, soil, R, vt, vl, rim + _FD_V, v_eps, wk[4])
        for k in range(1, 5):
            dF[0, k, w] = (wk[k, W_FT] - it.W[W_FT, w]) / steps[k]
            dF[1, k, w] = (wk[k, W_FL] - it.W[W_FL, w]) / steps[k]
            dF[2, k, w] = (wk[k, W_TAU] - it.W[W_TAU, w]) / steps[k]
    # Jacobian of the equilibrium rows
    for k in range(3):  # twist columns
        s0 = s1 = s2 = 0.0
        u0 = u1 = u2 = 0.0
        for w in range(6):
            t, l = c.fr[w, 1], c.fr[w, 2]
            dft = dF[0, 2, w] * c.Kt[w, k] + dF[0, 3, w] * c.Kl[w, k]
            dfl = dF[1, 2, w] * c.Kt[w, k] + dF[1, 3, w] * c.Kl[w, k]
            d0 = t[0] * dft + l[0] * dfl
            d1 = t[1] * dft + l[1] * dfl
            d2 = t[2] * dft + l[2] * dfl
            s0 += d0
            s1 += d1
            s2 += d2
            m0, m1, m2 = _cross(c.p[w, 0], c.p[w, 1], c.p[w, 2], d0, d1, d2)
            u0 += m0
            u1 += m1
            u2 += m2
        _rows(c, s0, s1, s2, u0, u1, u2, J, k)
    for k in range(3):  # multiplier columns
        s0 = s1 = s2 = 0.0
        u0 = u1 = u2 = 0.0
        for w in range(6):
            n, t, l = c.fr[w, 0], c.fr[w, 1], c.fr[w, 2]
            gw = c.G[k, w] * (1.0 if active[w] else 0.0)
            d0 = (n[0] + dF[0, 1, w] * t[0] + dF[1, 1, w] * l[0]) * gw
            d1 = (n[1] + dF[0, 1, w] * t[1] + dF[1, 1, w] * l[1]) * gw
            d2 = (n[2] + dF[0, 1, w] * t[2] + dF[1, 1, w] * l[2]) * gw
            s0 += d0
            s1 += d1
            s2 += d2
            m0, m1, m2 = _cross(c.p[w, 0], c.p[w, 1], c.p[w, 2], d0, d1, d2)
            u0 += m0
            u1 += m1
            u2 += m2
        _rows(c, s0, s1, s2, u0, u1, u2, J, 3 + k)
    for w in range(6):  # wheel-rate columns: each omega moves its own wheel only
        t, l = c.fr[w, 1], c.fr[w, 2]
        d0 = (t[0] * dF[0, 4, w] + l[0] * dF[1, 4, w]) * R
        d1 = (t[1] * dF[0, 4, w] + l[1] * dF[1, 4, w]) * R
        d2 = (t[2] * dF[0, 4, w] + l[2] * dF[1, 4, w]) * R
        m0, m1, m2 = _cross(c.p[w, 0], c.p[w, 1], c.p[w, 2], d0, d1, d2)
        _rows(c, d0, d1, d2, m0, m1, m2, J, 6 + w)
    # motor rows
    wr, tr = c.w_ref, c.tau_ref
    for w in range(6):
        om = q[6 + w]
        held = c.cmd[w] == 0
        sc = c.sc[w]
        a, m, m_raw, dtlim, rho = _motor_terms(c, w, om, it.W[W_TAU, w])
        da = 1.0 - a / rho
        dm = 1.0 - m / rho if m_raw < 1e3 else 0.0
        coef = 0.0 if held else dm * (-sc) / tr
        for k in range(3):
            J[6 + w, k] = coef * (dF[2, 2, w] * c.Kt[w, k] + dF[2, 3, w] * c.Kl[w, k])
            gw = c.G[k, w] * (1.0 if active[w] else 0.0)
            J[6 + w, 3 + k] = coef * (dF[2, 1, w] * gw)
        if held:
            dom = 1.0 / wr
        else:
            if np.isnan(dtlim):
                dt_ = 0.0
            elif np.isinf(dtlim):
                dt_ = _FMAX if dtlim > 0 else -_FMAX
            else:
                dt_ = dtlim
            dom = da * (-sc / wr) + (dm / tr) * (dt_ - sc * dF[2, 4, w] * R)
        J[6 + w, 6 + w] = dom


@nb.njit(cache=True, error_model="numpy")
def _evaluate(c, soils, it, active, wk, dF):
    """Residual, Jacobian and per-wheel results at ``it.q`` (:func:`..coupled._evaluate`
    with ``jac=True``): :func:`_residual`, then :func:`_jacobian`."""
    _residual(c, soils, it, active, wk)
    _jacobian(c, soils, it, active, wk, dF)


@nb.njit(cache=True, error_model="numpy")
def _copy_iter(src, dst):
    for i in range(12):
        dst.q[i] = src.q[i]
        dst.r[i] = src.r[i]
        for j in range(12):
            dst.J[i, j] = src.J[i, j]
    for k in range(NW_FORCES):
        for w in range(6):
            dst.W[k, w] = src.W[k, w]
    for w in range(6):
        dst.Fn[w] = src.Fn[w]
        dst.vt[w] = src.vt[w]
        dst.vl[w] = src.vl[w]
    for x in range(3):
        dst.F[x] = src.F[x]
    for k in range(6):
        for w in range(6):
            dst.LP[k, w] = src.LP[k, w]


@nb.njit(cache=True, error_model="numpy")
def _maxabs(r, k0):
    m = 0.0
    for i in range(k0, 12):
        m = max(m, abs(r[i]))
    return m


@nb.njit(cache=True, error_model="numpy")
def _sumsq(r, k0):
    s = 0.0
    for i in range(k0, 12):
        s += r[i] * r[i]
    return s


@nb.njit(cache=True, error_model="numpy")
def _lm(c, soils, cur, trial, active, iters, k0, wk, dF, A, gv, dx):
    """:func:`..coupled._lm` for one row: Levenberg-Marquardt with backtracking from the
    iterate ``cur`` (updated in place; ``trial`` is scratch). ``k0 = 0`` moves every unknown
    and drives every residual to 0; ``k0 = 3`` (the slide-back rule) holds the twist and
    solves the loads and wheel rates on residual rows 3..11. Returns ``iters`` plus the
    iterations made."""
    nc = 12 - k0
    merit = _sumsq(cur.r, k0)
    mu = 1e-8
    alpha = 1.0
    todo = not (_maxabs(cur.r, k0) <= NEWTON_TOL)
    vmax = c.w_ref * c.R + 10.0 * c.v_eps
    stall = 0
    J = cur.J
    for _ in range(MAX_ITER):
        if not todo:
            break
        J = cur.J
        dmax = -np.inf
        for a in range(nc):
            for b2 in range(a, nc):
                s = 0.0
                for i in range(k0, 12):
                    s += J[i, k0 + a] * J[i, k0 + b2]
                A[a, b2] = s
                A[b2, a] = s
            dmax = max(dmax, A[a, a])
        for a in range(nc):
            D = A[a, a] + 1e-12 * dmax + 1e-300
            A[a, a] += mu * D
            s = 0.0
            for i in range(k0, 12):
                s += J[i, k0 + a] * cur.r[i]
            gv[a] = s
        _solve(A, gv, nc, dx)
        dq = trial.q
        for i in range(k0):
            dq[i] = 0.0
        for a in range(nc):
            dq[k0 + a] = -dx[a]
        sp = max(math.sqrt(dq[0] * dq[0] + dq[1] * dq[1]), abs(dq[2]) * c.L)
        fac = min(1.0, vmax / max(sp, 1e-300))
        for i in range(12):
            dq[i] = cur.q[i] + dq[i] * fac * alpha
        _residual(c, soils, trial, active, wk)  # the Jacobian only where the step is taken
        mt = _sumsq(trial.r, k0)
        ok = np.isfinite(mt) and mt < merit
        tiny = ok and mt > merit * (1.0 - 1e-6)
        iters += 1
        if ok:
            _jacobian(c, soils, trial, active, wk, dF)
            _copy_iter(trial, cur)
            merit = mt
            mu = max(mu / 4.0, 1e-12)
            alpha = min(alpha * 2.0, 1.0)
        else:
            mu = mu * 2.0
            alpha = alpha * 0.5
        stall = 0 if (ok and not tiny) else stall + 1
        todo = not (_maxabs(cur.r, k0) <= NEWTON_TOL) and stall < 20
    return iters


@nb.njit(cache=True, error_model="numpy")
def coupled_eval_row(rover, opts, soils, pl, state, omega, ed, out, ctx, its):
    """One row of :meth:`..stepper.RoverSim._evaluate_coupled` (the coupled model's
    quasi-static evaluation at a placement); returns :data:`OK` or :data:`STRESS_LAW`.

    Arguments (records of :mod:`.layout`; SI units):

    * ``rover`` a ROVER_DTYPE record, ``opts`` an OPTIONS_DTYPE record (reads ``v_eps``,
      ``slide_speed`` and the dig-in law), ``soils`` the SOIL_DTYPE table that
      ``pl.soil_index`` indexes;
    * ``pl`` the row's PLACEMENT_DTYPE record (:meth:`..stepper.RoverSim.place`, i.e.
      ``kernel.placement.place_row``), with the state's dig-in already applied;
    * ``state`` the row's STATE_DTYPE record: reads ``dig_in`` and the warm start
      ``warm_ok``, ``warm_q``, ``warm_cmd``, ``warm_mlim``; on return (code OK) the warm
      start holds this evaluation's solution (``warm_ok`` True), as ``RoverSim._warm_*``;
    * ``omega`` (6,) float the commanded wheel rates [rad/s];
    * ``ed`` an EVAL_DTYPE record holding the EDRES evaluation at the same placement and
      rates (``kernel.edres``; read only when ``state.warm_ok`` is False: the cold start
      takes its twist and normal loads);
    * ``out`` the EVAL_DTYPE record written;
    * ``ctx`` (CTX_DTYPE, shape (1,)) and ``its`` (ITER_DTYPE, shape (4,)): scratch
      (:func:`make_scratch`), one pair per thread; their content on entry does not matter.

    Written fields of ``out``: every field of EVAL_DTYPE. On the coupled model ``xi`` is 0
    (the EDRES shear direction has no meaning here) and ``v_t``, ``v_l`` are the contact
    points' velocities along t and l [m/s] (the solution's ``v_contact``); ``residual`` is
    the solver's largest scaled residual times ``M g`` [N] (``ContactForces.residual``).

    Returns :data:`STRESS_LAW` (nothing written, warm start untouched) when a wheel's soil
    uses the Wong-Reece stress law, which is not compiled: evaluate that row with numpy.
    """
    if row_uses_stress_law(soils, pl.soil_index):
        return STRESS_LAW
    c = ctx[0]
    _context(c, rover, opts, pl, state, omega)
    cur, trial, rest, aux = its[0], its[1], its[2], its[3]
    wk = np.empty((5, NW_FORCES))
    dF = np.empty((3, 5, 6))
    A = np.empty((12, 12))
    gv = np.empty(12)
    dx = np.empty(12)
    # weight-only statics (kernel.statics): the initial lift-off set and the rest start's loads
    cf0 = np.empty((6, 3))
    act0 = np.empty(6, np.bool_)
    for w in range(6):
        act0[w] = pl.in_reach[w] != 0
    wrench = np.zeros(6)
    wrench[2] = c.mg
    solve_contact_forces(
        pl.contacts, pl.com, pl.frames, wrench, act0, np.zeros((6, 3), np.bool_), np.zeros((6, 3)), cf0,
        np.empty(STATICS_WORK),
    )
    Fn0 = np.empty(6)
    for w in range(6):
        Fn0[w] = cf0[w, 0]
    # start: warm (the row's last solution) or cold (the EDRES twist and loads)
    q = cur.q
    lam = np.empty(3)
    if state.warm_ok:
        for i in range(12):
            q[i] = state.warm_q[i]
    else:
        V0, V1, V2 = ed.twist[0], ed.twist[1], ed.twist[2]
        O0, O1, O2 = ed.twist[3], ed.twist[4], ed.twist[5]
        q[0] = V0 * c.bx[0] + V1 * c.bx[1] + V2 * c.bx[2]
        q[1] = V0 * c.by[0] + V1 * c.by[1] + V2 * c.by[2]
        q[2] = O0 * c.nz[0] + O1 * c.nz[1] + O2 * c.nz[2]
        Fe = np.empty(6)
        for w in range(6):
            Fe[w] = ed.forces[w, 0]
        fit_multipliers(c.G, Fe, act0, lam)
        q[3], q[4], q[5] = lam[0], lam[1], lam[2]
    changed = False
    for w in range(6):  # keep a motor-limited rate only under the same command
        keep = state.warm_ok and state.warm_mlim[w] != 0 and state.warm_cmd[w] == omega[w]
        if not keep:
            q[6 + w] = omega[w]
        changed = changed or state.warm_cmd[w] != omega[w]
    chosen = state.warm_ok and changed
    if chosen:
        # a new command: the warm twist, or the rover at rest, whichever leaves the smaller
        # residual (``rest_start`` of :func:`..coupled.solve_coupled`)
        for i in range(12):
            trial.q[i] = q[i]
        trial.q[0] = trial.q[1] = trial.q[2] = 0.0
        _residual(c, soils, cur, act0, wk)
        _residual(c, soils, trial, act0, wk)
        if not (_sumsq(cur.r, 0) <= _sumsq(trial.r, 0)):  # (a non-finite warm residual: rest)
            _copy_iter(trial, cur)
    # --- solve_coupled -----------------------------------------------------------------
    act = np.empty(6, np.bool_)
    for w in range(6):
        act[w] = act0[w]
    iters = 0
    todo = True
    if chosen:  # the start's residual is computed: its Jacobian only
        _jacobian(c, soils, cur, act, wk, dF)
    else:
        _evaluate(c, soils, cur, act, wk, dF)
    for _ in range(7):
        if todo:
            iters = _lm(c, soils, cur, trial, act, iters, 0, wk, dF, A, gv, dx)
        worst, fmin = 0, np.inf
        for w in range(6):
            v = cur.Fn[w] if act[w] else np.inf
            if v < fmin:
                worst, fmin = w, v
        pulls = fmin < -1e-9 * c.mg
        solved = _maxabs(cur.r, 0) <= LIMIT_TOL
        todo = pulls and todo and solved
        if not todo:
            break
        act[worst] = False
        _evaluate(c, soils, cur, act, wk, dF)
    res = _maxabs(cur.r, 0)
    if res > LIMIT_TOL:
        # second start, from rest
        qb = rest.q
        for i in range(3):
            qb[i] = 0.0
        fit_multipliers(c.G, Fn0, act0, lam)
        qb[3], qb[4], qb[5] = lam[0], lam[1], lam[2]
        for w in range(6):
            qb[6 + w] = c.cmd[w]
        ab = act0.copy()
        _evaluate(c, soils, rest, ab, wk, dF)
        itb = _lm(c, soils, rest, trial, ab, 0, 0, wk, dF, A, gv, dx)
        if _maxabs(rest.r, 0) < res:
            _copy_iter(rest, cur)
            for w in range(6):
                act[w] = ab[w]
        iters += itb
        res = _maxabs(cur.r, 0)
    if res <= 1e-9:
        # one undamped Newton step: the residual drops from the tolerance to rounding
        J = cur.J
        for a in range(12):
            for b2 in range(a, 12):
                s = 0.0
                for i in range(12):
                    s += J[i, a] * J[i, b2]
                A[a, b2] = s
                A[b2, a] = s
        for a in range(12):
            A[a, a] += 1e-14 * A[a, a] + 1e-300
            s = 0.0
            for i in range(12):
                s += J[i, a] * cur.r[i]
            gv[a] = s
        _solve(A, gv, 12, dx)
        for i in range(12):
            aux.q[i] = cur.q[i] - dx[i]
        _residual(c, soils, aux, act, wk)  # (nothing reads the polished iterate's Jacobian)
        if _maxabs(aux.r, 0) <= res:
            _copy_iter(aux, cur)
        res = _maxabs(cur.r, 0)
    limited = res > LIMIT_TOL
    sol = cur
    if limited:
        # slide-back: along the unbalanced in-plane force of the rover held at rest
        _copy_iter(cur, aux)
        aux.q[0] = aux.q[1] = aux.q[2] = 0.0
        for w in range(6):
            act[w] = act0[w]
        for stage in range(2):
            _evaluate(c, soils, aux, act, wk, dF)
            iters = _lm(c, soils, aux, trial, act, iters, 3, wk, dF, A, gv, dx)
            if stage == 0:
                F0, F1, F2 = aux.F[0], aux.F[1], aux.F[2]
                fz = F0 * c.nz[0] + F1 * c.nz[1] + F2 * c.nz[2]
                i0, i1, i2 = F0 - fz * c.nz[0], F1 - fz * c.nz[1], F2 - fz * c.nz[2]
                fmag = math.sqrt(i0 * i0 + i1 * i1 + i2 * i2)
                if fmag > LIMIT_TOL * c.mg:
                    den = max(fmag, 1e-300)
                    d0, d1, d2 = i0 / den, i1 / den, i2 / den
                else:
                    d0 = d1 = d2 = 0.0
                aux.q[0] = opts.slide_speed * (d0 * c.bx[0] + d1 * c.bx[1] + d2 * c.bx[2])
                aux.q[1] = opts.slide_speed * (d0 * c.by[0] + d1 * c.by[1] + d2 * c.by[2])
        sol = aux
    # --- the solution's fields -----------------------------------------------------------
    x0, x1, x2 = sol.q[0], sol.q[1], sol.q[2]
    V = np.empty(3)
    Om = np.empty(3)
    for k in range(3):
        V[k] = x0 * c.bx[k] + x1 * c.by[k]
        Om[k] = x2 * c.nz[k]
    R = c.R
    any_turning = False
    all_slow = True
    nl = 0
    for w in range(6):
        om = 0.0 if c.cmd[w] == 0 else sol.q[6 + w]
        sol.q[6 + w] = om
        turning = act[w] and abs(R * om) > c.v_eps
        any_turning = any_turning or turning
        if turning and not abs(sol.vt[w]) < c.v_eps:
            all_slow = False
        nl += 1 if act[w] else 0
        mlim = abs(om - c.cmd[w]) > 1e-9 * max(abs(c.cmd[w]), 1e-300)
        out.motor_limited[w] = 1 if (mlim and c.cmd[w] != 0) else 0
    limited = limited or (any_turning and all_slow)
    # warm start for the next evaluation
    for i in range(12):
        state.warm_q[i] = sol.q[i]
    state.warm_ok = True
    for w in range(6):
        state.warm_cmd[w] = omega[w]
        state.warm_mlim[w] = out.motor_limited[w]
    for k in range(3):
        out.twist[k] = V[k]
        out.twist[3 + k] = Om[k]
    out.traction_limited = limited
    out.stable = (nl >= 3) and not limited
    out.residual = res * c.mg
    out.newton_iterations = iters
    W = sol.W
    for w in range(6):
        a = 1.0 if act[w] else 0.0
        out.loaded[w] = 1 if act[w] else 0
        out.forces[w, 0] = sol.Fn[w] * a
        out.forces[w, 1] = W[W_FT, w] * a
        out.forces[w, 2] = W[W_FL, w] * a
        out.sinkage[w] = W[W_Z, w]
        out.R_r[w] = W[W_RR, w]
        out.R_b[w] = W[W_RB, w]
        out.F_t_shear[w] = W[W_FTS, w]
        out.F_l_shear[w] = W[W_FLS, w]
        out.xi[w] = 0.0
        out.sigma[w] = W[W_SIG, w]
        out.slip[w] = W[W_SLIP, w]
        out.lateral_slip[w] = W[W_LAT, w]
        out.saturated[w] = 1 if W[W_SAT, w] != 0 else 0
        out.v_t[w] = sol.vt[w]
        out.v_l[w] = sol.vl[w]
        # hub velocity V + Omega x (hub - G), 0 off the ground
        h0, h1, h2 = pl.hubs[w, 0] - pl.com[0], pl.hubs[w, 1] - pl.com[1], pl.hubs[w, 2] - pl.com[2]
        o0, o1, o2 = _cross(Om[0], Om[1], Om[2], h0, h1, h2)
        out.hub_velocity[w, 0] = (V[0] + o0) if act[w] else 0.0
        out.hub_velocity[w, 1] = (V[1] + o1) if act[w] else 0.0
        out.hub_velocity[w, 2] = (V[2] + o2) if act[w] else 0.0
        # drive and the dig-in law (a row here is first-order throughout)
        om = sol.q[6 + w]
        tau = W[W_TAU, w]
        out.torque[w] = tau
        out.wheel_rate[w] = om
        out.power[w] = tau * om
        z_static = W[W_Z, w] - c.dig[w]
        e_t, capped = dig_in_target(
            W[W_SLIP, w], R, opts.drive_coeff, opts.drive_exponent, opts.brake_coeff,
            opts.brake_exponent, opts.brake_cap, opts.static_cap, z_static,
        )
        if act[w]:
            out.dig_in_target[w] = e_t
            out.dig_in_speed[w] = max(abs(R * om), math.hypot(sol.vt[w], sol.vl[w]))
            out.dig_in_length[w] = relaxation_length(z_static + e_t, R, opts.relaxation_lengths)
            out.dig_in_capped[w] = 1 if capped else 0
        else:
            out.dig_in_target[w] = 0.0
            out.dig_in_speed[w] = 0.0
            out.dig_in_length[w] = 0.0
            out.dig_in_capped[w] = 0
    return OK


@nb.njit(cache=True, error_model="numpy")
def coupled_eval_rows(rovers, opts, soils, pls, states, omegas, eds, outs, codes, ctx, its):
    """:func:`coupled_eval_row` over the rows of a batch (serial; for tests and benchmarks):
    ``rovers`` ROVER_DTYPE (N,), ``opts`` OPTIONS_DTYPE (1,), ``pls`` PLACEMENT_DTYPE (N,),
    ``states`` STATE_DTYPE (N,), ``omegas`` (N, 6), ``eds`` and ``outs`` EVAL_DTYPE (N,),
    ``codes`` (N,) int64 (the return codes), ``ctx``, ``its`` the scratch (:func:`make_scratch`)."""
    o = opts[0]
    for i in range(pls.shape[0]):
        codes[i] = coupled_eval_row(
            rovers[i], o, soils, pls[i], states[i], omegas[i], eds[i], outs[i], ctx, its
        )


def make_scratch():
    """The record scratch of :func:`coupled_eval_row`: ``(ctx, its)``, a CTX_DTYPE array of
    shape (1,) and an ITER_DTYPE array of shape (4,) (one pair per thread)."""
    return np.zeros(1, CTX_DTYPE), np.zeros(4, ITER_DTYPE)
