"""Wong-Reece stress-distribution wheel-soil law (rigid smooth wheel), batch-first, compiled.

The second wheel-soil law of :mod:`rover_slip_env.physics` (the first is the first-order
Bekker/Janosi law of :mod:`.wheel_soil`). A soil selects it with ``law = "wong_reece"``; every
function here also takes it per call, whatever ``soil.law`` says. Full equations, symbols,
the quadrature error and the K10 fit: ``docs/stress-law.md``.

Geometry (theta measured at the hub from the downward vertical, positive towards the front;
R radius, b width, z sinkage):

* entry angle ``theta_f = acos(1 - z / R)``; exit angle ``theta_r = -acos(1 - lam z / R)``
  with ``lam = soil.exit_ratio`` (rebound behind the wheel; 0 gives ``theta_r = 0``, the
  usual choice for dry sand and the default);
* angle of maximum normal stress ``theta_m = (a0 + a1 s) theta_f`` (Wong & Reece 1967),
  ``a1`` for s > 0 and ``a1_brake`` for s < 0, the factor clipped to [0, 1];
* slip-dependent sinkage exponent ``n(s) = n + n1 |s|`` (Ding et al. 2011, n0 = ``soil.n``),
  ``n1_brake`` for s < 0: more slip, softer response, deeper wheel.

Stresses (Wong & Reece 1967; Wong, Theory of Ground Vehicles, ch. 2):

* normal, front ``theta_m <= theta <= theta_f``:
  ``sigma = (k_c / b + k_phi) R^n (cos theta - cos theta_f)^n``; rear ``theta_r <= theta <
  theta_m``: the same at ``theta* = theta_f - (theta - theta_r) / (theta_m - theta_r)
  (theta_f - theta_m)``;
* shear displacement of the soil under the rim point at theta, with the contact-time element
  ``dt = R dtheta / ref``, ``ref = max(|R omega|, |v_t|, v_eps)``:
  ``j_t = (R / ref) [R omega (theta_f - theta) - v_t (sin theta_f - sin theta)]`` and
  ``j_l = -(R / ref) v_l (theta_f - theta)``. When driving (ref = R omega) ``j_t`` is Wong's
  ``R [(theta_f - theta) - (1 - s)(sin theta_f - sin theta)]`` and ``j_l`` Ishigami's
  ``R (1 - s)(theta_f - theta) tan beta`` (up to the sign convention). DEPARTURE: when
  braking Wong divides by R omega, which diverges for a locked wheel; here the time runs with
  the hub (ref = |v_t|), so a locked wheel has the finite ``j_t = -R (sin theta_f - sin theta)``.
* shear stress (Janosi-Hanamoto, isotropic): ``tau = (c + sigma tan phi)(1 - exp(-|j| / K))``,
  ``|j| = hypot(j_t, j_l)``, acting on the wheel along ``-(slip of the rim over the soil)``.
  Its direction: ``shear_direction="displacement"`` (default) along ``(j_t, j_l)``, the
  accumulated local slip; ``"velocity"`` along the local slip velocity
  ``(R omega - v_t cos theta, -v_l)``. The two coincide in pure longitudinal driving. The
  issue asked for the velocity; it is kept as an option but not the default because, in
  braking, the tangential slip velocity changes sign inside the contact while ``j_t`` does
  not, so the stress would jump there by twice its size (an unphysical jump that the
  fixed-order quadrature cannot integrate to 1e-6 either).
* side-wall bulldozing on the leading side face (Ishigami et al. 2007, after Hegedus'
  bulldozing theory): ``F_s = int_{theta_r}^{theta_f} R_b(h) (R - h cos theta) dtheta``,
  ``R_b(h) = D1 (c h + D2 rho g h^2 / 2)``, ``h = R (cos theta - cos theta_f)``,
  ``D1 = cot X + tan(X + phi)``, ``D2 = cot X + cot^2 X / cot phi``, ``X = pi/4 - phi/2``;
  it acts against ``v_l`` with the factor ``-v_l / max(|v_l|, v_eps)`` (continuous at
  ``v_l = 0``). ``soil.side_wall = False`` turns it off.

Forces on the wheel (``Fz`` up, ``Ft`` along the heading, ``Fl`` along the axle):
``Fz = R b int (sigma cos theta + tau_t sin theta)``, ``Ft = R b int (tau_t cos theta - sigma
sin theta)`` (net: the drawbar pull), ``Fl = R b int tau_l + F_s``, axle torque
``T = R^2 b int tau_t`` (positive driving). The sinkage is solved from ``Fz(theta_f) = Fn``.

Numerics. Fixed-order Gauss-Legendre (``ORDER`` = 12 nodes per segment) on ``[theta_r,
theta_m]`` and ``[theta_m, theta_f]`` (the normal stress has a kink at theta_m), each with
the substitution ``theta = end + L u^3`` that clusters nodes at the zero-stress end, where
``sigma ~ (distance)^n`` has an endpoint singularity for non-integer n (it becomes
``u^(3n+2)``). Error against adaptive quadrature (scipy ``quad``, epsrel 1e-12), relative to
the largest force component: 1.7e-8 at 12 nodes (worst: heavy clay, n = 0.13), 5.7e-8 at 10,
2.1e-6 at 8 (``docs/stress_law_quadrature.py``). The load-to-sinkage inverse is a secant
method in ``(log theta_f, log Fz)`` (first step: the power law ``Fz ~ theta_f^(2n+1)``)
safeguarded by the bracket it builds (bisection when a step leaves it), on ``(0, pi/2]``
(sinkage up to R), stopped at ``|Fz - Fn| <= 1e-10 Fn`` (``LOAD_RTOL``); 5 evaluations per
wheel on average. Loads above ``Fz(pi/2)`` give ``theta_f = pi/2`` and ``converged = False``.

Motion direction. The contact's front is on the side the wheel travels: the sign of the
larger of ``R omega`` and ``v_t`` (positive at standstill). The law is evaluated in that
mirrored frame and Ft and the torque are mirrored back. DEPARTURE: where
``|R omega + v_t| < v_eps`` (the direction would switch, e.g. a held wheel whose hub passes
rest, and Ft would jump by about 2 R_r) every output is the C1 blend of both frames,
``w X(+1) + (1 - w) X(-1)``, ``w = (1 + sat((R omega + v_t) / v_eps)) / 2``.

Use in the rover models. The EDRES rover model (:class:`~.stepper.RoverSim`) inverts the
wheel law (statics forces -> slip); this law is forward (kinematics -> forces) and is NOT
inverted here: under the EDRES model a soil with ``law = "wong_reece"`` is still run with the
first-order inverse (its Bekker fields). The stress law is meant for the coupled rover model,
which calls :func:`wong_reece_wheel_forces` per wheel, and for the single-wheel rig
(:func:`wong_reece_single_wheel`, ``single_wheel(..., law="wong_reece")``).

Sinkage lag. With this law the slip-sinkage is part of the law: ``sinkage`` is the quasi-static
sinkage at the wheel's current slip (n(s), theta_m(s)). A rover state that models dig-in must
therefore hold only the lag towards it, ``dz/dt = (z_law(s, Fn) - z_state) / tau_z``, and
feed nothing else back into the law: adding a separate slip-sinkage increment on top of
``z_law`` would count dig-in twice. The forces returned are those at the law's own sinkage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .wheel_forward import WheelForces, contact_slip, smooth_sign

__all__ = [
    "ORDER",
    "WongReeceWheelForces",
    "wong_reece_wheel_forces",
    "wong_reece_single_wheel",
    "wong_reece_forces_at_sinkage",
    "rig_kinematics",
    "side_wall_coefficients",
]

#: Gauss-Legendre nodes per segment of the contact arc (two segments, split at theta_m).
ORDER = 12
#: Power of the node-clustering substitution theta = end + L u^Q on each segment.
_Q = 3.0
#: Relative tolerance on the load balance of the sinkage solve.
LOAD_RTOL = 1e-10
#: Largest entry angle: sinkage up to the wheel radius.
THETA_MAX = 0.5 * math.pi

_NODES: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _nodes(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1], mapped by the clustering substitution."""
    if order not in _NODES:
        x, w = np.polynomial.legendre.leggauss(int(order))
        u, wu = 0.5 * (x + 1.0), 0.5 * w
        # substitution theta = end + L u^Q: nodes u^Q, weights Q u^(Q-1) (times L at use)
        _NODES[order] = (u**_Q, wu * _Q * u ** (_Q - 1.0))
    return _NODES[order]


_DIRECTIONS = {"displacement": 0, "velocity": 1}

# output columns of the kernel
_OUT = (
    "Fz",
    "Ft",
    "Fl",
    "torque",
    "sinkage",
    "theta_f",
    "theta_r",
    "theta_m",
    "slip",
    "side_wall",
    "n",
    "converged",
    "iterations",
    "resistance",
    "sigma_int",
    "side_wall_full",
    "direction",
)
_NOUT = len(_OUT)


def side_wall_coefficients(phi):
    """Ishigami's ``(D1, D2)`` of the side-wall bulldozing for friction angle ``phi`` [rad]."""
    phi = np.asarray(phi, dtype=float)
    X = 0.25 * np.pi - 0.5 * phi
    cotX = 1.0 / np.tan(X)
    D1 = cotX + np.tan(X + phi)
    D2 = cotX + cotX**2 * np.tan(phi)  # cot^2 X / cot phi
    return D1, D2


@nb.njit(cache=True, inline="always", fastmath=True)
def _sigma(th, thf, thr, thm, kRn, n):
    """Wong-Reece normal stress at angle th (front / rear profile)."""
    if th >= thm:
        a = math.cos(th) - math.cos(thf)
    else:
        ts = thf - (th - thr) / (thm - thr) * (thf - thm)
        a = math.cos(ts) - math.cos(thf)
    if a <= 0.0:
        return 0.0
    return kRn * a**n


@nb.njit(cache=True, fastmath=True)
def _integrate(thf, R, b, Vr, vt, vl, ref, c, tphi, rho_g, kRn, K, am, n, lam, D1, D2, mode, U, WU):
    """Forces at entry angle thf (mirrored frame). Returns (Fz, Ft, Fl_shear, torque, F_side,
    theta_r, theta_m, resistance, int sigma)."""
    if thf <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    cf = math.cos(thf)
    sf = math.sin(thf)
    thr = 0.0
    if lam > 0.0:
        thr = -math.acos(1.0 - lam * (1.0 - cf))
    thm = am * thf
    if thm < thr:
        thm = thr
    Rr = R / ref
    fz = 0.0
    fx = 0.0
    fl = 0.0
    tq = 0.0
    fs = 0.0
    rr = 0.0
    ss = 0.0
    for seg in range(2):
        if seg == 0:  # front: theta = thf - L u^2
            L = thf - thm
            end = thf
            sgn = -1.0
        else:  # rear: theta = thr + L u^2
            L = thm - thr
            end = thr
            sgn = 1.0
        if L <= 0.0:
            continue
        for k in range(U.shape[0]):
            th = end + sgn * L * U[k]
            w = WU[k] * L
            ct = math.cos(th)
            st = math.sin(th)
            sig = _sigma(th, thf, thr, thm, kRn, n)
            jt = Rr * (Vr * (thf - th) - vt * (sf - st))
            jl = -Rr * vl * (thf - th)
            jj = math.sqrt(jt * jt + jl * jl)
            tt = 0.0
            tl = 0.0
            if jj > 0.0:
                tau = (c + sig * tphi) * (-math.expm1(-jj / K))
                et = jt / jj
                el = jl / jj
                if mode == 1:
                    vx = Vr - vt * ct
                    vy = -vl
                    vv = math.hypot(vx, vy)
                    if vv > 0.0:
                        et = vx / vv
                        el = vy / vv
                tt = tau * et
                tl = tau * el
            fz += w * (sig * ct + tt * st)
            fx += w * (tt * ct - sig * st)
            rr += w * sig * st
            ss += w * sig
            fl += w * tl
            tq += w * tt
            if D1 > 0.0:
                h = R * (ct - cf)
                if h > 0.0:
                    fs += w * D1 * (c * h + 0.5 * D2 * rho_g * h * h) * (R - h * ct)
    s = R * b
    return fz * s, fx * s, fl * s, tq * s * R, fs, thr, thm, rr * s, ss * s


@nb.njit(cache=True)
def _kernel(
    R,
    b,
    W,
    zin,
    Vr0,
    vt0,
    vl,
    veps,
    g,
    c,
    tphi,
    rho,
    kk,
    K,
    a0,
    a1d,
    a1b,
    n0,
    n1d,
    n1b,
    lam,
    D1,
    D2,
    dforce,
    given_z,
    mode,
    U,
    WU,
    out,
):
    """Per-wheel Wong-Reece law over flat arrays (all length N); writes ``out`` (N, _NOUT).
    ``dforce[i]`` = +-1 imposes the travel direction of the mirrored frame, 0 picks it."""
    N = R.shape[0]
    for i in range(N):
        # mirrored frame: the contact's front on the side the wheel travels
        d = 1.0
        if dforce[i] != 0.0:
            d = dforce[i]
        elif abs(Vr0[i]) >= abs(vt0[i]):
            if Vr0[i] < 0.0:
                d = -1.0
        elif vt0[i] < 0.0:
            d = -1.0
        Vr = d * Vr0[i]
        vt = d * vt0[i]
        ref = max(abs(Vr), abs(vt), veps[i])
        s = (Vr - vt) / ref
        s = min(max(s, -1.0), 1.0)
        if s >= 0.0:
            am = a0[i] + a1d[i] * s
            n = n0[i] + n1d[i] * s
        else:
            am = a0[i] + a1b[i] * s
            n = n0[i] - n1b[i] * s
        am = min(max(am, 0.0), 1.0)
        Ri = R[i]
        kRn = kk[i] * Ri**n
        rho_g = rho[i] * g[i]
        args = (
            Ri,
            b[i],
            Vr,
            vt,
            vl[i],
            ref,
            c[i],
            tphi[i],
            rho_g,
            kRn,
            K[i],
            am,
            n,
            lam[i],
            D1[i],
            D2[i],
            mode,
            U,
            WU,
        )
        conv = 1.0
        it = 0
        Wi = W[i]
        th = -1.0
        res = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if given_z:
            z = min(max(zin[i], 0.0), Ri)
            thf = math.acos(1.0 - z / Ri)
        else:
            if Wi <= 0.0:
                thf = 0.0
            else:
                # first guess: the caller's (e.g. last step's sinkage), else the first-order
                # (Bekker) sinkage with k = k_c / b + k_phi
                if zin[i] > 0.0:
                    z0 = zin[i]
                else:
                    C = math.sqrt(math.pi / 2.0) * math.exp(math.lgamma(n + 1.0) - math.lgamma(n + 1.5))
                    z0 = (Wi / (C * b[i] * math.sqrt(Ri) * kk[i])) ** (1.0 / (n + 0.5))
                t0 = math.acos(max(1.0 - min(z0, Ri) / Ri, 0.0))
                t0 = min(max(t0, 1e-6), THETA_MAX)
                # secant in (log theta_f, log Fz), first step the power law Fz ~ theta_f^(2n+1),
                # safeguarded by the bracket [xlo, xhi] (bisection when a step leaves it)
                xmax = math.log(THETA_MAX)
                tol = LOAD_RTOL * Wi
                have_lo = False
                have_hi = False
                xlo = 0.0
                xhi = 0.0
                have_prev = False
                xp = 0.0
                gp = 0.0
                x = math.log(t0)
                conv = 0.0
                for _ in range(100):
                    th = math.exp(x)
                    res = _integrate(th, *args)
                    F = res[0]
                    it += 1
                    thf = th
                    if abs(F - Wi) <= tol:
                        conv = 1.0
                        break
                    if F > Wi:
                        have_hi = True
                        xhi = x
                    else:
                        have_lo = True
                        xlo = x
                    if have_lo and have_hi and xhi - xlo <= 1e-15:
                        conv = 1.0 if abs(F - Wi) <= 1e-9 * Wi else 0.0
                        break
                    if F > 0.0:
                        gx = math.log(F / Wi)
                        if have_prev and gx != gp:
                            xn = x - gx * (x - xp) / (gx - gp)
                        else:
                            xn = x - gx / (2.0 * n + 1.0)
                        have_prev = True
                        xp = x
                        gp = gx
                    else:  # no load carried yet (braking shear at a tiny contact): go deeper
                        have_prev = False
                        xn = x + math.log(2.0)
                    if have_lo and have_hi:
                        if not (xlo < xn < xhi):
                            xn = 0.5 * (xlo + xhi)
                    elif have_lo and xn <= xlo:
                        xn = xlo + math.log(2.0)
                    elif have_hi and xn >= xhi:
                        xn = xhi - math.log(2.0)
                    if xn >= xmax:
                        if have_lo and xlo >= xmax:  # overloaded: the wheel is buried
                            thf = THETA_MAX
                            break
                        xn = xmax
                    x = xn
        if given_z or Wi <= 0.0 or thf != th:
            res = _integrate(thf, *args)
        fz, fx, fl, tq, fs, thr, thm, rr, ss = res
        fside = 0.0
        if D1[i] > 0.0 and vl[i] != 0.0:
            fside = -vl[i] / max(abs(vl[i]), veps[i]) * fs
        out[i, 0] = fz
        out[i, 1] = d * fx
        out[i, 2] = fl + fside
        out[i, 3] = d * tq
        out[i, 4] = Ri * (1.0 - math.cos(thf))
        out[i, 5] = thf
        out[i, 6] = thr
        out[i, 7] = thm
        out[i, 8] = s
        out[i, 9] = fside
        out[i, 10] = n
        out[i, 11] = conv
        out[i, 12] = it
        out[i, 13] = rr
        out[i, 14] = ss
        out[i, 15] = fs if D1[i] > 0.0 else 0.0
        out[i, 16] = d


@dataclass(frozen=True)
class WongReeceWheelForces(WheelForces):
    """Output of :func:`wong_reece_wheel_forces` (arrays of the broadcast input shape).

    It IS a :class:`.wheel_forward.WheelForces` (every field the coupled rover model reads),
    with these meanings under the stress law (``d = +-1`` the travel direction of the
    mirrored frame, module docstring; integrals over the contact arc):

    * ``Ft`` = ``R b int (tau_t cos theta - sigma sin theta)``: the net soil force along t
      (drawbar pull); ``Ft_shear`` = ``R b int tau_t cos theta`` (the shear stresses' part)
      and ``R_r`` = ``R b int sigma sin theta`` (the normal stresses' drag, "compaction
      resistance"; inside the stress integral, not a separate term), so
      ``Ft = Ft_shear - d R_r`` exactly (the first-order law has ``sat(v_t / v_eps)`` for d).
      Where ``|R omega + v_t| < v_eps`` (``d`` would switch: e.g. a held wheel at rest) every
      field is the C1 blend ``w X(d=+1) + (1 - w) X(d=-1)``, ``w = (1 + sat((R omega + v_t) /
      v_eps)) / 2`` (``Ft_shear`` the blend of each frame's shear part), so the forces are
      continuous there (DEPARTURE: the paper has no such band);
    * ``Fl`` = ``Fl_shear - R_b v_l / max(|v_l|, v_eps)``: ``Fl_shear = R b int tau_l``,
      ``R_b`` >= 0 the full side-wall bulldozing force at this sinkage (0 when
      ``side_wall`` is off); the signed part of Fl is the ``side_wall`` diagnostic;
    * ``torque`` = ``R^2 b int tau_t``: the axle torque. It is NOT ``R Ft_shear``: the
      shear's moment about the axle includes the part ``tau_t (1 - cos theta)``, and the
      normal stresses' moment (they pass through the axle for a rigid rim) is zero;
    * ``slip`` the travel-direction slip ``d (R omega - v_t) / ref`` (as ``slip_ratio``);
      ``slip_angle``, ``lateral_slip``, ``sigma``, ``saturated`` the kinematic quantities of
      :func:`.wheel_forward.contact_slip`, as in the first-order law (``saturated`` is
      kinematic here: the rim slides at least as fast as the reference speed; the Janosi
      stress only tends to its limit);
    * power: the contact dissipates ``torque omega - Ft v_t - Fl v_l`` (hub on planar
      ground) = ``[torque omega - Ft_shear v_t - Fl_shear v_l]`` (shear on the local slip
      velocity, ``R b int tau_t (R omega - v_t cos theta) - Fl_shear v_l``) +
      ``(Ft_shear - Ft) v_t`` (normal stresses, ``d R_r v_t``) + ``(Fl_shear - Fl) v_l``
      (side wall); :func:`.coupled.energy_terms` uses these law-independent forms.

    For a wheel with ``Fn <= 0`` every field above is 0. The rest are diagnostics.
    """

    Fn: np.ndarray  # N, normal force the stresses carry (= the load when converged)
    theta_f: np.ndarray  # rad, entry angle
    theta_r: np.ndarray  # rad, exit angle (<= 0)
    theta_m: np.ndarray  # rad, angle of maximum normal stress
    side_wall: np.ndarray  # N, side-wall bulldozing part of Fl (signed)
    compaction_resistance: np.ndarray  # N, R b int sigma sin(theta) (= R_r)
    n: np.ndarray  # -, sinkage exponent at this slip
    converged: np.ndarray  # bool, sinkage solve met its tolerance
    iterations: np.ndarray  # int, evaluations of the load integral
    normal_stress_integral: np.ndarray  # N, R b int sigma dtheta (the integral of sigma dA)
    contact_area: np.ndarray  # m^2, R b (theta_f - theta_r)


def _soil_arrays(soil):
    """The soil fields the kernel needs, as float arrays (Soil or SoilBatch)."""
    phi = np.radians(np.asarray(soil.phi_deg, dtype=float))
    D1, D2 = side_wall_coefficients(phi)
    on = np.asarray(getattr(soil, "side_wall", True), dtype=bool)
    D1 = np.where(on, D1, 0.0)
    f = lambda name: np.asarray(getattr(soil, name), dtype=float)  # noqa: E731
    return {
        "c": f("c"),
        "tphi": np.tan(phi),
        "rho": f("rho"),
        "k_c": f("k_c"),
        "k_phi": f("k_phi"),
        "K": f("K"),
        "a0": f("a0"),
        "a1d": f("a1"),
        "a1b": f("a1_brake"),
        "n0": f("n"),
        "n1d": f("n1"),
        "n1b": f("n1_brake"),
        "lam": f("exit_ratio"),
        "D1": D1,
        "D2": D2,
    }


def _run(soil, radius, width, Fn, zin, v_t, v_l, rim_speed, g, v_eps, given_z, shear_direction, order=ORDER):
    if shear_direction not in _DIRECTIONS:
        raise ValueError(f"shear_direction = {shear_direction!r} is not one of {list(_DIRECTIONS)}")
    sa = _soil_arrays(soil)
    R = np.asarray(radius, dtype=float)
    b = np.asarray(width, dtype=float)
    base = dict(
        R=R,
        b=b,
        W=np.asarray(Fn, dtype=float),
        zin=np.asarray(zin, dtype=float),
        Vr=np.asarray(rim_speed, dtype=float),
        vt=np.asarray(v_t, dtype=float),
        vl=np.asarray(v_l, dtype=float),
        veps=np.asarray(v_eps, dtype=float),
        g=np.asarray(g, dtype=float),
    )
    allv = {**base, **sa}
    shape = np.broadcast_shapes(*(a.shape for a in allv.values()))
    flat = {k: np.ascontiguousarray(np.broadcast_to(a, shape).ravel()) for k, a in allv.items()}
    if np.any(flat["R"] <= 0) or np.any(flat["b"] <= 0):
        raise ValueError("radius and width must be > 0 m")
    if np.any(flat["veps"] <= 0):
        raise ValueError("v_eps must be > 0 m/s (it keeps the slip regular at standstill)")
    names = ("R", "b", "W", "zin", "Vr", "vt", "vl", "veps", "g", "c", "tphi", "rho")
    names2 = ("K", "a0", "a1d", "a1b", "n0", "n1d", "n1b", "lam", "D1", "D2")
    flat["kk"] = flat["k_c"] / flat["b"] + flat["k_phi"]

    def call(sel, dforce):
        f = {k: flat[k] if sel is None else flat[k][sel] for k in names + ("kk",) + names2}
        out = np.empty((f["R"].size, _NOUT))
        _kernel(
            *(f[k] for k in names),
            f["kk"],
            *(f[k] for k in names2),
            np.broadcast_to(float(dforce), f["R"].shape).copy() if dforce else np.zeros(f["R"].size),
            bool(given_z),
            _DIRECTIONS[shear_direction],
            *_nodes(order),
            out,
        )
        return out

    out = call(None, 0)
    i_ft, i_d, i_rr = _OUT.index("Ft"), _OUT.index("direction"), _OUT.index("resistance")
    ft_shear = out[:, i_ft] + out[:, i_d] * out[:, i_rr]
    # Travel direction d = sign(R omega + v_t) (the sign of the larger of the two). Where
    # |R omega + v_t| < v_eps (the hub and the rim about equally fast in opposite directions,
    # e.g. a held wheel at rest) the result is the C1 blend of both frames with the weight
    # (1 + sat((R omega + v_t) / v_eps)) / 2, so the forces do not jump by 2 R_r there.
    x = (flat["Vr"] + flat["vt"]) / flat["veps"]
    band = np.flatnonzero(np.abs(x) < 1.0)
    if band.size:
        wgt = 0.5 * (1.0 + smooth_sign(x[band]))[:, None]
        hi, lo = call(band, 1), call(band, -1)
        blend = wgt * hi + (1.0 - wgt) * lo
        ft_shear[band] = (wgt * (hi[:, i_ft] + hi[:, i_rr]) + (1.0 - wgt) * (lo[:, i_ft] - lo[:, i_rr]))[:, 0]
        i_conv, i_it = _OUT.index("converged"), _OUT.index("iterations")
        blend[:, i_conv] = np.minimum(hi[:, i_conv], lo[:, i_conv])
        blend[:, i_it] = hi[:, i_it] + lo[:, i_it]
        out[band] = blend
    col = {name: out[:, i].reshape(shape) for i, name in enumerate(_OUT)}
    vt_b = np.broadcast_to(base["vt"], shape)
    vl_b = np.broadcast_to(base["vl"], shape)
    loaded = np.broadcast_to(base["W"], shape) > 0 if not given_z else col["sinkage"] > 0
    _, _, _, _, sig, lat, beta, sat = contact_slip(
        vt_b, vl_b, np.broadcast_to(base["Vr"], shape), np.broadcast_to(base["veps"], shape)
    )
    Rr = col["resistance"]
    return WongReeceWheelForces(
        Ft=col["Ft"],
        Fl=col["Fl"],
        Ft_shear=ft_shear.reshape(shape),
        Fl_shear=col["Fl"] - col["side_wall"],
        torque=col["torque"],
        sinkage=col["sinkage"],
        slip=np.where(loaded, col["slip"], 0.0),
        slip_angle=beta,
        lateral_slip=np.where(loaded, lat, 0.0),
        sigma=np.where(loaded, sig, 0.0),
        saturated=loaded & sat,
        R_r=Rr,
        R_b=col["side_wall_full"],
        Fn=col["Fz"],
        theta_f=col["theta_f"],
        theta_r=col["theta_r"],
        theta_m=col["theta_m"],
        side_wall=col["side_wall"],
        compaction_resistance=Rr,
        n=col["n"],
        converged=col["converged"] > 0.5,
        iterations=col["iterations"].astype(int),
        normal_stress_integral=col["sigma_int"],
        contact_area=np.broadcast_to(R * b, shape) * (col["theta_f"] - col["theta_r"]),
    )


def wong_reece_wheel_forces(
    soil,
    radius,
    width,
    Fn,
    v_t,
    v_l,
    rim_speed,
    g=9.81,
    v_eps=1e-3,
    *,
    shear_direction="displacement",
    sinkage_guess=None,
):
    """Soil forces on wheels under normal load ``Fn`` [N] moving at hub velocity ``(v_t, v_l)``
    [m/s] (along the wheel's heading / axle) with rim speed ``rim_speed = R omega`` [m/s].

    All array arguments broadcast (any leading shape); ``soil`` is a ``Soil`` or ``SoilBatch``
    (its Wong-Reece fields are used whatever its ``law``). Regular at standstill: slips use the
    denominator ``max(|R omega|, |v_t|, v_eps)``. Returns :class:`WongReeceWheelForces`;
    see the module docstring for the model. ``sinkage_guess`` [m] (optional, broadcast): a
    start for the sinkage solve, e.g. the previous step's sinkage (it changes the iteration
    count, not the result beyond the tolerance).
    """
    return _run(
        soil,
        radius,
        width,
        Fn,
        0.0 if sinkage_guess is None else sinkage_guess,
        v_t,
        v_l,
        rim_speed,
        g,
        v_eps,
        False,
        shear_direction,
    )


def wong_reece_forces_at_sinkage(
    soil, radius, width, z, v_t, v_l, rim_speed, g=9.81, v_eps=1e-3, *, shear_direction="displacement"
):
    """As :func:`wong_reece_wheel_forces` but at an imposed sinkage ``z`` [m] (0..R): the
    ``Fn`` field is then the load that sinkage carries (the forward half of the inverse)."""
    return _run(soil, radius, width, 0.0, z, v_t, v_l, rim_speed, g, v_eps, True, shear_direction)


def rig_kinematics(slip, slip_angle_deg):
    """``(v_t, v_l, R omega)`` of the single-wheel rig for slip s in [-1, 1] and slip angle
    beta: the rim speed is 1 when driving (``v_t = 1 - s``), the hub speed 1 when braking
    (``R omega = 1 + s``), ``v_l = v_t tan(beta)`` (the convention of ``single_wheel``)."""
    s = np.clip(np.asarray(slip, dtype=float), -1.0, 1.0)
    beta = np.radians(np.asarray(slip_angle_deg, dtype=float))
    rw = np.where(s >= 0, 1.0, 1.0 + s)
    vt = np.where(s >= 0, 1.0 - s, 1.0)
    return vt, vt * np.tan(beta), rw


def wong_reece_single_wheel(
    soil, radius, width, load, slip, slip_angle_deg=0.0, g=9.81, *, shear_direction="displacement"
):
    """Single-wheel rig on the stress law: ``load`` [N], longitudinal ``slip`` in [-1, 1] and
    slip angle [deg] imposed (:func:`rig_kinematics`). Returns :class:`WongReeceWheelForces`;
    ``Ft`` is the drawbar pull, ``Fl`` the lateral force (negative for a positive slip angle)."""
    vt, vl, rw = rig_kinematics(slip, slip_angle_deg)
    return wong_reece_wheel_forces(
        soil, radius, width, load, vt, vl, rw, g, 1e-9, shear_direction=shear_direction
    )
