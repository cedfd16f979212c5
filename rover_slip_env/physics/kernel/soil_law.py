"""Per-wheel scalar soil laws for the compiled stepper (numba).

:func:`sinkage_bekker` is :func:`..wheel_soil.sinkage` for one wheel: the exact inverse of the
Bekker normal force of a rigid wheel (closed form where the contact length reaches the wheel
width, else Newton in ``ln z`` by the shared :func:`.._kernels.sinkage_newton1`, the same
iteration the numpy path runs). The closed-form branch and the shape factor are the numpy
formulas written for scalars; the shape factor uses ``math.lgamma`` where numpy uses
``scipy.special.gammaln`` (they agree to a few ulp, so the two sinkages agree to ~1e-15
relative; tests/test_kernel_placement.py holds them together).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._kernels import sinkage_newton1

__all__ = ["shape_factor", "shape_factors", "sinkage_bekker", "sinkage_bekker_c", "sinkage_soil"]

_SQRT2 = math.sqrt(2.0)
_SQRTPI = math.sqrt(math.pi)


@nb.njit(cache=True)
def shape_factor(n):
    """``sqrt(pi) Gamma(n+1) / (sqrt(2) Gamma(n+3/2))`` (:func:`..wheel_soil._shape_factor`)."""
    return _SQRTPI / _SQRT2 * math.exp(math.lgamma(n + 1.0) - math.lgamma(n + 1.5))


@nb.njit(cache=True)
def sinkage_bekker(Fn, R, b, n, k_c, k_phi):
    """Sinkage z [m] of a rigid wheel (radius R [m], width b [m]) under the normal force Fn [N]
    on a Bekker soil (n [-], k_c [N/m^(n+1)], k_phi [N/m^(n+2)]); Fn <= 0 gives 0.
    Scalar form of :func:`..wheel_soil.sinkage` (same branches, same Newton iteration)."""
    return sinkage_bekker_c(Fn, R, b, n, k_c, k_phi, shape_factor(n))


@nb.njit(cache=True)
def shape_factors(n):
    """:func:`shape_factor` of each element of ``n`` (the soil table's ``shape_factor`` field:
    the same compiled expression, so a packed table gives bit for bit the sinkage that
    :func:`sinkage_bekker` computes)."""
    out = np.empty(n.shape[0])
    for i in range(n.shape[0]):
        out[i] = shape_factor(n[i])
    return out


@nb.njit(cache=True)
def sinkage_bekker_c(Fn, R, b, n, k_c, k_phi, C):
    """:func:`sinkage_bekker` with its shape factor ``C`` = :func:`shape_factor` ``(n)`` given
    (two ``lgamma`` and an ``exp``, a fifth of the sinkage's cost, saved per call)."""
    if not Fn > 0.0:
        return 0.0
    # branch l_c >= b: k = k_c / b + k_phi is constant -> closed form
    k_wide = k_c / b + k_phi
    z_wide = (Fn / (C * b * math.sqrt(R) * k_wide)) ** (1.0 / (n + 0.5))
    z_b = b * b / (2.0 * R)
    if z_wide >= z_b:
        return z_wide
    # branch l_c < b: A z^n + B z^(n+1/2) = Fn, Newton in y = ln z from the smaller one-term root
    A = C * b * k_c / _SQRT2
    B = C * b * math.sqrt(R) * k_phi
    lnF = math.log(Fn)
    yA = (lnF - math.log(A)) / n if A > 0.0 else math.inf
    yB = (lnF - math.log(B)) / (n + 0.5) if B > 0.0 else math.inf
    y = min(yA, yB)
    if A > 0.0 and B > 0.0:
        y = sinkage_newton1(y, math.log(A), math.log(B), n, lnF)
    return math.exp(y)


@nb.njit(cache=True)
def sinkage_soil(Fn, soil, R, b):
    """:func:`sinkage_bekker` with the soil given as a :data:`.layout.SOIL_DTYPE` record."""
    return sinkage_bekker_c(Fn, R, b, soil.n, soil.k_c, soil.k_phi, soil.shape_factor)
