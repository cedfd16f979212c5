"""Compiled scalar wheel-soil functions of the coupled model (``-v1``), one wheel per call.

Numba versions (``@nb.njit(cache=True, error_model="numpy")``, no fastmath) of the numpy reference:

* the Bekker-Janosi first-order law: the static sinkage is :func:`.soil_law.sinkage_soil`
  (shared with the placement kernel), :func:`..wheel_soil.compaction_resistance`,
  :func:`..wheel_soil.bulldozing_resistance`, :func:`..wheel_soil.shear_force` at ``xi = 0``
  (the forward law's resultant-slip form), :func:`..wheel_forward.smooth_sign`;
* the forward law :func:`..wheel_forward.wheel_forces` on a first-order soil with the dig-in
  feedback (``dig_in=``, ``compaction_fraction=``), split in a load part (:func:`load_part`:
  everything that depends on ``Fn`` only) and a kinematic part (:func:`kinematic_part`), so
  the coupled solver's forward-difference stack evaluates the load part twice per wheel
  instead of five times (same arithmetic, same results);
* the motor torque limit :func:`..coupled.motor_torque_limit` (:func:`motor_torque_limit`);
* the dig-in law :func:`..sinkage_state.dig_in_target`, :func:`..sinkage_state.relaxation_length`
  and :func:`..sinkage_state.relax`.

The Wong-Reece stress law (``SOIL_DTYPE.law == LAW_WONG_REECE``) is not compiled: the
callers test :func:`row_uses_stress_law` and leave such a row to the numpy path.

Soil arguments are :data:`.layout.SOIL_DTYPE` records; every quantity is SI (N, m, m/s). The
formulas and their departures from the paper are documented once, in the numpy modules named
above; these functions copy their arithmetic (results agree to rounding, ~1e-15 relative).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .layout import LAW_WONG_REECE
from .soil_law import sinkage_soil as sinkage  # the shared scalar sinkage (kplace)
from .wheel import shear_ratio  # Janosi-Hanamoto h(u), one compiled copy (EDRES and coupled)

# indices of the per-wheel results of :func:`wheel_forces` (rows of the arrays the
# coupled solver keeps per iterate)
W_FT, W_FL, W_FTS, W_FLS, W_TAU, W_Z, W_SLIP, W_BETA, W_LAT, W_SIG, W_SAT, W_RR, W_RB = range(13)
#: number of per-wheel results of :func:`wheel_forces`
NW_FORCES = 13


@nb.njit(cache=True, error_model="numpy")
def contact_length(z, R):
    """``l_c = sqrt(2 R max(z, 0))`` [m]."""
    return math.sqrt(2.0 * R * max(z, 0.0))


@nb.njit(cache=True, error_model="numpy")
def compaction_resistance(z, soil, R, b):
    """``R_r = b k z^(n+1) / (n+1)`` [N] (:func:`..wheel_soil.compaction_resistance`)."""
    z = max(z, 0.0)
    lw = min(b, contact_length(z, R))
    n1 = soil.n + 1.0
    kc_part = soil.k_c * z**n1 / lw if lw > 0 else 0.0
    return b * (kc_part + soil.k_phi * z**n1) / n1


@nb.njit(cache=True, error_model="numpy")
def bulldozing_resistance(z, soil, R, g):
    """``R_b = l_c (rho g z^2 K_p^2 / 2 + 2 c z K_p)`` [N] (:func:`..wheel_soil.bulldozing_resistance`)."""
    z = max(z, 0.0)
    lc = contact_length(z, R)
    Kp = soil.K_p
    return lc * (soil.rho * g * (z * z) * (Kp * Kp) / 2.0 + 2.0 * soil.c * z * Kp)


@nb.njit(cache=True, error_model="numpy")
def smooth_sign(x):
    """C1 saturation ``x (3 - x^2) / 2`` on [-1, 1], ``sign(x)`` beyond."""
    xc = min(max(x, -1.0), 1.0)
    return xc * (3.0 - xc * xc) / 2.0


@nb.njit(cache=True, error_model="numpy")
def load_part(Fn, soil, R, b, g, dig, kappa):
    """The parts of the forward law that depend on the load only: ``(Fn+, z_total, R_r,
    R_b, F_m, l_c)`` with ``Fn+ = max(Fn, 0)``, ``z_total = z_s(Fn) + e`` (``e = max(dig,
    0)``), ``R_r`` of the compaction depth ``z_s + kappa e``, ``R_b`` of ``z_total``, and
    ``F_m``, ``l_c`` of the static sinkage ``z_s`` (the shear's; :func:`..wheel_forward._first_order`)."""
    Fp = max(Fn, 0.0)
    zs = sinkage(Fp, soil, R, b)
    e = max(dig, 0.0)
    Rr = compaction_resistance(zs + kappa * e, soil, R, b)
    z = zs + e
    Rb = bulldozing_resistance(z, soil, R, g)
    lc = contact_length(zs, R)
    Fm = lc * b * soil.c + Fp * soil.tan_phi
    return Fp, z, Rr, Rb, Fm, lc


@nb.njit(cache=True, error_model="numpy", inline="always")
def _shear(Fp, Rr, Rb, Fm, lc, soil, v_t, v_l, rim, v_eps):
    """The forces of :func:`kinematic_part`: ``(Ft, Fl, Ft_shear, Fl_shear, ref, dt, dl, dn,
    rr, rb)`` (the net forces, the shear, and the intermediates the rest of its results use)."""
    loaded = Fp > 0
    ref = max(max(abs(rim), abs(v_t)), v_eps)
    dt_ = rim - v_t
    dl_ = -v_l
    dn = math.hypot(dt_, dl_)
    sig = min(dn / ref, 1.0)
    # shear_force(sigma, 0, Fn): sign(s) F_m h(|s| l_c / K), s = sigma >= 0
    if sig > 0:
        F = Fm * shear_ratio(sig * lc / soil.K)
    else:
        F = 0.0
    unit = 1.0 / dn if dn > 0 else 0.0
    if loaded:
        Fts = F * dt_ * unit
        Fls = F * dl_ * unit
        rr, rb = Rr, Rb
    else:
        Fts = Fls = rr = rb = 0.0
    Ft = Fts - rr * smooth_sign(v_t / v_eps)
    Fl = Fls - rb * smooth_sign(v_l / v_eps)
    return Ft, Fl, Fts, Fls, ref, dt_, dl_, dn, rr, rb


@nb.njit(cache=True, error_model="numpy")
def kinematic_forces(Fp, Rr, Rb, Fm, lc, soil, R, v_t, v_l, rim, v_eps, out):
    """Only ``out[W_FT]``, ``out[W_FL]``, ``out[W_TAU]`` of :func:`kinematic_part` (the same
    expressions: the coupled solver's finite-difference evaluations read nothing else)."""
    Ft, Fl, Fts, _, _, _, _, _, _, _ = _shear(Fp, Rr, Rb, Fm, lc, soil, v_t, v_l, rim, v_eps)
    out[W_FT] = Ft
    out[W_FL] = Fl
    out[W_TAU] = R * Fts


@nb.njit(cache=True, error_model="numpy")
def kinematic_part(Fp, z, Rr, Rb, Fm, lc, soil, R, v_t, v_l, rim, v_eps, out):
    """The forward law at the load part ``(Fp, z, Rr, Rb, Fm, lc)`` of :func:`load_part` and
    the kinematics ``(v_t, v_l, rim = R omega)`` [m/s]: writes the NW_FORCES results (indices
    ``W_*``: Ft, Fl, Ft_shear, Fl_shear, torque, sinkage, slip, slip_angle, lateral_slip,
    sigma, saturated (0/1), R_r, R_b) into ``out`` (a float array of length >= NW_FORCES)."""
    Ft, Fl, Fts, Fls, ref, dt_, dl_, dn, rr, rb = _shear(Fp, Rr, Rb, Fm, lc, soil, v_t, v_l, rim, v_eps)
    loaded = Fp > 0
    sig = min(dn / ref, 1.0)
    lat = min(max(dl_ / ref, -1.0), 1.0)
    beta = math.atan(v_l / max(abs(v_t), v_eps))
    out[W_FT] = Ft
    out[W_FL] = Fl
    out[W_FTS] = Fts
    out[W_FLS] = Fls
    out[W_TAU] = R * Fts
    if loaded:
        sgn = np.sign(rim) if rim != 0 else np.sign(v_t)
        out[W_SLIP] = min(max(sgn * dt_ / ref, -1.0), 1.0)
        out[W_Z] = z
        out[W_LAT] = lat
        out[W_SIG] = sig
        out[W_SAT] = 1.0 if dn >= ref else 0.0
    else:
        out[W_SLIP] = out[W_Z] = out[W_LAT] = out[W_SIG] = out[W_SAT] = 0.0
    out[W_BETA] = beta
    out[W_RR] = rr
    out[W_RB] = rb


@nb.njit(cache=True, error_model="numpy")
def wheel_forces(soil, R, b, Fn, v_t, v_l, rim, g, v_eps, dig, kappa, out):
    """One wheel of :func:`..wheel_forward.wheel_forces` on a first-order soil with the dig-in
    ``dig`` [m] and compaction fraction ``kappa`` (``dig = 0``: the static law): results into
    ``out`` (indices ``W_*``, see :func:`kinematic_part`)."""
    Fp, z, Rr, Rb, Fm, lc = load_part(Fn, soil, R, b, g, dig, kappa)
    kinematic_part(Fp, z, Rr, Rb, Fm, lc, soil, R, v_t, v_l, rim, v_eps, out)


@nb.njit(cache=True, error_model="numpy")
def motor_torque_limit(omega, stall_torque, no_load_speed, power):
    """``(tau_max, d tau_max / d omega)`` [N m, N m s] of :func:`..coupled.motor_torque_limit`
    (inf parameters: unlimited)."""
    w = abs(omega)
    sg = np.sign(omega)
    frac = 0.0 if np.isinf(no_load_speed) else w / no_load_speed
    if np.isinf(stall_torque):
        lin = np.inf
    else:
        lin = stall_torque * max(1.0 - frac, 0.0)
    if np.isinf(stall_torque) or np.isinf(no_load_speed) or frac >= 1.0:
        dlin = 0.0
    else:
        dlin = -stall_torque * sg / no_load_speed
    if np.isinf(power):
        pw = np.inf
    else:
        pw = power / w if w > 0 else np.inf
    if np.isinf(pw):
        dpw = 0.0
    else:
        ww = w if w > 0 else 1.0
        dpw = -power * sg / ww**2
    if lin <= pw:
        return lin, dlin
    return pw, dpw


@nb.njit(cache=True, error_model="numpy")
def dig_in_target(
    slip, R, drive_coeff, drive_exponent, brake_coeff, brake_exponent, brake_cap, static_cap, z_static
):
    """``(e*, capped)`` of :func:`..sinkage_state.dig_in_target` [m, bool] (with ``z_static``)."""
    s = min(max(slip, -1.0), 1.0)
    drive = drive_coeff * max(s, 0.0) ** drive_exponent
    brake = brake_coeff * max(-s, 0.0) ** brake_exponent
    capped = brake > brake_cap and s < 0
    e = R * (drive if s >= 0 else min(brake, brake_cap))
    if static_cap < math.inf:  # (inf: no cap)
        limit = static_cap * max(z_static, 0.0)
        if e > limit:
            return limit, True
    return e, capped


@nb.njit(cache=True, error_model="numpy")
def relaxation_length(z_target, R, relaxation_lengths):
    """Rut length ``relaxation_lengths sqrt(2 R max(z*, 0))`` [m]
    (:func:`..sinkage_state.relaxation_length`)."""
    return relaxation_lengths * math.sqrt(2.0 * R * max(z_target, 0.0))


@nb.njit(cache=True, error_model="numpy")
def relax(e, e_target, distance, length):
    """``e* + (e - e*) exp(-distance / length)`` [m] (:func:`..sinkage_state.relax`; length 0:
    the target at once)."""
    x = distance / length if length > 0 else np.inf
    return e_target + (e - e_target) * math.exp(-x)


@nb.njit(cache=True, error_model="numpy")
def row_uses_stress_law(soils, soil_index):
    """True when any of a row's six wheels stands on a stress-law soil
    (``SOIL_DTYPE.law == LAW_WONG_REECE``): the compiled coupled evaluation does not run it."""
    for w in range(6):
        if soils[soil_index[w]].law == LAW_WONG_REECE:
            return True
    return False
