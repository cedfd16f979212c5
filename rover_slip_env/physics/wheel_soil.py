"""Rigid smooth wheel on deformable soil: the EDRES first-order terramechanic model.

Every function is vectorised: ``z``, ``Fn``, ``slip``, ``xi``, ``radius``, ``width`` and the
soil fields broadcast together (any leading shape, e.g. (N, 6) for N rovers). ``soil`` is a
:class:`~rover_slip_env.physics.soil.Soil` (scalars) or a ``SoilBatch`` (arrays).

Model (``docs/physics.md`` section 2; R radius, b width, z sinkage):

* contact length ``l_c = sqrt(2 R z)``; loaded width ``l_w = min(b, l_c)``;
  ``k = k_c / l_w + k_phi``.
* normal force ``Fn = b k sqrt(R) z^(n+1/2) sqrt(pi) Gamma(n+1) / (sqrt(2) Gamma(n+3/2))``:
  the exact integral of the Bekker pressure ``k z(x)^n`` over the front contact of a
  parabolic rim ``z(x) = z - x^2 / (2R)``.
* sinkage: the exact inverse of ``Fn(z)``. For ``l_c >= b`` it is closed form; for
  ``l_c < b`` the equation ``A z^n + B z^(n+1/2) = Fn`` is solved by Newton's method in
  ``log z``, which on this convex function converges monotonically from an upper bound;
  it stops on convergence to machine precision, not after a fixed count.
* compaction resistance ``R_r = b k z^(n+1) / (n+1)``.
* lateral bulldozing ``R_b = l_c (rho g z^2 K_p^2 / 2 + 2 c z K_p)``.
* maximum shear ``F_m = l_c b c + Fn tan(phi)``.
* shear along direction xi (Janosi-Hanamoto over the patch):
  ``F(s, xi) = F_m h(u)``, ``u = s l_c / (K cos xi)``, ``h(u) = 1 - (1 - e^-u) / u``.
  ``sigma = s / cos xi`` is the resultant slip, so ``u = sigma l_c / K``.
* its inverse: ``h(u) = r = F / F_m`` has the root ``u = 1/a + W_0(-(1/a) e^(-1/a))``,
  ``a = 1 - r`` (principal Lambert W). Near ``r -> 0`` W_0 sits at its branch point and
  loses digits, so the series ``u = 2r + 4/3 r^2 + ...`` is used there; both are polished by
  one Newton step, giving round trips to ~1e-14.

Signs: ``shear_force`` is odd in the slip and even in xi (it uses ``|cos xi|``);
``slip_from_shear`` is odd in the force. ``xi = +-90 deg`` (pure lateral shear) has
``cos xi = 0``: the longitudinal slip is exactly 0 and the resultant slip stays finite
(see :func:`resultant_slip_from_shear`); ``shear_force(s > 0, 90 deg)`` is the fully
developed lateral shear ``F_m``.
"""

from __future__ import annotations

import numpy as np

from ._kernels import sinkage_newton as _sinkage_newton

__all__ = [
    "contact_length",
    "bekker_k",
    "normal_force",
    "sinkage",
    "compaction_resistance",
    "bulldozing_resistance",
    "max_shear",
    "shear_ratio",
    "shear_ratio_inverse",
    "shear_force",
    "slip_from_shear",
    "resultant_slip_from_shear",
    "saturation_force",
]

_SQRT2 = np.sqrt(2.0)
_SQRTPI = np.sqrt(np.pi)


def _f(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def contact_length(z, radius) -> np.ndarray:
    """First-order contact length ``l_c = sqrt(2 R z)`` [m] (0 for z <= 0)."""
    return np.sqrt(2.0 * _f(radius) * np.maximum(_f(z), 0.0))


def bekker_k(z, soil, radius, width) -> np.ndarray:
    """``k = k_c / l_w + k_phi`` with ``l_w = min(b, l_c)`` [N/m^(n+2)] (inf as z -> 0 if k_c > 0)."""
    lw = np.minimum(_f(width), contact_length(z, radius))
    with np.errstate(divide="ignore", invalid="ignore"):
        kc_term = np.where(soil.k_c > 0, soil.k_c / lw, 0.0)
    return kc_term + soil.k_phi


def _shape_factor(n) -> np.ndarray:
    """``sqrt(pi) Gamma(n+1) / (sqrt(2) Gamma(n+3/2))``, the integral of (1-t^2)^n times sqrt(2)."""
    from scipy.special import gammaln  # (imported where used)

    n = _f(n)
    return _SQRTPI / _SQRT2 * np.exp(gammaln(n + 1.0) - gammaln(n + 1.5))


def normal_force(z, soil, radius, width) -> np.ndarray:
    """Normal force [N] carried at sinkage ``z`` [m] (Bekker, parabolic rim, exact integral)."""
    z = _f(z)
    R, b = _f(radius), _f(width)
    zp = np.maximum(z, 0.0)
    C = _shape_factor(soil.n)
    lc = contact_length(zp, R)
    # Fn = C b sqrt(R) (k_c / l_w + k_phi) z^(n+1/2); the k_c / l_c term is rewritten
    # k_c / sqrt(2R) z^n so that z = 0 gives 0 and not 0 * inf.
    kc_part = np.where(
        lc < b,
        soil.k_c / np.sqrt(2.0 * R) * zp**soil.n,
        soil.k_c / b * zp ** (soil.n + 0.5),
    )
    return C * b * np.sqrt(R) * (kc_part + soil.k_phi * zp ** (soil.n + 0.5))


def sinkage(Fn, soil, radius, width) -> np.ndarray:
    """Sinkage ``z`` [m] under normal force ``Fn`` [N]: the exact inverse of :func:`normal_force`.

    Piecewise: where the load is enough for ``l_c >= b`` the inverse is closed form (k is
    constant); below, ``A z^n + B z^(n+1/2) = Fn`` is solved by monotone Newton iterations in
    ``log z`` to machine precision. ``Fn <= 0`` gives 0.
    """
    Fn = _f(Fn)
    R, b = _f(radius), _f(width)
    n = _f(soil.n)
    kc, kphi = _f(soil.k_c), _f(soil.k_phi)
    shape = np.broadcast_shapes(Fn.shape, R.shape, b.shape, n.shape, kc.shape, kphi.shape)
    Fn, R, b, n, kc, kphi = (np.broadcast_to(a, shape).ravel() for a in (Fn, R, b, n, kc, kphi))
    C = _shape_factor(n)
    pos = Fn > 0
    Fp = np.where(pos, Fn, 1.0)

    # branch l_c >= b: k = k_c / b + k_phi is constant -> closed form
    k_wide = kc / b + kphi
    z_wide = (Fp / (C * b * np.sqrt(R) * k_wide)) ** (1.0 / (n + 0.5))
    z_b = b**2 / (2.0 * R)  # sinkage at which l_c = b
    wide = z_wide >= z_b

    # branch l_c < b: A z^n + B z^(n+1/2) = Fn
    A = C * b * kc / _SQRT2
    B = C * b * np.sqrt(R) * kphi
    lnF = np.log(Fp)
    with np.errstate(divide="ignore"):
        yA = np.where(A > 0, (lnF - np.log(np.where(A > 0, A, 1.0))) / n, np.inf)
        yB = np.where(B > 0, (lnF - np.log(np.where(B > 0, B, 1.0))) / (n + 0.5), np.inf)
    # each one-term solution bounds the root from above; Newton on the convex
    # f(y) = ln(A e^(n y) + B e^((n+1/2) y)) - ln Fn then decreases monotonically to it
    y = np.minimum(yA, yB)
    todo = ~wide & pos & (A > 0) & (B > 0)
    lnA = np.log(np.where(A > 0, A, 1.0))
    lnB = np.log(np.where(B > 0, B, 1.0))
    y = _sinkage_newton(y, todo, lnA, lnB, n, lnF)
    z = np.where(wide, z_wide, np.exp(y))
    return np.where(pos, z, 0.0).reshape(shape)


def compaction_resistance(z, soil, radius, width) -> np.ndarray:
    """Compaction (rolling) resistance ``R_r = b k z^(n+1) / (n+1)`` [N]."""
    z = np.maximum(_f(z), 0.0)
    b = _f(width)
    lc = contact_length(z, radius)
    lw = np.minimum(b, lc)
    # k z^(n+1) = k_c z^(n+1) / l_w + k_phi z^(n+1); k_c z / l_w -> 0 as z -> 0
    with np.errstate(divide="ignore", invalid="ignore"):
        kc_part = np.where(lw > 0, soil.k_c * z ** (soil.n + 1.0) / np.where(lw > 0, lw, 1.0), 0.0)
    return b * (kc_part + soil.k_phi * z ** (soil.n + 1.0)) / (soil.n + 1.0)


def bulldozing_resistance(z, soil, radius, width, g=9.81) -> np.ndarray:
    """Lateral bulldozing ``R_b = l_c (rho g z^2 K_p^2 / 2 + 2 c z K_p)`` [N] (Rankine passive)."""
    z = np.maximum(_f(z), 0.0)
    lc = contact_length(z, radius)
    Kp = soil.K_p
    return lc * (soil.rho * _f(g) * z**2 * Kp**2 / 2.0 + 2.0 * soil.c * z * Kp) + 0.0 * _f(width)


def max_shear(Fn, soil, radius, width) -> np.ndarray:
    """Mohr-Coulomb maximum shear ``F_m = l_c b c + Fn tan(phi)`` [N] at the sinkage of ``Fn``."""
    Fn = np.maximum(_f(Fn), 0.0)
    z = sinkage(Fn, soil, radius, width)
    return contact_length(z, radius) * _f(width) * soil.c + Fn * soil.tan_phi


# --- the Janosi-Hanamoto patch function h(u) = 1 - (1 - e^-u)/u and its inverse -------------

_H_SERIES_U = 0.1  # below: Taylor series of h (cancellation-free); above: expm1 form


def shear_ratio(u) -> np.ndarray:
    """``h(u) = 1 - (1 - e^-u) / u`` for ``u >= 0``: shear force over F_m, accurate near 0."""
    u = np.maximum(_f(u), 0.0)
    small = u < _H_SERIES_U
    us = np.where(small, u, 0.0)
    # h(u) = sum_{k>=1} (-1)^(k+1) u^k / (k+1)!  (12 terms: error < u^13/14! < 1e-24)
    term = us / 2.0
    acc = term.copy()
    for k in range(2, 13):
        term = -term * us / (k + 1)
        acc = acc + term
    with np.errstate(divide="ignore", invalid="ignore"):
        ub = np.where(small, 1.0, u)
        big = np.where(np.isinf(ub), 1.0, (ub + np.expm1(-ub)) / ub)
    return np.where(small, acc, big)


def _shear_ratio_du(u) -> np.ndarray:
    """``h'(u) = (1 - e^-u (1 + u)) / u^2``, with its series near 0."""
    u = np.maximum(_f(u), 0.0)
    small = u < _H_SERIES_U
    us = np.where(small, u, 0.0)
    # h'(u) = sum_{k>=1} (-1)^(k+1) k u^(k-1) / (k+1)!
    fact_term = np.full_like(us, 0.5)  # u^(k-1) / (k+1)!, k = 1
    acc = fact_term.copy()
    for k in range(2, 13):
        fact_term = fact_term * us / (k + 1)
        acc = acc + (-1) ** (k + 1) * k * fact_term
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ub = np.where(small, 1.0, u)
        big = (-np.expm1(-ub) - ub * np.exp(-ub)) / ub**2
    return np.where(small, acc, big)


def shear_ratio_inverse(r) -> np.ndarray:
    """Solve ``h(u) = r`` for ``u >= 0``, ``0 <= r < 1`` (``u = inf`` for ``r >= 1``).

    Closed form ``u = 1/a + W_0(-(1/a) e^(-1/a))``, ``a = 1 - r``; for small ``r`` the series
    ``u = 2r + 4/3 r^2 + 10/9 r^3 + 136/135 r^4`` replaces W_0 near its branch point. One
    Newton step on ``h(u) = r`` then brings either to full precision.
    """
    from scipy.special import lambertw  # (imported where used: the numpy reference's only need)

    r = _f(r)
    rc = np.clip(r, 0.0, 1.0)
    sat = rc >= 1.0
    ri = np.where(sat, 0.5, rc)
    a = 1.0 - ri
    inv_a = 1.0 / a
    with np.errstate(under="ignore", over="ignore", invalid="ignore"):
        w = lambertw(-inv_a * np.exp(-inv_a), 0).real
    u_w = inv_a + w
    u_s = ri * (2.0 + ri * (4.0 / 3.0 + ri * (10.0 / 9.0 + ri * (136.0 / 135.0))))
    u = np.where(ri < 0.05, u_s, u_w)
    for _ in range(2):
        d = _shear_ratio_du(u)
        u = np.maximum(u - (shear_ratio(u) - ri) / np.where(d > 0, d, 1.0), 0.0)
    return np.where(sat, np.inf, np.where(ri <= 0, 0.0, u))


def _abs_cos(xi) -> np.ndarray:
    c = np.abs(np.cos(_f(xi)))
    # cos(+-pi/2) is 6e-17 in floating point: call anything below 1e-15 exactly lateral
    return np.where(c < 1e-15, 0.0, c)


def shear_force(slip, xi, Fn, soil, radius, width) -> np.ndarray:
    """Resultant shear ``F(s, xi)`` [N] for longitudinal slip ``s`` along direction ``xi`` [rad].

    ``F = sign(s) F_m h(|s| l_c / (K |cos xi|))``. At ``|cos xi| = 0`` any ``s != 0`` gives the
    fully developed ``F_m``; ``s = 0`` gives 0.
    """
    s = _f(slip)
    Fn = np.maximum(_f(Fn), 0.0)
    z = sinkage(Fn, soil, radius, width)
    lc = contact_length(z, radius)
    Fm = lc * _f(width) * soil.c + Fn * soil.tan_phi
    cx = _abs_cos(xi)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(np.abs(s) > 0, np.abs(s) * lc / (soil.K * cx), 0.0)
    return np.sign(s) * Fm * shear_ratio(u)


def saturation_force(xi, Fn, soil, radius, width) -> np.ndarray:
    """``F(s = 1, xi)`` [N]: the most shear the soil gives at direction xi (``F_m`` at 90 deg)."""
    return shear_force(np.ones_like(_f(xi)), xi, Fn, soil, radius, width)


def resultant_slip_from_shear(F, Fn, soil, radius, width) -> np.ndarray:
    """Resultant slip ``sigma = u K / l_c`` >= 0 that develops shear ``|F|`` (inf if ``|F| >= F_m``)."""
    F = np.abs(_f(F))
    Fn = np.maximum(_f(Fn), 0.0)
    z = sinkage(Fn, soil, radius, width)
    lc = contact_length(z, radius)
    Fm = lc * _f(width) * soil.c + Fn * soil.tan_phi
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(Fm > 0, F / np.where(Fm > 0, Fm, 1.0), np.where(F > 0, np.inf, 0.0))
        u = shear_ratio_inverse(r)
        return np.where(u > 0, u * soil.K / np.where(lc > 0, lc, 1.0), 0.0) + np.where(
            (lc <= 0) & (u > 0), np.inf, 0.0
        )


def slip_from_shear(F, xi, Fn, soil, radius, width) -> np.ndarray:
    """Longitudinal slip ``s`` that develops shear ``F`` [N] along ``xi`` [rad]; inverse of
    :func:`shear_force`. Odd in ``F``; ``+-1`` where ``|F| >= F(1, xi)`` (the wheel spins
    out); exactly 0 at ``xi = +-90 deg`` below saturation."""
    F = _f(F)
    sigma = resultant_slip_from_shear(F, Fn, soil, radius, width)
    cx = _abs_cos(xi)
    Fsat = saturation_force(xi, Fn, soil, radius, width)
    sat = np.abs(F) >= Fsat
    with np.errstate(invalid="ignore"):
        s = np.where(np.isfinite(sigma), sigma * cx, 1.0)
    s = np.minimum(s, 1.0)
    return np.sign(F) * np.where(sat, 1.0, s)
