"""One wheel on soil, both ways round: the rover's inverse and the single-wheel test bed.

* :func:`wheel_response` is what the rover stepper runs per wheel: from the net contact
  forces (Fn, Ft, Fl) of the statics and the wheel rate, the sinkage, the resistances, the
  raw shear, its direction xi, the slip and the hub velocity (docs/physics.md sections 2-3).
* :func:`single_wheel` is a virtual single-wheel rig: load, slip and slip angle imposed,
  drawbar pull, lateral force, sinkage and torque measured.

Both use the same functions of :mod:`.wheel_soil` and :mod:`.kinematics`, and running the rig
forward then :func:`wheel_response` on its forces gives back its slip and slip angle (a test).

Raw traction. The paper writes ``F_t^s = sign(F_t) (|F_t| + R_r)``. Here the compaction
resistance opposes the rolling direction: ``F_t^s = F_t + R_r sign(omega)``. Both agree
whenever the net force points along the rolling direction (driving, the paper's case, and
flat ground, where the paper uses the sign of the wheel rate); for a braking wheel the
paper's form counts R_r twice and breaks the rig/inverse agreement above. A wheel that does
not turn has no rolling resistance.

Hub velocity. The contact slides over the soil at ``(R omega - v_t, -v_l)``, along the shear
direction xi, with magnitude ``sigma * ref``, ``ref = max(|R omega|, |v_t|)`` (the rim speed
when driving, the hub speed when braking). So ``v_t = f_s(s, omega)`` and
``v_l = -sigma sin(xi) ref``, the lateral slip ``sigma sin xi`` capped at +-1. A saturated wheel
that does not turn slides at the sliding speed ``a`` against the force it cannot carry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import SLIDE_SPEED, hub_speed
from .motion import raw_traction
from .wheel_soil import (
    _abs_cos,
    bulldozing_resistance,
    compaction_resistance,
    contact_length,
    resultant_slip_from_shear,
    saturation_force,
    shear_ratio,
    sinkage,
)

__all__ = ["WheelResponse", "wheel_response", "SingleWheelResult", "single_wheel"]


@dataclass(frozen=True)
class WheelResponse:
    """Per-wheel output of :func:`wheel_response` (all arrays of the input's shape)."""

    sinkage: np.ndarray  # m
    R_r: np.ndarray  # N, compaction resistance
    R_b: np.ndarray  # N, lateral bulldozing
    F_t_shear: np.ndarray  # N, raw longitudinal shear demand
    F_l_shear: np.ndarray  # N, raw lateral shear demand
    xi: np.ndarray  # rad, shear direction atan2(F_l^s, F_t^s)
    sigma: np.ndarray  # -, resultant slip
    slip: np.ndarray  # -, longitudinal slip in [-1, 1]
    lateral_slip: np.ndarray  # -, sigma sin(xi) capped to [-1, 1]
    saturated: np.ndarray  # bool, demand >= F(1, xi): the wheel spins out or slides
    v_t: np.ndarray  # m/s, hub speed along t
    v_l: np.ndarray  # m/s, hub speed along l


def wheel_response(Fn, Ft, Fl, omega, soil, radius, width, g=9.81, slide_speed=SLIDE_SPEED, saturated=None):
    """Slip and hub velocity of wheels carrying net contact forces ``(Fn, Ft, Fl)`` [N] at
    wheel rate ``omega`` [rad/s]; see the module docstring. Unloaded wheels (``Fn <= 0``)
    roll without slip. ``saturated`` optionally marks wheels known to be at the soil's
    limit (the stepper's traction-limited statics), whatever rounding says."""
    Fn = np.maximum(np.asarray(Fn, dtype=float), 0.0)
    Ft = np.asarray(Ft, dtype=float)
    Fl = np.asarray(Fl, dtype=float)
    om = np.asarray(omega, dtype=float)
    R = np.asarray(radius, dtype=float)
    loaded = Fn > 0
    z = sinkage(Fn, soil, R, width)
    Rr = compaction_resistance(z, soil, R, width)
    Rb = bulldozing_resistance(z, soil, R, width, g)
    roll = np.sign(om)
    Fts = np.where(loaded, raw_traction(Ft, Rr, om), 0.0)
    Fls = np.where(loaded, np.sign(Fl) * np.maximum(np.abs(Fl) - Rb, 0.0), 0.0)
    xi = np.arctan2(Fls, Fts)
    Fs = np.hypot(Fts, Fls)
    sigma = resultant_slip_from_shear(Fs, Fn, soil, R, width)
    sat = loaded & (Fs > 0) & (Fs >= saturation_force(xi, Fn, soil, R, width))
    if saturated is not None:
        sat = sat | (loaded & (Fs > 0) & np.asarray(saturated, dtype=bool))
    cx = _abs_cos(xi)
    with np.errstate(invalid="ignore"):
        s_mag = np.where(sat | ~np.isfinite(sigma), 1.0, np.minimum(sigma * cx, 1.0))
    # driving when the shear pushes along the rolling direction; a locked wheel only brakes
    along = Fts * roll
    s = np.where(along > 0, s_mag, np.where(Fts != 0, -s_mag, 0.0))
    s = np.where(loaded, s, 0.0)
    sig_fin = np.where(np.isfinite(sigma), sigma, np.where(cx > 0, 1.0 / np.where(cx > 0, cx, 1.0), 1.0))
    sig_fin = np.where(sat, np.where(cx > 0, 1.0 / np.where(cx > 0, cx, 1.0), np.inf), sig_fin)
    sin_xi = np.where(Fs > 0, Fls / np.where(Fs > 0, Fs, 1.0), 0.0)
    cos_xi = np.where(Fs > 0, Fts / np.where(Fs > 0, Fs, 1.0), 1.0)
    with np.errstate(invalid="ignore"):
        s_lat = np.clip(np.nan_to_num(sig_fin * sin_xi), -1.0, 1.0)
    s_lat = np.where(loaded, s_lat, 0.0)
    direction = np.where(Fts > 0, -1.0, 1.0)
    v_t = hub_speed(s, om, R, slide_speed, direction)
    ref = np.maximum(np.abs(R * om), np.abs(v_t))
    v_l = -s_lat * ref
    locked_sliding = sat & (om == 0)
    v_t = np.where(locked_sliding, -slide_speed * cos_xi, v_t)
    v_l = np.where(locked_sliding, -slide_speed * sin_xi, v_l)
    return WheelResponse(
        sinkage=z,
        R_r=Rr,
        R_b=Rb,
        F_t_shear=Fts,
        F_l_shear=Fls,
        xi=xi,
        sigma=np.where(loaded, sigma, 0.0),
        slip=s,
        lateral_slip=s_lat,
        saturated=sat,
        v_t=v_t,
        v_l=v_l,
    )


@dataclass(frozen=True)
class SingleWheelResult:
    """Output of :func:`single_wheel` (arrays of the broadcast input shape)."""

    drawbar_pull: np.ndarray  # N, F_t - R_r along the heading
    lateral_force: np.ndarray  # N, soil reaction along the wheel axis (left positive)
    sinkage: np.ndarray  # m
    torque: np.ndarray  # N m, driving torque R F_t
    shear: np.ndarray  # N, resultant shear F(sigma)
    xi: np.ndarray  # rad, shear direction
    sigma: np.ndarray  # -, resultant slip
    compaction_resistance: np.ndarray  # N
    bulldozing_resistance: np.ndarray  # N
    contact_length: np.ndarray  # m


def single_wheel(soil, radius, width, load, slip, slip_angle_deg=0.0, g=9.81, law=None) -> SingleWheelResult:
    """Virtual single-wheel test bed: a wheel of ``radius`` x ``width`` [m] under ``load`` [N]
    at longitudinal ``slip`` in [-1, 1] with the hub velocity at ``slip_angle_deg`` to the
    heading (positive: the hub moves to the left, so the lateral force is negative).

    The rim speed is normalised to 1 when driving (``v_t = 1 - s``) and the hub speed to 1
    when braking (``R omega = 1 + s``); the contact then slides at ``(R omega - v_t, -v_l)``,
    ``v_l = v_t tan(beta)``, whose angle is xi and whose size over ``max(R omega, v_t)`` is
    the resultant slip sigma. The soil gives ``F_m h(sigma l_c / K)`` along xi; R_r opposes
    the rolling and R_b the lateral motion.

    ``law``: ``"bekker_janosi"`` (this first-order law) or ``"wong_reece"`` (the stress law,
    :func:`~.wong_reece.wong_reece_single_wheel`, same rig kinematics); default ``soil.law``
    (``"bekker_janosi"`` for a ``SoilBatch``).
    """
    law = getattr(soil, "law", "bekker_janosi") if law is None else law
    if law == "wong_reece":
        return _single_wheel_wong_reece(soil, radius, width, load, slip, slip_angle_deg, g)
    if law != "bekker_janosi":
        raise ValueError(f"law = {law!r} is not one of ['bekker_janosi', 'wong_reece']")
    s, beta, W, R, b = np.broadcast_arrays(
        np.clip(np.asarray(slip, dtype=float), -1.0, 1.0),
        np.radians(np.asarray(slip_angle_deg, dtype=float)),
        np.maximum(np.asarray(load, dtype=float), 0.0),
        np.asarray(radius, dtype=float),
        np.asarray(width, dtype=float),
    )
    rw = np.where(s >= 0, 1.0, 1.0 + s)
    v_t = np.where(s >= 0, 1.0 - s, 1.0)
    v_l = v_t * np.tan(beta)
    dx, dy = rw - v_t, -v_l
    ref = np.maximum(rw, v_t)
    sigma = np.hypot(dx, dy) / ref
    xi = np.arctan2(dy, dx)
    z = sinkage(W, soil, R, b)
    lc = contact_length(z, R)
    Fm = lc * b * soil.c + W * soil.tan_phi
    F = Fm * shear_ratio(sigma * lc / soil.K)
    Rr = compaction_resistance(z, soil, R, b)
    Rb = bulldozing_resistance(z, soil, R, b, g)
    # direction cosines from the components (not cos/sin of xi): exact zeros stay zeros
    d = np.hypot(dx, dy)
    cos_xi = np.where(d > 0, dx / np.where(d > 0, d, 1.0), 1.0)
    sin_xi = np.where(d > 0, dy / np.where(d > 0, d, 1.0), 0.0)
    Ft = F * cos_xi
    Fl = F * sin_xi
    return SingleWheelResult(
        drawbar_pull=Ft - Rr,
        lateral_force=Fl - np.sign(v_l) * Rb,
        sinkage=z,
        torque=R * Ft,
        shear=F,
        xi=xi,
        sigma=sigma,
        compaction_resistance=Rr,
        bulldozing_resistance=Rb,
        contact_length=lc,
    )


def _single_wheel_wong_reece(soil, radius, width, load, slip, slip_angle_deg, g) -> SingleWheelResult:
    """:func:`single_wheel` on the Wong-Reece stress law (the rig's outputs from its stresses)."""
    from .wong_reece import rig_kinematics, wong_reece_single_wheel

    r = wong_reece_single_wheel(soil, radius, width, load, slip, slip_angle_deg, g)
    vt, vl, rw = rig_kinematics(slip, slip_angle_deg)
    dx, dy = rw - vt, -vl
    shape = r.Ft.shape
    return SingleWheelResult(
        drawbar_pull=r.Ft,
        lateral_force=r.Fl,
        sinkage=r.sinkage,
        torque=r.torque,
        shear=np.hypot(r.Ft + r.compaction_resistance, r.Fl - r.side_wall),
        xi=np.broadcast_to(np.arctan2(dy, dx), shape).copy(),
        sigma=np.broadcast_to(np.hypot(dx, dy) / np.maximum(rw, vt), shape).copy(),
        compaction_resistance=r.compaction_resistance,
        bulldozing_resistance=np.abs(r.side_wall),
        contact_length=np.asarray(radius, dtype=float) * (r.theta_f - r.theta_r),
    )
