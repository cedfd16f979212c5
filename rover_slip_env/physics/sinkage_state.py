"""Slip-sinkage (dig-in) as state: the coupled model's (``-v1``) per-wheel rut depth.

Departure from the paper (EDRES has static sinkage only: ``z = z_s(Fn)``, the inverse of the
Bekker load integral). In the coupled model each wheel carries a **dig-in** ``e`` [m], the
depth it has dug below the static sinkage of its current load (``RoverState.dig_in``, (N, 6)).
Its total sinkage is

    z = z_s(Fn) + e.

The static part follows the load at once (the soil's load-sinkage response is quasi-static);
the dig-in is history. Law (state per wheel, SI units):

* **target**: ``e* = R f(s)`` with ``s`` the wheel's longitudinal slip and

      f(s) = a s^p                         for 0 <= s <= 1 (driving; fitted 0 < s <= 0.9),
      f(s) = min(a_b |s|^p_b, f_cap)       for -1 <= s < 0 (braking),

  ``f_cap = brake_cap`` (0.3): the K10 data's braking dig-in (+36 mm = 0.62 R at s = -1) is
  beyond the first-order law's validity (a locked wheel bulldozes a bow wave); where
  ``a_b |s|^p_b > f_cap`` the target is capped and the wheel is flagged (``capped``,
  ``StepInfo.dig_in_capped``).
* **relaxation** over a rut length of one contact length ``l_c = sqrt(2 R (z_s + e*))`` swept by
  the contact, the distance ``x`` being that of the faster of the rim and the hub,
  ``dx = max(|R omega|, |v_hub|) dt`` (the rim's whenever the wheel drives, s >= 0; the hub's
  for a locked wheel dragged): ``de/dx = (e* - e) / l_c``. Over a sub-step of length ``h`` with
  the target held (the sub-step's evaluation) this is integrated exactly,

      e <- e* + (e - e*) exp(-max(|R omega|, |v_hub|) h / l_c)

  (:func:`relax`), unconditionally stable and monotone for any ``h``. A wheel spinning in place
  digs in while its hub does not move; a freely rolling wheel (s -> 0, e* -> 0) recovers
  towards its static sinkage with e-folding length ``l_c`` rolled.
* an unloaded wheel (Fn = 0, off the ground) leaves its rut: ``e = 0``.
* a wheel on a stress-law soil (``law = "wong_reece"``) has ``e* = 0``: the slip-sinkage is
  already part of that law (:mod:`.wong_reece`, "Sinkage lag"); adding a dig-in would count
  it twice.

Feedback (:func:`.wheel_forward.wheel_forces`, ``dig_in=`` and ``compaction_fraction=``):

* the **contact geometry**: placement lowers each hub and contact point by ``e``
  (:meth:`.stepper.RoverSim.place`), so a rover that digs in sinks (the static sinkage is
  not in the geometry, as in EDRES: the rim of a wheel at static sinkage touches the surface);
* the lateral **bulldozing** resistance ``R_b`` is that of the total sinkage ``z``;
* the **compaction resistance** ``R_r`` is that of the compaction depth
  ``z_s + kappa e`` with ``kappa = compaction_fraction``. The design ``kappa = 1`` (the whole dug
  depth is compacted rut) is refuted by the same K10 sweep: with the K10 soil's Bekker fields
  it predicts a drawbar pull of -162 N at s = 0.9 (measured +1.5 N), and it leaves no
  equilibrium for any default rover on flat dry sand (runaway to full slip: no wheel radius up
  0.10-0.30 m helps IARES). Most of the dug depth is excavated soil carried to the rear by the
  slip, not compacted: ``kappa`` is fitted to the K10 driving drawbar pulls
  (:func:`fit_dig_in`, docs/coupled-model.md "Sinkage as state");
* the shear (F_m, l_c in the Janosi patch) stays that of the load's static sinkage, the
  sinkage the law was calibrated at. The normal load is the equilibrium (min-norm) load, not
  Bekker's load at ``z``: the dig-in is history, not a load balance.

Energy: the dig-in moves the rover vertically (placement), the loads do the work
``sum Fn n_z de`` on the soil (:func:`.coupled.energy_terms` ``sinkage`` term; the rigid
out-of-plane motion of the body: :func:`.coupled.sinking_motion`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = [
    "DigInParams",
    "DigInFit",
    "DEFAULT_DIG_IN",
    "dig_in_target",
    "relax",
    "dig_in_rate",
    "relaxation_length",
    "fit_dig_in",
]


@dataclass(frozen=True)
class DigInParams:
    """Parameters of the dig-in law (module docstring). Dimensionless unless stated."""

    drive_coeff: float  # -, a: dig-in / R = a s^p while driving
    drive_exponent: float  # -, p
    brake_coeff: float  # -, a_b: dig-in / R = a_b |s|^p_b while braking (capped)
    brake_exponent: float  # -, p_b
    brake_cap: float = 0.3  # -, largest braking dig-in / R (beyond: outside validity, flagged)
    # -, largest dig-in / static sinkage (beyond: capped and flagged); inf (default): no cap.
    # The K10 rows reach 0.85 of their static datum; 1.0 stops the runaway on a soil that hardly
    # sinks (heavy clay, docs/coupled-model.md), but binds on lightly loaded wheels and stiffer
    # sands of the -v1 distributions too, so it is an option, not the default
    static_cap: float = math.inf
    compaction_fraction: float = 0.0  # -, kappa: part of the dig-in that counts as compacted rut
    relaxation_lengths: float = 1.0  # -, rut length in contact lengths l_c
    source: str = ""  # provenance

    _BOUNDS = {
        "drive_coeff": (0.0, 1.0),
        "drive_exponent": (0.1, 5.0),
        "brake_coeff": (0.0, 2.0),
        "brake_exponent": (0.1, 5.0),
        "brake_cap": (0.0, 0.8),
        "static_cap": (0.0, math.inf),  # (inf: no cap)
        "compaction_fraction": (0.0, 1.0),
        "relaxation_lengths": (0.05, 20.0),
    }

    def __post_init__(self):
        for f in fields(self):
            if f.name not in self._BOUNDS:
                continue
            v = getattr(self, f.name)
            lo, hi = self._BOUNDS[f.name]
            number = not isinstance(v, bool) and isinstance(v, (int, float))
            if not number or not (math.isfinite(v) or (f.name == "static_cap" and v == math.inf)):
                raise ValueError(f"DigInParams.{f.name} = {v!r} must be a finite number in [{lo:g}, {hi:g}]")
            if not lo <= v <= hi:
                raise ValueError(
                    f"DigInParams.{f.name} = {v!r} is outside the allowed range [{lo:g}, {hi:g}]"
                )


#: Shipped dig-in law: :func:`fit_dig_in` on ``configs/data/k10_smooth_wheel.csv`` (R = 58 mm);
#: the numbers and their uncertainties are in docs/coupled-model.md ("Sinkage as state"), a
#: test refits them.
DEFAULT_DIG_IN = DigInParams(
    drive_coeff=0.22680369,
    drive_exponent=0.76047198,
    brake_coeff=0.62671950,
    brake_exponent=1.93345091,
    brake_cap=0.3,
    compaction_fraction=0.01763816,
    relaxation_lengths=1.0,
    source="fit_dig_in(): K10 smooth-wheel slip sweep (C. Pavlov, CMU 2022), depth vs slip, R = 58 mm",
)


def dig_in_target(slip, radius, params: DigInParams = DEFAULT_DIG_IN, z_static=None):
    """Target dig-in ``e* = R f(s)`` [m] and ``capped`` (bool: braking beyond ``brake_cap``,
    or, given the static sinkage ``z_static`` [m], ``e*`` beyond ``static_cap z_static``)."""
    s = np.clip(np.asarray(slip, dtype=float), -1.0, 1.0)
    R = np.asarray(radius, dtype=float)
    drive = params.drive_coeff * np.maximum(s, 0.0) ** params.drive_exponent
    brake = params.brake_coeff * np.maximum(-s, 0.0) ** params.brake_exponent
    capped = (brake > params.brake_cap) & (s < 0)
    e = R * np.where(s >= 0, drive, np.minimum(brake, params.brake_cap))
    if z_static is not None and math.isfinite(params.static_cap):
        limit = params.static_cap * np.maximum(np.asarray(z_static, dtype=float), 0.0)
        capped = capped | (e > limit)
        e = np.minimum(e, limit)
    return e, capped


def relaxation_length(z_target, radius, params: DigInParams = DEFAULT_DIG_IN):
    """Rut length ``relaxation_lengths * sqrt(2 R z*)`` [m] at the target total sinkage z*."""
    return params.relaxation_lengths * np.sqrt(2.0 * np.asarray(radius, float) * np.maximum(z_target, 0.0))


def relax(e, e_target, distance, length):
    """Exact first-order update ``e* + (e - e*) exp(-distance / length)`` [m] (``length`` 0:
    the target at once)."""
    e, et = np.asarray(e, float), np.asarray(e_target, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(length > 0, np.asarray(distance, float) / np.where(length > 0, length, 1.0), np.inf)
    return et + (e - et) * np.exp(-x)


def dig_in_rate(e, e_target, speed, length):
    """``de/dt = (e* - e) speed / length`` [m/s] (the law's rate at the start of a sub-step)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(
            length > 0, (np.asarray(e_target, float) - e) * speed / np.where(length > 0, length, 1.0), 0.0
        )


# ------------------------------------------------------------------------------ the fit


@dataclass(frozen=True)
class DigInFit:
    """Result of :func:`fit_dig_in` (``std``: 1 sigma from the covariance of the fit)."""

    params: DigInParams
    drive: dict = field(default_factory=dict)  # values, std, rms_mm, n, datum_mm
    brake: dict = field(default_factory=dict)
    compaction: dict = field(default_factory=dict)  # kappa, std, rms_N, rms_N_kappa0, n


def _power_fit(s, depth, R_mm):
    from scipy.optimize import curve_fit

    def model(s, d0, a, p):
        return d0 + R_mm * a * s**p

    popt, pcov = curve_fit(model, s, depth, p0=[float(np.min(depth)), 0.3, 1.0], maxfev=20000)
    r = depth - model(s, *popt)
    return popt, np.sqrt(np.diag(pcov)), float(np.sqrt(np.mean(r**2))), pcov



def _power_law_summary(p, sd, rms_mm, rows) -> dict:
    """A power-law fit's (datum [mm], coefficient, exponent) with their standard errors, its
    RMS residual [mm] and the number of trials it used (``rows``: a boolean mask)."""
    names = ("datum_mm", "coeff", "exponent")
    out = {k: float(v) for k, v in zip(names, p, strict=True)}
    out |= {f"{k.removesuffix('_mm')}_std": float(v) for k, v in zip(names, sd, strict=True)}
    return out | {"rms_mm": rms_mm, "n": int(np.sum(rows))}

def fit_dig_in(data=None, radius=None, width=None, soil=None) -> DigInFit:
    """Fit the dig-in law to a single-wheel slip sweep (default: the shipped K10 table).

    * driving: ``depth_mm = d0 + 1000 R a s^p`` (``scipy.optimize.curve_fit``) over the driving
      rows (0 < s <= 0.9) and the free-rolling rows (|s| < 0.01), which fix the datum ``d0``
      (the rig's depth zero is unknown; the driving rows alone cannot separate ``d0`` from the
      power law);
    * braking: the same form in ``|s|`` over the braking rows (s < -0.01) and the free-rolling
      rows;
    * compaction fraction ``kappa``: least squares of the driving rows' drawbar pull,
      ``DP = F(s; z_s) - R_r(z_s + kappa e)`` with the first-order law on ``soil`` (default the
      K10 soil's Bekker fields, ``k10_sand_wong_reece`` run on the first-order law),
      ``e = R a s^p`` and ``z_s`` the static sinkage of the row's measured load, weighted by the
      force standard deviations (floor 0.01 N).

    Standard deviations are from the covariance (``curve_fit``, residual-scaled)."""
    from dataclasses import replace

    from scipy.optimize import curve_fit

    from .fit import K10_RADIUS, K10_WIDTH, check_wheel_table
    from .soil import load_soil
    from .wheel_soil import compaction_resistance, shear_force, sinkage

    if data is None:
        from .._resources import config_dir

        data = config_dir() / "data" / "k10_smooth_wheel.csv"
    t = check_wheel_table(data)
    R = K10_RADIUS if radius is None else float(radius)
    b = K10_WIDTH if width is None else float(width)
    soil = replace(load_soil("k10_sand_wong_reece"), law="bekker_janosi") if soil is None else soil
    s, depth = t["slip"], t["wheel_depth_mm"]
    free = np.abs(s) < 0.01
    drv = (s > 0) & (s <= 0.9)
    brk = s < -0.01
    pd, sd, rms_d, _ = _power_fit(np.where(free, 0.0, s)[drv | free], depth[drv | free], 1000 * R)
    pb, sb, rms_b, _ = _power_fit(np.where(free, 0.0, -s)[brk | free], depth[brk | free], 1000 * R)
    # compaction fraction from the driving drawbar pulls
    Fn, DP = t["normal_load_N"][drv], t["longitudinal_force_N"][drv]
    sig = np.maximum(t["longitudinal_force_std_N"][drv], 0.01)
    zs = sinkage(Fn, soil, R, b)
    e = R * pd[1] * s[drv] ** pd[2]
    F = shear_force(s[drv], 0.0, Fn, soil, R, b)
    Rr0 = compaction_resistance(zs, soil, R, b)
    dRr = compaction_resistance(zs + e, soil, R, b) - Rr0

    def dp(_, kap):
        return F - Rr0 - kap * dRr

    kp, kc = curve_fit(dp, s[drv], DP, p0=[0.01], sigma=sig)
    params = DigInParams(
        drive_coeff=float(pd[1]),
        drive_exponent=float(pd[2]),
        brake_coeff=float(pb[1]),
        brake_exponent=float(pb[2]),
        compaction_fraction=float(np.clip(kp[0], 0.0, 1.0)),
        source=DEFAULT_DIG_IN.source,
    )
    return DigInFit(
        params=params,
        drive=_power_law_summary(pd, sd, rms_d, drv | free),
        brake=_power_law_summary(pb, sb, rms_b, brk | free),
        compaction=dict(
            kappa=float(kp[0]),
            std=float(np.sqrt(kc[0, 0])),
            rms_N=float(np.sqrt(np.mean((dp(None, kp[0]) - DP) ** 2))),
            rms_N_kappa0=float(np.sqrt(np.mean((dp(None, 0.0) - DP) ** 2))),
            rms_N_kappa1=float(np.sqrt(np.mean((dp(None, 1.0) - DP) ** 2))),
            n=int(np.sum(drv)),
        ),
    )
