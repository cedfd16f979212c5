"""The forward wheel-soil law: from a wheel's load and kinematics to the soil's forces on it.

This is the per-wheel law of the kinematically coupled rover model
(:mod:`rover_slip_env.physics.coupled`). The EDRES chain (:func:`.wheel.wheel_response`)
runs the model the other way round (forces in, slip out); here the slip comes from the
kinematics and the forces follow. The Bekker-Janosi first-order implementation below only
calls the functions of :mod:`.wheel_soil` (:func:`sinkage`, :func:`shear_force`,
:func:`compaction_resistance`, :func:`bulldozing_resistance`); it copies no formula.

Interface contract (any other wheel-soil law, e.g. a Wong-Reece stress distribution, must
match it to plug into the coupled rover model)
------------------------------------------------------------------------------------------

``wheel_forces(soil, radius, width, Fn, v_t, v_l, rim_speed, g, v_eps) -> WheelForces``

* every array argument broadcasts against every other (the rover model calls it with
  shape (N, 6) and with a leading stack of perturbations, (K, N, 6)); ``soil`` is a
  :class:`~rover_slip_env.physics.soil.Soil` or a ``SoilBatch`` whose fields broadcast too.
* ``Fn`` [N] normal load (``<= 0``: the wheel carries nothing, every force is 0);
  ``v_t``, ``v_l`` [m/s] the hub's velocity over the ground along the wheel's longitudinal
  axis t (forward) and lateral axis l (left); ``rim_speed = R omega`` [m/s] (positive:
  the wheel turns forward); ``g`` [m/s^2]; ``v_eps`` [m/s] > 0 the regularisation speed.
* returned fields, all of the broadcast shape:

  - ``Ft`` [N]: net soil force on the wheel along t = ``Ft_shear - R_r sat(v_t / v_eps)``
    (the drawbar pull: shear minus the compaction resistance, which opposes the hub's
    motion over the ground);
  - ``Fl`` [N]: net soil force along l = ``Fl_shear - R_b sat(v_l / v_eps)``;
  - ``Ft_shear``, ``Fl_shear`` [N]: the shear the soil exerts on the rim at the contact;
  - ``torque`` [N m]: the axle torque the motor must deliver, ``R Ft_shear`` (positive
    drives the wheel forward). Compaction and bulldozing act on the hub's translation and
    need no axle torque (first-order model; a stress-distribution law would include the
    moment of its normal stresses here);
  - ``sinkage`` [m], ``R_r`` [N] compaction resistance, ``R_b`` [N] lateral bulldozing
    resistance (magnitudes, >= 0);
  - ``slip`` [-] longitudinal slip in [-1, 1] (sign convention of
    :func:`.kinematics.slip_ratio`: positive when the rim outruns the hub in the rolling
    direction), ``slip_angle`` [rad] of the hub velocity to the wheel heading
    (``atan(v_l / max(|v_t|, v_eps))``, left positive), ``lateral_slip`` [-];
  - ``sigma`` [-] the resultant slip of the contact, ``saturated`` (bool) where the shear
    is at the soil's limit (``sigma >= 1``).

  The energy balance of the rover model (:func:`.coupled.energy_terms`) uses law-independent
  forms: shear power ``torque omega - Ft_shear v_t - Fl_shear v_l`` (here ``Ft_shear (rim -
  v_t) - Fl_shear v_l >= 0``), compaction ``(Ft_shear - Ft) v_t`` (here ``R_r sat(v_t /
  v_eps) v_t >= 0``) and bulldozing ``(Fl_shear - Fl) v_l`` (here ``R_b sat(v_l / v_eps) v_l
  >= 0``).

Laws. :func:`wheel_forces` is the one dispatch on ``soil.law``: ``"bekker_janosi"`` runs the
first-order law below, ``"wong_reece"`` the stress law
(:func:`.wong_reece.wong_reece_wheel_forces`, whose result class
:class:`.wong_reece.WongReeceWheelForces` is a :class:`WheelForces` and documents each field's
meaning under that law: e.g. ``torque = R^2 b int tau_t``, not ``R Ft_shear``, and
``Ft = Ft_shear - d R_r`` with ``d`` the travel direction). A ``SoilBatch`` may mix them.

Kinematics and regularisation (Bekker-Janosi implementation)
------------------------------------------------------------

The contact point of the rim moves over the soil at ``(v_t - R omega, v_l)``; the soil
slides under it at ``d = (R omega - v_t, -v_l)``. With the reference speed

    ``ref = max(|R omega|, |v_t|, v_eps)``

the resultant slip is ``sigma = min(|d| / ref, 1)`` and the shear is the Janosi-Hanamoto
patch integral of :func:`.wheel_soil.shear_force`, ``F = F_m h(sigma l_c / K)``, along
``d / |d|``. Where ``|R omega|`` or ``|v_t|`` exceeds ``v_eps`` this is the EDRES slip
exactly (driving ``s = 1 - v/(R omega)``, braking ``s = R omega / v - 1``), so the
single-wheel rig (:func:`.wheel.single_wheel`) and this law give the same forces; below
``v_eps`` (a wheel at rest on a rover at rest) the shear grows linearly from 0 instead of
jumping. ``sigma`` is capped at 1 (the EDRES saturation ``F(1, xi)``: docs/physics.md section 2):
a wheel spinning in place, or driven forward while the hub slides back, gives the most the
soil can. The reported slip is ``s = clip(sgn (R omega - v_t) / ref, -1, 1)``, ``sgn`` the
sign of ``R omega`` (of ``v_t`` for a wheel at rest).

``sat(x)`` is the C1 saturation ``x (3 - x^2) / 2`` for ``|x| < 1`` and ``sign(x)`` beyond:
the compaction resistance of a rolling or dragged wheel is the full ``R_r`` once its hub
moves faster than ``v_eps`` (so EDRES's flat-ground balance ``F_t = R_r`` holds exactly),
a wheel spinning in place pays none, and the lateral bulldozing rises smoothly with the
lateral hub speed (no jump at slip angle 0+).
Departures from the paper: the regularisation speed ``v_eps`` (the paper has none: its slip
is undefined at rest) and the smooth sign of R_r and R_b (the paper switches them with the
sign of the force).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .wheel_soil import bulldozing_resistance, compaction_resistance, shear_force, sinkage

__all__ = ["V_EPS", "WheelForces", "wheel_forces", "smooth_sign", "contact_slip"]

#: Default regularisation speed v_eps [m/s] of the coupled model: 1 % of IARES's nominal
#: 0.10 m/s (assumed; below it slip is measured against v_eps instead of the wheel's speeds).
V_EPS = 1e-3


@dataclass(frozen=True)
class WheelForces:
    """Output of :func:`wheel_forces` (arrays of the broadcast input shape, SI units)."""

    Ft: np.ndarray  # N, net soil force along t: Ft_shear - R_r sat(v_t / v_eps)
    Fl: np.ndarray  # N, net soil force along l: Fl_shear - R_b sat(v_l / v_eps)
    Ft_shear: np.ndarray  # N, shear on the rim along t
    Fl_shear: np.ndarray  # N, shear on the rim along l
    torque: np.ndarray  # N m, axle torque the motor delivers (R Ft_shear), positive driving
    sinkage: np.ndarray  # m
    slip: np.ndarray  # -, longitudinal slip in [-1, 1]
    slip_angle: np.ndarray  # rad, hub velocity to the heading, left positive
    lateral_slip: np.ndarray  # -, -v_l / ref, in [-1, 1]
    sigma: np.ndarray  # -, resultant slip of the contact in [0, 1]
    saturated: np.ndarray  # bool, sigma >= 1: the shear is at the soil's limit
    R_r: np.ndarray  # N, compaction resistance (magnitude)
    R_b: np.ndarray  # N, lateral bulldozing resistance (magnitude)


def smooth_sign(x) -> np.ndarray:
    """C1 saturation: ``x (3 - x^2) / 2`` for ``|x| < 1``, ``sign(x)`` beyond."""
    x = np.asarray(x, dtype=float)
    xc = np.clip(x, -1.0, 1.0)
    return xc * (3.0 - xc * xc) / 2.0


def contact_slip(v_t, v_l, rim_speed, v_eps):
    """Slip kinematics of the contact shared by both laws (module docstring): returns
    ``(ref, d_t, d_l, dn, sigma, lateral_slip, slip_angle, saturated)`` with ``ref =
    max(|R omega|, |v_t|, v_eps)``, ``d = (R omega - v_t, -v_l)`` the soil's slide under the
    rim, ``dn = |d|``, ``sigma = min(dn / ref, 1)``, ``lateral_slip = clip(d_l / ref, -1, 1)``,
    ``slip_angle = atan(v_l / max(|v_t|, v_eps))``, ``saturated = dn >= ref``."""
    v_t = np.asarray(v_t, dtype=float)
    v_l = np.asarray(v_l, dtype=float)
    rim = np.asarray(rim_speed, dtype=float)
    ve = np.asarray(v_eps, dtype=float)
    ref = np.maximum(np.maximum(np.abs(rim), np.abs(v_t)), ve)
    dt_, dl_ = rim - v_t, -v_l
    dn = np.hypot(dt_, dl_)
    sig = np.minimum(dn / ref, 1.0)
    lat = np.clip(dl_ / ref, -1.0, 1.0)
    beta = np.arctan(v_l / np.maximum(np.abs(v_t), ve))
    return ref, dt_, dl_, dn, sig, lat, beta, dn >= ref


def wheel_forces(
    soil,
    radius,
    width,
    Fn,
    v_t,
    v_l,
    rim_speed,
    g=9.81,
    v_eps=V_EPS,
    *,
    sinkage_guess=None,
    dig_in=None,
    compaction_fraction=0.0,
) -> WheelForces:
    """Soil forces on wheels at load ``Fn`` [N] whose hubs move at ``(v_t, v_l)`` [m/s] with
    rim speed ``R omega`` [m/s]; the interface contract is in the module docstring.

    The ONE dispatch on the wheel-soil law: each entry runs the law its soil selects
    (``soil.law``): ``"bekker_janosi"`` this module's first-order law,
    ``"wong_reece"`` :func:`.wong_reece.wong_reece_wheel_forces` (its fields' meanings under
    that law: :class:`.wong_reece.WongReeceWheelForces`). A ``SoilBatch`` may mix the laws:
    each law is computed on its own entries and the results are scattered into one
    :class:`WheelForces` of the broadcast shape. ``sinkage_guess`` [m] (optional, broadcast):
    a start for the stress law's load-to-sinkage solve (e.g. the unperturbed sinkage for the
    solver's finite-difference stack); it changes the iteration count only (the first-order
    sinkage is closed-form and ignores it).

    ``dig_in`` [m] (optional, broadcast; first-order law only, the stress law ignores it: its
    slip-sinkage is part of the law): the wheel's dig-in state (:mod:`.sinkage_state`). The reported
    ``sinkage`` is then ``z_s(Fn) + dig_in``, ``R_b`` that of this sinkage and ``R_r`` that of
    the compaction depth ``z_s(Fn) + compaction_fraction * dig_in``; the shear is that of the
    load's static sinkage. ``dig_in=None`` (EDRES, the static law) is the law unchanged."""
    law = np.asarray(getattr(soil, "law", "bekker_janosi"))
    fo = {} if dig_in is None else dict(dig_in=dig_in, compaction_fraction=compaction_fraction)
    if not np.any(law == "wong_reece"):
        return _first_order(soil, radius, width, Fn, v_t, v_l, rim_speed, g, v_eps, **fo)
    from .wong_reece import wong_reece_wheel_forces

    def wr(so, *a, guess=sinkage_guess):
        r = wong_reece_wheel_forces(so, *a, sinkage_guess=guess)
        return WheelForces(**{k: getattr(r, k) for k in WheelForces.__dataclass_fields__})

    if np.all(law == "wong_reece"):
        return wr(soil, radius, width, Fn, v_t, v_l, rim_speed, g, v_eps)
    # mixed batch: broadcast everything, run each law on its entries, scatter
    from .soil import _BATCH_FIELDS, SoilBatch

    args = [np.asarray(a, dtype=float) for a in (radius, width, Fn, v_t, v_l, rim_speed, g, v_eps)]
    shape = np.broadcast_shapes(soil.shape, *(a.shape for a in args))
    if dig_in is not None:
        shape = np.broadcast_shapes(shape, np.shape(dig_in))
    lawb = np.broadcast_to(law, shape)
    out = None
    guess = None if sinkage_guess is None else np.asarray(sinkage_guess, dtype=float)
    for name in ("bekker_janosi", "wong_reece"):
        m = lawb == name
        sub = SoilBatch(**{p: np.broadcast_to(getattr(soil, p), shape)[m] for p in _BATCH_FIELDS})
        a = [np.broadcast_to(x, shape)[m] for x in args]
        if name == "wong_reece":
            r = wr(sub, *a, guess=None if guess is None else np.broadcast_to(guess, shape)[m])
        else:
            fo_m = {} if dig_in is None else dict(
                dig_in=np.broadcast_to(np.asarray(dig_in, float), shape)[m],
                compaction_fraction=compaction_fraction,
            )
            r = _first_order(sub, *a, **fo_m)
        if out is None:
            fields = WheelForces.__dataclass_fields__
            out = {k: np.zeros(shape, np.asarray(getattr(r, k)).dtype) for k in fields}
        for k in out:
            out[k][m] = getattr(r, k)
    return WheelForces(**out)


def _first_order(
    soil, radius, width, Fn, v_t, v_l, rim_speed, g=9.81, v_eps=V_EPS, dig_in=None, compaction_fraction=0.0
) -> WheelForces:
    """The Bekker-Janosi first-order law (module docstring); ``dig_in``: :func:`wheel_forces`."""
    Fn = np.maximum(np.asarray(Fn, dtype=float), 0.0)
    v_t = np.asarray(v_t, dtype=float)
    v_l = np.asarray(v_l, dtype=float)
    rim = np.asarray(rim_speed, dtype=float)
    R = np.asarray(radius, dtype=float)
    b = np.asarray(width, dtype=float)
    ve = np.asarray(v_eps, dtype=float)
    loaded = Fn > 0
    z = sinkage(Fn, soil, R, b)
    if dig_in is None:
        Rr = compaction_resistance(z, soil, R, b)
    else:
        e = np.maximum(np.asarray(dig_in, dtype=float), 0.0)
        Rr = compaction_resistance(z + compaction_fraction * e, soil, R, b)
        z = z + e
    Rb = bulldozing_resistance(z, soil, R, b, g)
    ref, dt_, dl_, dn, sig, lat, beta, sat = contact_slip(v_t, v_l, rim, ve)
    F = shear_force(sig, 0.0, Fn, soil, R, b)  # F_m h(sigma l_c / K)
    pos = dn > 0
    unit = np.where(pos, 1.0 / np.where(pos, dn, 1.0), 0.0)
    Fts = np.where(loaded, F * dt_ * unit, 0.0)
    Fls = np.where(loaded, F * dl_ * unit, 0.0)
    Rr = np.where(loaded, Rr, 0.0)
    Rb = np.where(loaded, Rb, 0.0)
    Ft = Fts - Rr * smooth_sign(v_t / ve)
    Fl = Fls - Rb * smooth_sign(v_l / ve)
    sgn = np.where(rim != 0, np.sign(rim), np.sign(v_t))
    slip = np.where(loaded, np.clip(sgn * dt_ / ref, -1.0, 1.0), 0.0)
    return WheelForces(
        Ft=Ft,
        Fl=Fl,
        Ft_shear=Fts,
        Fl_shear=Fls,
        torque=R * Fts,
        sinkage=np.where(loaded, z, 0.0),
        slip=slip,
        slip_angle=beta,
        lateral_slip=np.where(loaded, lat, 0.0),
        sigma=np.where(loaded, sig, 0.0),
        saturated=loaded & sat,
        R_r=Rr,
        R_b=Rb,
    )
