"""One wheel's first-order (Bekker / Janosi-Hanamoto) response, compiled, per wheel of a row.

Scalar versions of :mod:`..wheel_soil` (:func:`sinkage`, :func:`shear_ratio`,
:func:`shear_ratio_inverse`, :func:`saturation_force`) and of :func:`..wheel.wheel_response`,
expression for expression (the same branches, the same order of operations, the same signed
zeros), so that they agree with the numpy reference to rounding. ``soil`` is one record of
:data:`.layout.SOIL_DTYPE`.

Departures (rounding only):

* the principal Lambert W of the Janosi inverse is computed here by Halley's iteration from a
  branch-point / series start (numpy: ``scipy.special.lambertw``); both are followed by the
  same two Newton steps on ``h(u) = r``, which bring either to full precision: the resultant
  slip agrees to ~1e-15 relative;
* the sinkage is :func:`.soil_law.sinkage_soil` (shared with the compiled placement), whose
  shape factor uses ``math.lgamma`` (numpy: ``scipy.special.gammaln``), equal to an ulp.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..kinematics import BRAKE_FLOOR
from ..wheel_soil import _H_SERIES_U  # the series/closed-form switch of h(u)
from .soil_law import shape_factor, sinkage_soil

#: The sinkage [m] of ``Fn`` [N] on a SOIL_DTYPE record (kplace's :func:`.soil_law.sinkage_soil`:
#: the closed form for l_c >= b, the shared Newton iteration of :mod:`.._kernels` below).
sinkage = sinkage_soil

__all__ = [
    "shape_factor",
    "sinkage",
    "shear_ratio",
    "shear_ratio_du",
    "lambertw0",
    "shear_ratio_inverse",
    "abs_cos",
    "saturation_force",
    "saturation_force_at",
    "hub_speed",
    "wheel_response",
]

_INV_E = math.exp(-1.0)


@nb.njit(cache=True)
def _sign(x):
    """np.sign for a finite float (0.0 for either zero)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@nb.njit(cache=True)
def shear_ratio(u):
    """``h(u) = 1 - (1 - e^-u) / u`` (:func:`..wheel_soil.shear_ratio`)."""
    u = max(u, 0.0) if u == u else u
    if u < _H_SERIES_U:
        term = u / 2.0
        acc = term
        for k in range(2, 13):
            term = -term * u / (k + 1)
            acc = acc + term
        return acc
    if math.isinf(u):
        return 1.0
    return (u + math.expm1(-u)) / u


@nb.njit(cache=True)
def shear_ratio_du(u):
    """``h'(u)`` (wheel_soil._shear_ratio_du)."""
    u = max(u, 0.0) if u == u else u
    if u < _H_SERIES_U:
        fact_term = 0.5
        acc = 0.5
        for k in range(2, 13):
            fact_term = fact_term * u / (k + 1)
            acc = acc + float((-1) ** (k + 1) * k) * fact_term
        return acc
    return (-math.expm1(-u) - u * math.exp(-u)) / u**2


@nb.njit(cache=True)
def lambertw0(x):
    """Principal branch ``W_0(x)`` for ``-1/e <= x <= 0``: Halley's iteration from the
    branch-point series (x near -1/e) or the Taylor series at 0, to convergence."""
    if x <= -_INV_E:
        return -1.0
    if x == 0.0:
        return 0.0
    if x < -0.25:
        p = math.sqrt(max(2.0 * (math.e * x + 1.0), 0.0))
        w = -1.0 + p * (1.0 + p * (-1.0 / 3.0 + p * (11.0 / 72.0)))
    else:
        w = x * (1.0 + x * (-1.0 + x * 1.5))
    for _ in range(50):
        ew = math.exp(w)
        fw = w * ew - x
        wp1 = w + 1.0
        if wp1 <= 0.0 or fw == 0.0:
            break
        dw = fw / (ew * wp1 - (w + 2.0) * fw / (2.0 * wp1))
        w -= dw
        if abs(dw) <= 1e-15 * (1.0 + abs(w)):
            break
    return w


@nb.njit(cache=True)
def shear_ratio_inverse(r):
    """Solve ``h(u) = r`` (:func:`..wheel_soil.shear_ratio_inverse`; ``inf`` for r >= 1)."""
    rc = min(max(r, 0.0), 1.0) if r == r else r
    if rc >= 1.0:
        return np.inf
    ri = rc
    if ri < 0.05:
        u = ri * (2.0 + ri * (4.0 / 3.0 + ri * (10.0 / 9.0 + ri * (136.0 / 135.0))))
    else:
        a = 1.0 - ri
        inv_a = 1.0 / a
        u = inv_a + lambertw0(-inv_a * math.exp(-inv_a))
    for _ in range(2):
        d = shear_ratio_du(u)
        u = max(u - (shear_ratio(u) - ri) / (d if d > 0 else 1.0), 0.0)
    if ri <= 0:
        return 0.0
    return u


@nb.njit(cache=True)
def abs_cos(xi):
    """``|cos xi|``, below 1e-15 exactly 0 (wheel_soil._abs_cos)."""
    c = abs(math.cos(xi))
    return 0.0 if c < 1e-15 else c


@nb.njit(cache=True)
def saturation_force_at(xi, Fn, z, soil, R, b):
    """``F(s = 1, xi)`` [N] at the sinkage ``z`` of ``max(Fn, 0)`` (saves the sinkage solve)."""
    Fn = max(Fn, 0.0)
    lc = math.sqrt(2.0 * R * max(z, 0.0))
    Fm = lc * b * soil.c + Fn * soil.tan_phi
    cx = abs_cos(xi)
    den = soil.K * cx
    if den == 0.0:
        u = np.nan if lc == 0.0 else np.inf
    else:
        u = lc / den
    return Fm * shear_ratio(u)


@nb.njit(cache=True)
def saturation_force(xi, Fn, soil, R, b):
    """``F(s = 1, xi)`` [N]: the most shear the soil gives along ``xi`` [rad] under ``Fn`` [N]
    (:func:`..wheel_soil.saturation_force`)."""
    return saturation_force_at(xi, Fn, sinkage(max(Fn, 0.0), soil, R, b), soil, R, b)


@nb.njit(cache=True)
def hub_speed(s, om, R, a, direction):
    """Hub speed along t [m/s] (:func:`..kinematics.hub_speed`)."""
    s = min(max(s, -1.0), 1.0)
    rw = R * om
    if s >= 0:
        return rw * (1.0 - s)
    sgn = _sign(rw) if rw != 0 else _sign(direction)
    braking = abs(rw) / max(1.0 + s, BRAKE_FLOOR) + (a if s <= -1.0 else 0.0)
    return sgn * braking


@nb.njit(cache=True)
def wheel_response(Fn, Ft, Fl, om, soil, R, b, g, slide_speed, forced, ev, w):
    """Wheel ``w`` of :func:`..wheel.wheel_response`: writes ``sinkage, R_r, R_b, F_t_shear,
    F_l_shear, xi, sigma, slip, lateral_slip, saturated, v_t, v_l`` of the EVAL_DTYPE record
    ``ev`` at index ``w``. ``forced``: the wheel is known to be at the soil's limit (the
    stepper's traction-limited statics)."""
    Fn = max(Fn, 0.0)
    loaded = Fn > 0
    z = sinkage(Fn, soil, R, b)
    n = soil.n
    # compaction resistance R_r = b k z^(n+1) / (n+1)
    zc = max(z, 0.0)
    lc = math.sqrt(2.0 * R * zc)
    lw = min(b, lc)
    zn1 = zc ** (n + 1.0)
    kc_part = soil.k_c * zn1 / lw if lw > 0 else 0.0
    Rr = b * (kc_part + soil.k_phi * zn1) / (n + 1.0)
    # bulldozing R_b = l_c (rho g z^2 K_p^2 / 2 + 2 c z K_p)
    Kp = soil.K_p
    Rb = lc * (soil.rho * g * zc**2 * Kp**2 / 2.0 + 2.0 * soil.c * zc * Kp) + 0.0 * b
    roll = _sign(om)
    if loaded:
        Fts = Ft + Rr * roll
        Fls = _sign(Fl) * max(abs(Fl) - Rb, 0.0)
    else:
        Fts = 0.0
        Fls = 0.0
    xi = math.atan2(Fls, Fts)
    Fs = math.hypot(Fts, Fls)
    # resultant slip from the shear (resultant_slip_from_shear)
    Fm = lc * b * soil.c + Fn * soil.tan_phi
    if Fm > 0:
        r = Fs / Fm
    else:
        r = np.inf if Fs > 0 else 0.0
    u = shear_ratio_inverse(r)
    if u > 0:
        sigma = u * soil.K / (lc if lc > 0 else 1.0) + (np.inf if lc <= 0 else 0.0)
    else:
        sigma = 0.0
    Fsat = saturation_force_at(xi, Fn, z, soil, R, b)
    sat = loaded and Fs > 0 and Fs >= Fsat
    if forced:
        sat = sat or (loaded and Fs > 0)
    cx = abs_cos(xi)
    fin = not (math.isinf(sigma) or math.isnan(sigma))
    if sat or not fin:
        s_mag = 1.0
    else:
        s_mag = min(sigma * cx, 1.0)
    along = Fts * roll
    if along > 0:
        s = s_mag
    elif Fts != 0:
        s = -s_mag
    else:
        s = 0.0
    if not loaded:
        s = 0.0
    if fin:
        sig_fin = sigma
    else:
        sig_fin = 1.0 / cx if cx > 0 else 1.0
    if sat:
        sig_fin = 1.0 / cx if cx > 0 else np.inf
    sin_xi = Fls / Fs if Fs > 0 else 0.0
    cos_xi = Fts / Fs if Fs > 0 else 1.0
    sl = sig_fin * sin_xi
    if math.isnan(sl):
        sl = 0.0
    s_lat = min(max(sl, -1.0), 1.0)
    if not loaded:
        s_lat = 0.0
    direction = -1.0 if Fts > 0 else 1.0
    v_t = hub_speed(s, om, R, slide_speed, direction)
    ref = max(abs(R * om), abs(v_t))
    v_l = -s_lat * ref
    if sat and om == 0:
        v_t = -slide_speed * cos_xi
        v_l = -slide_speed * sin_xi
    ev.sinkage[w] = z
    ev.R_r[w] = Rr
    ev.R_b[w] = Rb
    ev.F_t_shear[w] = Fts
    ev.F_l_shear[w] = Fls
    ev.xi[w] = xi
    ev.sigma[w] = sigma if loaded else 0.0
    ev.slip[w] = s
    ev.lateral_slip[w] = s_lat
    ev.saturated[w] = 1 if sat else 0
    ev.v_t[w] = v_t
    ev.v_l[w] = v_l
