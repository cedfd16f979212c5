"""Wheel-soil validation report: ``rover-slip validate --out DIR [--data CSV] [--quick]``.

:func:`write_report` writes ``DIR/report.md`` with PNG plots beside it, plus two JSON files
holding the numbers behind it (``validation.json``: every section; ``k10_fit.json``: the soil
fitted to the measured single-wheel data). The report has three parts:

1. **Shipped soils.** Drawbar pull over load (DP/W) and sinkage against slip (-1..1) for every
   soil of :func:`~rover_slip_env.physics.available_soils`, on the reference wheel of
   docs/physics.md (R = b = 0.1 m, W = 100 N, g = 9.81 m/s^2), with the DP/W table at
   s = 0.1, 0.2, 0.4, 0.6, 1.0 and the check row of docs/physics.md for ``dry_sand`` beside the computed
   one; and the lateral force against slip angle (0..30 deg) at s = 0.2 on ``dry_sand``.
2. **Closed forms against numerical integration** (``scipy.integrate.quad``): the normal force
   ``Fn(z)``, the compaction resistance ``R_r(z)`` (with k taken at the final sinkage, as the
   closed form does; the work with k varying with the sinkage through ``l_w`` is shown beside
   it as a model difference, not an error) and the patch-integrated Janosi-Hanamoto shear.
3. **Model against the measured K10 smooth-wheel data** (``configs/data/k10_smooth_wheel.csv``,
   C. Pavlov, CMU 2022, MIT licence; or ``data=``): a weighted least-squares fit of
   (k_phi, c, phi_deg, K, n) to the longitudinal force of the slip sweep, starting from
   ``dry_sand``, the RMSE over driving (s > 0) and braking (s < 0) rows, the wheel-depth
   differences against the model's sinkage differences, and "What the model gets wrong",
   written from the numbers obtained.

Fit choices (documented here because they change the numbers):

* model force of a row: ``single_wheel(soil, 0.058, 0.05, W_row, s_row, 0, 9.81).drawbar_pull``
  at the row's measured normal load; only rows at slip angle 0 are used;
* residuals ``(model - data) / max(std, 0.01 N)`` (the data's standard deviation);
* fitted: ``k_phi`` (log10, 1e4..1e8 N/m^(n+2)), ``c`` (0..10 kPa), ``phi_deg`` (15..55 deg),
  ``K`` (log10, 0.5..100 mm), ``n`` (0.3..1.6); fixed at ``dry_sand``'s: ``k_c`` (its unit
  changes with n, and with k_phi and n fitted it is not identifiable), ``rho`` (enters only the
  lateral bulldozing, zero at slip angle 0). The bounds keep every trial soil valid and within
  the range of the shipped sands; the report says which parameters end on a bound.
* a second fit, to the driving rows (s >= -0.01) only, shows what one soil can do on one side.

matplotlib is imported lazily (``Agg`` backend); without it, :func:`write_report` raises an
``ImportError`` saying ``pip install rover-slip-env[plots]``.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy import integrate, optimize

from .. import __version__
from .._resources import config_dir
from ..physics import (
    DEFAULT_SOIL,
    LAWS,
    Soil,
    available_soils,
    bekker_k,
    compaction_resistance,
    contact_length,
    load_soil,
    max_shear,
    normal_force,
    shear_force,
    single_wheel,
    sinkage,
)
from ..physics.fit import UNITS, FitResult, check_wheel_table, fit_soil

__all__ = [
    "write_report",
    "default_data_path",
    "load_wheel_data",
    "fit_first_order",
    "law_fits",
    "fitted_soil_toml",
    "lateral_plausibility",
    "REQUIRED_COLUMNS",
]

# reference wheel of docs/physics.md (check values)
REF_RADIUS = 0.1  # m
REF_WIDTH = 0.1  # m
REF_LOAD = 100.0  # N
G_EARTH = 9.81  # m/s^2
TABLE_SLIPS = (0.1, 0.2, 0.4, 0.6, 1.0)
DESIGN_CHECK_DP_W = (-0.119, -0.017, 0.107, 0.175, 0.240)  # dry_sand, docs/physics.md check values
LATERAL_SLIP = 0.2

# K10 smooth wheel (docs/physics.md, measured data)
K10_RADIUS = 0.058  # m
K10_WIDTH = 0.05  # m
STD_FLOOR = 0.01  # N, floor of the residual weights

REQUIRED_COLUMNS = (
    "slip",
    "longitudinal_force_N",
    "longitudinal_force_std_N",
    "normal_load_N",
    "wheel_depth_mm",
)
OPTIONAL_COLUMNS = ("slip_angle_deg", "lateral_force_N", "lateral_force_std_N", "wheel_depth_std_mm")

#: fitted parameters: (name, fitted in log10, lower, upper, x_scale in the fitted variable)
FIT_SPEC = (
    ("k_phi", True, 1e4, 1e8, 1.0),
    ("c", False, 0.0, 1e4, 1e3),
    ("phi_deg", False, 15.0, 55.0, 10.0),
    ("K", True, 5e-4, 0.1, 1.0),
    ("n", False, 0.3, 1.6, 0.3),
)


# ------------------------------------------------------------------------------------ helpers


def _pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (imported only when plotting)."""
    try:
        import matplotlib
    except ImportError as exc:
        raise ImportError(
            "the validation report draws its plots with matplotlib, which is not installed: "
            "pip install rover-slip-env[plots]"
        ) from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rmse(e: np.ndarray) -> float | None:
    e = np.asarray(e, dtype=float)
    return float(np.sqrt(np.mean(e**2))) if e.size else None


def _fmt(x: float | None, spec: str = ".2f") -> str:
    return "n/a" if x is None or not np.isfinite(x) else format(x, spec)


def _sci(x: float) -> str:
    return f"{x:.2e}"


def _soil_param_str(soil: Soil) -> str:
    return (
        f"c = {soil.c:.4g} Pa, phi = {soil.phi_deg:.4g} deg, n = {soil.n:.4g}, "
        f"k_c = {soil.k_c:.4g} N/m^(n+1), k_phi = {soil.k_phi:.4g} N/m^(n+2), K = {soil.K * 1e3:.4g} mm"
    )


# ------------------------------------------------------------------------------- 1. the soils


def soil_sweeps(quick: bool = False) -> dict[str, Any]:
    """DP/W and sinkage against slip for every shipped soil on the reference wheel, the DP/W
    table, and the lateral force against slip angle on the default soil."""
    slips = np.linspace(-1.0, 1.0, 41 if quick else 201)
    soils = {name: load_soil(name) for name in available_soils()}
    curves, table = {}, []
    for name, soil in soils.items():
        r = single_wheel(soil, REF_RADIUS, REF_WIDTH, REF_LOAD, slips, 0.0, G_EARTH, law="bekker_janosi")
        curves[name] = {
            "dp_w": np.asarray(r.drawbar_pull) / REF_LOAD,
            "sinkage": np.broadcast_to(r.sinkage, slips.shape).copy(),
        }
        t = single_wheel(
            soil, REF_RADIUS, REF_WIDTH, REF_LOAD, np.array(TABLE_SLIPS), 0.0, G_EARTH, law="bekker_janosi"
        )
        z = float(np.asarray(t.sinkage).ravel()[0])
        lc = float(np.asarray(t.contact_length).ravel()[0])
        table.append(
            {
                "soil": name,
                "n": soil.n,
                "sinkage_mm": 1e3 * z,
                "contact_angle_deg": math.degrees(lc / REF_RADIUS),
                "R_r_over_W": float(np.asarray(t.compaction_resistance).ravel()[0]) / REF_LOAD,
                "dp_w": [float(v) / REF_LOAD for v in t.drawbar_pull],
            }
        )
    check = next((row for row in table if row["soil"] == DEFAULT_SOIL), None)
    check_diff = (
        max(abs(a - b) for a, b in zip(check["dp_w"], DESIGN_CHECK_DP_W, strict=True))
        if check is not None
        else None
    )

    soil = soils.get(DEFAULT_SOIL) or load_soil(DEFAULT_SOIL)
    betas = np.concatenate([[0.0], np.linspace(0.25, 30.0, 24 if quick else 120)])
    lat = single_wheel(soil, REF_RADIUS, REF_WIDTH, REF_LOAD, LATERAL_SLIP, betas, G_EARTH)
    lateral = {
        "slip_angle_deg": betas,
        "lateral_force": np.asarray(lat.lateral_force),
        "drawbar_pull": np.asarray(lat.drawbar_pull),
        "bulldozing": float(np.asarray(lat.bulldozing_resistance).ravel()[0]),
    }
    return {
        "slips": slips,
        "curves": curves,
        "table": table,
        "check_max_abs_diff": check_diff,
        "lateral": lateral,
    }


# ------------------------------------------------------------- 2. closed forms against quad


def _quad(f, a: float, b: float, points: tuple[float, ...] = ()) -> float:
    """``quad`` to near machine precision; an integrand with a kink is split at ``points``."""
    cuts = [a, *sorted(p for p in points if a < p < b), b]
    return sum(
        integrate.quad(f, lo, hi, epsabs=0.0, epsrel=1e-13, limit=200)[0]
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)
    )


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.maximum(np.abs(b), 1e-300)
    return np.abs(a - b) / scale


def closed_form_checks(quick: bool = False) -> dict[str, Any]:
    """The closed forms of :mod:`rover_slip_env.physics.wheel_soil` against ``quad``.

    On the reference wheel (R = b = 0.1 m), for the shipped soils (their n spans 0.13..1.6;
    ``quick`` takes four of them), at sinkages on both sides of ``l_c = b`` (z = b^2 / 2R = 50 mm):

    * ``Fn(z)`` against ``b k(z) quad((z - x^2/2R)^n, 0, sqrt(2Rz))``, ``k = bekker_k(z)``;
    * ``R_r(z)`` against ``b k(z) quad(z'^n, 0, z)`` (k frozen at the final z: what the closed
      form assumes), and, for information, against ``b quad(k(z') z'^n, 0, z)`` with k following
      ``l_w(z') = min(b, sqrt(2 R z'))`` (the work of a plate whose loaded length grows with it);
    * ``shear_force(s, 0, Fn)`` against ``(F_m / l_c) quad(1 - exp(-s x / K), 0, l_c)`` (odd in s;
      the integrand is evaluated as ``-expm1`` so that tiny patches keep their digits).
    """
    R, b = REF_RADIUS, REF_WIDTH
    names = available_soils()
    if quick:
        wanted = [DEFAULT_SOIL, "wong_heavy_clay_wes", "wong_clayey_soil_thailand", "wong_snow_us"]
        names = [n for n in wanted if n in names] or names[:4]
    soils = [load_soil(n) for n in names]
    z = np.geomspace(1e-5, 0.09, 8 if quick else 25)
    s = np.linspace(-1.0, 1.0, 12 if quick else 42)
    s = s[s != 0]
    loads = (REF_LOAD,) if quick else (10.0, REF_LOAD, 1000.0)
    z_b = b**2 / (2.0 * R)  # l_c = b: the kink of l_w = min(b, l_c)

    fn_cf = np.empty((len(soils), z.size))
    fn_q = np.empty_like(fn_cf)
    rr_cf = np.empty_like(fn_cf)
    rr_q = np.empty_like(fn_cf)
    rr_var = np.empty_like(fn_cf)
    sh_cf = np.empty((len(soils), len(loads), s.size))
    sh_q = np.empty_like(sh_cf)
    for i, soil in enumerate(soils):
        n, kc, kphi, K = soil.n, soil.k_c, soil.k_phi, soil.K
        k = np.asarray(bekker_k(z, soil, R, b), dtype=float)
        lc = np.asarray(contact_length(z, R), dtype=float)
        fn_cf[i] = normal_force(z, soil, R, b)
        rr_cf[i] = compaction_resistance(z, soil, R, b)

        def k_of(zz: float, kc=kc, kphi=kphi) -> float:
            return kc / min(b, math.sqrt(2.0 * R * zz)) + kphi if zz > 0 else 0.0

        for j, zj in enumerate(z):
            fn_q[i, j] = (
                b * k[j] * _quad(lambda x, zj=zj, n=n: max(zj - x * x / (2 * R), 0.0) ** n, 0.0, lc[j])
            )
            rr_q[i, j] = b * k[j] * _quad(lambda zz, n=n: zz**n, 0.0, zj)
            rr_var[i, j] = b * _quad(lambda zz, n=n: k_of(zz) * zz**n, 0.0, zj, points=(z_b,))
        for m, W in enumerate(loads):
            zW = float(sinkage(W, soil, R, b))
            lcW = float(contact_length(zW, R))
            Fm = float(max_shear(W, soil, R, b))
            sh_cf[i, m] = shear_force(s, 0.0, W, soil, R, b)
            for j, sj in enumerate(s):
                a = abs(sj) / K
                sh_q[i, m, j] = math.copysign(
                    Fm / lcW * _quad(lambda x, a=a: -math.expm1(-a * x), 0.0, lcW), sj
                )

    fn_err, rr_err, sh_err = _rel(fn_cf, fn_q), _rel(rr_cf, rr_q), _rel(sh_cf, sh_q)
    rr_diff = (rr_cf - rr_var) / rr_var
    return {
        "soils": names,
        "n": [s_.n for s_ in soils],
        "z": z,
        "slips": s,
        "loads": list(loads),
        "normal_force": {"closed": fn_cf, "quad": fn_q, "rel_err": fn_err},
        "compaction": {"closed": rr_cf, "quad": rr_q, "rel_err": rr_err},
        "compaction_k_varying": {"quad": rr_var, "rel_diff": rr_diff},
        "shear": {"closed": sh_cf, "quad": sh_q, "rel_err": sh_err},
        "max_rel_err": {
            "normal_force": float(fn_err.max()),
            "compaction_resistance": float(rr_err.max()),
            "shear_force": float(sh_err.max()),
        },
        "max_rel_err_by_soil": {
            name: {
                "normal_force": float(fn_err[i].max()),
                "compaction_resistance": float(rr_err[i].max()),
                "shear_force": float(sh_err[i].max()),
                "compaction_k_varying_rel_diff_min": float(rr_diff[i].min()),
                "compaction_k_varying_rel_diff_max": float(rr_diff[i].max()),
            }
            for i, name in enumerate(names)
        },
    }


# ------------------------------------------------------------------- 3. the measured wheel


def default_data_path() -> Path:
    """The K10 smooth-wheel CSV shipped in the package."""
    return config_dir() / "data" / "k10_smooth_wheel.csv"


def load_wheel_data(path: str | Path | None = None) -> dict[str, np.ndarray]:
    """Read and check a single-wheel CSV (:func:`rover_slip_env.physics.fit.check_wheel_table`:
    columns of :data:`REQUIRED_COLUMNS`, optional ``slip_angle_deg`` (default 0),
    ``lateral_force_N``, ...) into float arrays.

    Raises ``FileNotFoundError`` naming the path if it does not exist and ``ValueError``
    naming the column and row of a missing column, a value that is not a finite number, a
    slip outside [-1, 1] or a load <= 0.
    """
    p = Path(default_data_path() if path is None else path)
    return check_wheel_table(p, source=str(p))


def _to_x(soil: Soil, names: list[str]) -> np.ndarray:
    spec = {s[0]: s for s in FIT_SPEC}
    x = []
    for name in names:
        _, log, lo, hi, _ = spec[name]
        v = min(max(getattr(soil, name), lo), hi)
        x.append(math.log10(v) if log else v)
    return np.array(x)


def _from_x(x: np.ndarray, names: list[str], base: Soil, label: str) -> Soil:
    spec = {s[0]: s for s in FIT_SPEC}
    kw = {name: float(10.0**v if spec[name][1] else v) for name, v in zip(names, x, strict=True)}
    return base.replace(name=label, source=f"fitted to {label}", assumed=(), notes="", **kw)


def _model_force(soil: Soil, data: dict[str, np.ndarray]) -> np.ndarray:
    r = single_wheel(soil, K10_RADIUS, K10_WIDTH, data["normal_load_N"], data["slip"], 0.0, G_EARTH)
    return np.asarray(r.drawbar_pull, dtype=float)


def _model_sinkage(soil: Soil, data: dict[str, np.ndarray]) -> np.ndarray:
    return np.asarray(sinkage(data["normal_load_N"], soil, K10_RADIUS, K10_WIDTH), dtype=float)


def fit_first_order(
    data: dict[str, np.ndarray],
    base: Soil,
    names: list[str] | None = None,
    mask: np.ndarray | None = None,
    label: str = "k10_fit",
):
    """Weighted least-squares fit of the soil parameters ``names`` (default: all of
    :data:`FIT_SPEC`) to the longitudinal force of ``data`` (rows ``mask``), from ``base``.

    Returns ``(soil, result)``, the fitted :class:`Soil` and scipy's ``OptimizeResult``."""
    names = [s[0] for s in FIT_SPEC] if names is None else list(names)
    spec = {s[0]: s for s in FIT_SPEC}
    m = np.ones(data["slip"].shape, bool) if mask is None else np.asarray(mask, bool)
    sub = {k: v[m] for k, v in data.items()}
    sigma = np.maximum(sub["longitudinal_force_std_N"], STD_FLOOR)
    lo = np.array([math.log10(spec[n][2]) if spec[n][1] else spec[n][2] for n in names])
    hi = np.array([math.log10(spec[n][3]) if spec[n][1] else spec[n][3] for n in names])

    def residuals(x: np.ndarray) -> np.ndarray:
        soil = _from_x(x, names, base, label)
        return (_model_force(soil, sub) - sub["longitudinal_force_N"]) / sigma

    x0 = np.clip(_to_x(base, names), lo, hi)
    res = optimize.least_squares(
        residuals, x0, bounds=(lo, hi), x_scale=np.array([spec[n][4] for n in names]), method="trf"
    )
    # trf keeps strictly inside the box: snap values within 1e-9 of the range onto the bound
    x = np.where(np.abs(res.x - lo) <= 1e-9 * (hi - lo), lo, res.x)
    x = np.where(np.abs(x - hi) <= 1e-9 * (hi - lo), hi, x)
    return _from_x(x, names, base, label), res


def _at_bounds(soil: Soil, names: list[str]) -> list[tuple[str, str, float]]:
    spec = {s[0]: s for s in FIT_SPEC}
    out = []
    for name in names:
        v, lo, hi = getattr(soil, name), spec[name][2], spec[name][3]
        if math.isclose(v, lo, rel_tol=1e-6, abs_tol=1e-9 * (hi - lo)):
            out.append((name, "lower", lo))
        elif math.isclose(v, hi, rel_tol=1e-6, abs_tol=1e-9 * (hi - lo)):
            out.append((name, "upper", hi))
    return out


def _levels(slip: np.ndarray, gap: float = 0.02) -> np.ndarray:
    """Integer label of the slip level of each row (rows closer than ``gap`` share a level)."""
    order = np.argsort(slip)
    lab = np.empty(slip.size, int)
    cur = 0
    for i, idx in enumerate(order):
        if i and slip[idx] - slip[order[i - 1]] > gap:
            cur += 1
        lab[idx] = cur
    return lab


def _error_stats(model: np.ndarray, data: dict[str, np.ndarray]) -> dict[str, Any]:
    e = model - data["longitudinal_force_N"]
    s = data["slip"]
    w = e / np.maximum(data["longitudinal_force_std_N"], STD_FLOOR)
    return {
        "rmse_driving_N": _rmse(e[s > 0]),
        "rmse_braking_N": _rmse(e[s < 0]),
        "rmse_all_N": _rmse(e),
        "weighted_rmse": _rmse(w),
    }


def k10_comparison(data_path: str | Path | None = None) -> dict[str, Any]:
    """Fit the K10 (or ``data_path``) slip sweep and collect everything section 3 reports."""
    path = Path(default_data_path() if data_path is None else data_path)
    raw = load_wheel_data(path)
    sweep = np.abs(raw["slip_angle_deg"]) < 1e-9
    if not sweep.any():
        raise ValueError(f"{str(path)!r}: no rows at slip angle 0 (the slip sweep that is fitted)")
    data = {k: v[sweep] for k, v in raw.items()}
    base = load_soil(DEFAULT_SOIL)
    names = [s[0] for s in FIT_SPEC]

    fitted, res = fit_first_order(data, base, names)
    drive_mask = data["slip"] >= -0.01
    drive_fit, drive_res = (None, None)
    if drive_mask.sum() > len(names):
        drive_fit, drive_res = fit_first_order(data, base, names, drive_mask, label="k10_driving_only_fit")

    # parameter correlations from the Jacobian at the solution (in the fitted variables)
    jac = np.asarray(res.jac, dtype=float)
    cov = np.linalg.pinv(jac.T @ jac)
    sd = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    corr = cov / np.outer(sd, sd)
    pairs = sorted(
        ((abs(corr[i, j]), names[i], names[j], corr[i, j]) for i in range(len(names)) for j in range(i)),
        reverse=True,
    )
    at_bounds = _at_bounds(fitted, names)

    models = {"default": base, "fitted": fitted}
    if drive_fit is not None:
        models["driving_only"] = drive_fit
    force = {k: _model_force(s_, data) for k, s_ in models.items()}
    sink = {k: _model_sinkage(s_, data) for k, s_ in models.items()}
    stats = {k: _error_stats(force[k], data) for k in models}

    # depth: differences from the rows at the smallest |slip| (the datum is unknown)
    s = data["slip"]
    ref_rows = np.abs(s) <= np.abs(s).min() + 0.01
    depth_diff = data["wheel_depth_mm"] - data["wheel_depth_mm"][ref_rows].mean()
    sink_diff = {k: 1e3 * (v - v[ref_rows].mean()) for k, v in sink.items()}

    lab = _levels(s)
    levels = []
    for L in range(lab.max() + 1):
        r = lab == L
        lv = {
            "slip": float(s[r].mean()),
            "rows": int(r.sum()),
            "load_N": float(data["normal_load_N"][r].mean()),
            "force_N": float(data["longitudinal_force_N"][r].mean()),
            "force_std_N": float(data["longitudinal_force_std_N"][r].mean()),
            "depth_diff_mm": float(depth_diff[r].mean()),
        }
        W = lv["load_N"]
        for k, so in models.items():
            lv[f"model_{k}_N"] = float(force[k][r].mean())
            lv[f"sinkage_diff_{k}_mm"] = float(sink_diff[k][r].mean())
            # the most braking force the model can give at this load: F_m + R_r
            z = sinkage(W, so, K10_RADIUS, K10_WIDTH)
            lv[f"braking_cap_{k}_N"] = float(
                max_shear(W, so, K10_RADIUS, K10_WIDTH) + compaction_resistance(z, so, K10_RADIUS, K10_WIDTH)
            )
        if "lateral_force_N" in data:
            lv["lateral_force_N"] = float(data["lateral_force_N"][r].mean())
        levels.append(lv)

    return {
        "path": str(path),
        "rows_total": int(raw["slip"].size),
        "data": data,
        "base": base,
        "fitted": fitted,
        "fit_result": res,
        "driving_only": drive_fit,
        "driving_only_result": drive_res,
        "driving_only_at_bounds": _at_bounds(drive_fit, names) if drive_fit is not None else [],
        "fitted_names": names,
        "at_bounds": at_bounds,
        "correlations": [(a, b, float(c)) for _, a, b, c in pairs],
        "force": force,
        "sinkage": sink,
        "stats": stats,
        "ref_rows": ref_rows,
        "depth_diff": depth_diff,
        "sinkage_diff": sink_diff,
        "levels": levels,
    }


def _fit_json(k10: dict[str, Any]) -> dict[str, Any]:
    fitted, res = k10["fitted"], k10["fit_result"]
    s = k10["data"]["slip"]
    spec = {sp[0]: sp for sp in FIT_SPEC}
    out = {
        "data": k10["path"],
        "wheel": {"radius_m": K10_RADIUS, "width_m": K10_WIDTH, "g": G_EARTH},
        "start_soil": DEFAULT_SOIL,
        "fitted_parameters": {name: getattr(fitted, name) for name in k10["fitted_names"]},
        "bounds": {name: [spec[name][2], spec[name][3]] for name in k10["fitted_names"]},
        "at_bounds": [name for name, _, _ in k10["at_bounds"]],
        "soil": fitted.params(),
        "units": {p: UNITS[p] for p in ("c", "phi_deg", "rho", "n", "k_c", "k_phi", "K")},
        "rmse_driving_N": k10["stats"]["fitted"]["rmse_driving_N"],
        "rmse_braking_N": k10["stats"]["fitted"]["rmse_braking_N"],
        "rmse_all_N": k10["stats"]["fitted"]["rmse_all_N"],
        "weighted_rmse": k10["stats"]["fitted"]["weighted_rmse"],
        "n_points": int(s.size),
        "n_driving": int((s > 0).sum()),
        "n_braking": int((s < 0).sum()),
        "default_soil": {"soil": k10["base"].params(), **k10["stats"]["default"]},
        "optimizer": {
            "success": bool(res.success),
            "status": int(res.status),
            "message": str(res.message),
            "nfev": int(res.nfev),
            "cost": float(res.cost),
        },
    }
    if k10["driving_only"] is not None:
        out["driving_only_fit"] = {
            "rows": "slip >= -0.01",
            "soil": k10["driving_only"].params(),
            "at_bounds": [name for name, _, _ in k10["driving_only_at_bounds"]],
            **k10["stats"]["driving_only"],
        }
    return out


# -------------------------------------------------- 4. both laws fitted by fit_soil (joint)

LAW_LABEL = {"bekker_janosi": "first-order (Bekker/Janosi, EDRES)", "wong_reece": "Wong-Reece stress law"}
#: the first-order law's force-only joint fit of issue 2 (section 3 recomputes it): the bar
ISSUE2_JOINT_RMSE = {"driving_N": 5.69, "braking_N": 11.07}
LATERAL_CHECK = {"load_N": 20.0, "slip_angle_deg": 30.0, "slip": 0.0}


def law_fits(data_path: str | Path | None = None, laws: tuple[str, ...] = LAWS) -> dict[str, FitResult]:
    """One joint fit per law (:func:`rover_slip_env.physics.fit_soil` with its defaults: every
    row, force + depth with a datum offset + the documented priors) on the K10 wheel."""
    path = Path(default_data_path() if data_path is None else data_path)
    table = load_wheel_data(path)
    return {law: fit_soil(table, law=law, name=f"k10_sand_{law}") for law in laws}


def lateral_plausibility(
    soil: Soil, law: str, radius: float = K10_RADIUS, width: float = K10_WIDTH, g: float = G_EARTH
) -> dict[str, float]:
    """Lateral force of the rig at 30 deg slip angle, zero slip, 20 N against the Mohr-Coulomb
    limit over the contact ``c A + tan(phi) int sigma dA`` plus the side-wall (or lateral
    bulldozing) term of the law."""
    W, beta, s = LATERAL_CHECK["load_N"], LATERAL_CHECK["slip_angle_deg"], LATERAL_CHECK["slip"]
    if law == "wong_reece":
        from ..physics import wong_reece_single_wheel

        r = wong_reece_single_wheel(soil, radius, width, W, s, beta, g)
        area, sig = float(r.contact_area), float(r.normal_stress_integral)
        side = abs(float(r.side_wall))
        fl = float(r.Fl)
    else:
        r = single_wheel(soil, radius, width, W, s, beta, g, law="bekker_janosi")
        lc = float(r.contact_length)
        area, sig = lc * width, W  # first order: the patch carries the load as pressure
        side = float(r.bulldozing_resistance)
        fl = float(r.lateral_force)
    limit = soil.c * area + soil.tan_phi * sig + side
    return {
        "lateral_force_N": fl,
        "limit_N": limit,
        "cA_N": soil.c * area,
        "tan_phi_sigma_N": soil.tan_phi * sig,
        "side_N": side,
        "ratio": abs(fl) / limit if limit > 0 else float("nan"),
        "load_N": W,
        "slip_angle_deg": beta,
    }


def fitted_soil_toml(fit: FitResult, data_path: str | Path, command: str) -> str:
    """A soil file (configs/soils format) for a fitted soil, with its source and command."""
    soil = fit.soil
    fixed_assumed = [p for p in ("k_c", "exit_ratio") if p not in fit.names]
    L = [
        f"# Soil table: {soil.name}",
        f"# Fitted by rover_slip_env.physics.fit_soil (law = {fit.law!r}) to {Path(data_path).name}.",
        f"# Reproduce: {command}",
        f'name = "{soil.name}"',
        'source = "fit_soil to the K10 smooth-wheel slip sweep (C. Pavlov, CMU 2022, MIT licence); '
        'rho 1330 kg/m^3 and the phi prior 29 deg: the K10 rig sand (Pavlov & Johnson)"',
        f'notes = "Joint fit (driving and braking rows, force and depth with a datum offset of '
        f"{fit.datum_offset_mm:.2f} mm, priors in fit.py). "
        f"RMSE: driving {fit.rmse['longitudinal_driving_N']:.2f} N, "
        f"braking {fit.rmse['longitudinal_braking_N']:.2f} N, "
        f"depth {fit.rmse['sinkage_mm']:.2f} mm. Effective "
        f'parameters for one 20 N wheel: see the standard errors in docs/stress-law.md."',
        f"assumed = {json.dumps(fixed_assumed)}",
        f'law = "{fit.law}"',
        "",
    ]
    for p, v in {
        **soil.params(),
        **{k: v for k, v in soil.law_params().items() if k not in ("law", "side_wall")},
    }.items():
        if p in fit.names:
            how = f"fitted, +- {fit.stderr[p]:.3g}"
        elif p in fixed_assumed:
            how = "fixed in the fit"
        elif p == "rho":
            how = "fixed: K10 rig sand"
        else:
            how = "fixed in the fit"
        L.append(f"{p} = {float(v)!r}  # {UNITS[p]}, {how}" + ("  # ASSUMED" if p in fixed_assumed else ""))
    L.append(f"side_wall = {'true' if soil.side_wall else 'false'}  # side-wall bulldozing on")
    return "\n".join(L) + "\n"


def _plot_law_fits(fits: dict[str, FitResult], table: dict[str, np.ndarray], out: Path) -> list[str]:
    plt = _pyplot()
    s = table["slip"]
    beta = table["slip_angle_deg"]
    sweep = np.abs(beta) < 1e-9
    names = []
    fig, axs = plt.subplots(1, 2, figsize=(13, 5), constrained_layout=True)
    axs[0].errorbar(
        s[sweep],
        table["longitudinal_force_N"][sweep],
        yerr=table["longitudinal_force_std_N"][sweep],
        fmt="ko",
        ms=4,
        capsize=3,
        label="data (mean +- std)",
    )
    axs[1].errorbar(
        s[sweep],
        table["wheel_depth_mm"][sweep],
        yerr=table.get("wheel_depth_std_mm", None)[sweep] if "wheel_depth_std_mm" in table else None,
        fmt="ko",
        ms=4,
        capsize=3,
        label="data",
    )
    order = np.argsort(s[sweep])
    for i, (law, f) in enumerate(fits.items()):
        st = dict(
            color=f"C{i}",
            lw=2,
            label=f"{LAW_LABEL[law]}: RMSE driving "
            f"{f.rmse['longitudinal_driving_N']:.2f} N / braking {f.rmse['longitudinal_braking_N']:.2f} N",
        )
        axs[0].plot(
            s[sweep][order], f.model["longitudinal_force_N"][sweep][order], marker="s", mfc="none", **st
        )
        axs[1].plot(
            s[sweep][order],
            1e3 * f.model["sinkage_m"][sweep][order] + f.datum_offset_mm,
            marker="s",
            mfc="none",
            color=f"C{i}",
            lw=2,
            label=f"{LAW_LABEL[law]} sinkage + datum {f.datum_offset_mm:.1f} mm "
            f"(RMSE {f.rmse['sinkage_mm']:.2f} mm)",
        )
    axs[0].set_xlabel("longitudinal slip s [-]")
    axs[0].set_ylabel("longitudinal force (drawbar pull) [N]")
    axs[0].set_title("joint fits (fit_soil), force at the measured load, slip angle 0")
    axs[1].set_xlabel("longitudinal slip s [-]")
    axs[1].set_ylabel("wheel depth [mm] (datum of the rig)")
    axs[1].set_title("depth: model sinkage + fitted datum offset")
    for a in axs:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper left")
    names.append("laws_force_depth.png")
    fig.savefig(out / names[-1], dpi=110)
    plt.close(fig)
    if (~sweep).any():
        fig, ax = plt.subplots(figsize=(7.5, 5), constrained_layout=True)
        b = beta[~sweep]
        ax.plot(
            b, table["lateral_force_N"][~sweep], "ko", label="data"
        ) if "lateral_force_N" in table else None
        for i, (law, f) in enumerate(fits.items()):
            ax.plot(
                b, f.model["lateral_force_N"][~sweep], "s", mfc="none", color=f"C{i}", label=LAW_LABEL[law]
            )
        ax.set_xlabel("slip angle [deg]")
        ax.set_ylabel("lateral force [N]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        names.append("laws_lateral_vs_slip_angle.png")
        fig.savefig(out / names[-1], dpi=110)
        plt.close(fig)
    return names


def _laws_markdown(
    fits: dict[str, FitResult], lat: dict[str, dict[str, float]], figs: list[str], tomls: dict[str, str]
) -> list[str]:
    L: list[str] = []
    a = L.append
    a("## 4. Both wheel-soil laws, one joint fit each (`rover_slip_env.physics.fit_soil`)")
    a("")
    a(
        "Each law fitted once to every row (driving and braking together): longitudinal force "
        "weighted by the data std, depth with a fitted datum offset (1 mm weight), priors phi 29 +- 3 deg, "
        "c 0 +- 500 Pa, n 1.0 +- 0.3, a0 0.4 +- 0.15, log10 k_phi 6.18 +- 0.5; "
        "rho 1330 kg/m^3 and k_c = 0 fixed "
        "(see `rover_slip_env/physics/fit.py`). "
        "The first-order fit here includes the depth and the priors, so "
        "it differs from section 3's force-only fit (driving 5.69 N / braking 11.07 N in issue 2)."
    )
    a("")
    a(
        "| law | RMSE driving [N] | RMSE braking [N] | RMSE all [N] | NRMSE force | RMSE lateral [N] | "
        "NRMSE lateral | RMSE depth [mm] | NRMSE depth | datum offset [mm] | on a bound |"
    )
    a("|---|---|---|---|---|---|---|---|---|---|---|")
    for law, f in fits.items():
        r = f.rmse
        a(
            f"| {LAW_LABEL[law]} | {r['longitudinal_driving_N']:.2f} | {r['longitudinal_braking_N']:.2f} | "
            f"{r['longitudinal_all_N']:.2f} | {r['nrmse_longitudinal']:.3f} | {_fmt(r.get('lateral_N'))} | "
            f"{_fmt(r.get('nrmse_lateral'), '.3f')} | {r['sinkage_mm']:.2f} | {r['nrmse_sinkage']:.3f} | "
            f"{f.datum_offset_mm:.2f} | {', '.join(f.at_bounds) or 'none'} |"
        )
    a("")
    a(
        "NRMSE: RMSE divided by the range of the data column. "
        "The lateral force is not fitted at slip angle 0 "
        "(the laws give 0 there; the data's ~1 N is the rig's offset)."
    )
    a("")
    if "wong_reece" in fits:
        f = fits["wong_reece"]
        ok = (
            f.rmse["longitudinal_driving_N"] < ISSUE2_JOINT_RMSE["driving_N"]
            and f.rmse["longitudinal_braking_N"] < ISSUE2_JOINT_RMSE["braking_N"]
        )
        a(
            "Against the first-order joint fit of issue 2 "
            f"(driving {ISSUE2_JOINT_RMSE['driving_N']} N, braking "
            f"{ISSUE2_JOINT_RMSE['braking_N']} N): the stress law's joint fit "
            + ("beats it on both sides at once." if ok else "does NOT beat it on both sides.")
        )
        a("")
    for law, f in fits.items():
        a(f"### {LAW_LABEL[law]}: fitted parameters")
        a("")
        a("| parameter | value | std error | unit |")
        a("|---|---|---|---|")
        for p in f.names:
            a(f"| {p} | {f.values[p]:.4g} | {f.stderr[p]:.2g} | {UNITS.get(p, '')} |")
        a("")
        pairs = sorted(
            (
                (abs(f.correlation[i, j]), f.names[i], f.names[j], f.correlation[i, j])
                for i in range(len(f.names))
                for j in range(i)
            ),
            reverse=True,
        )[:4]
        a(
            "Largest correlations: " + "; ".join(f"{x}-{y} {c:+.3f}" for _, x, y, c in pairs) + ". "
            f'Optimizer: {f.optimizer["nfev"]} evaluations, "{f.optimizer["message"]}". '
            f"Soil file: `{tomls[law]}`."
        )
        a("")
        lt = lat[law]
        a(
            f"Lateral plausibility ({lt['load_N']:g} N, slip angle {lt['slip_angle_deg']:g} deg, s = 0): "
            f"|F_l| = {abs(lt['lateral_force_N']):.2f} N <= c A + tan(phi) int sigma dA + side = "
            f"{lt['cA_N']:.2f} + {lt['tan_phi_sigma_N']:.2f} + {lt['side_N']:.2f} = {lt['limit_N']:.2f} N "
            f"({'holds' if lt['ratio'] <= 1 + 1e-9 else 'VIOLATED'}, ratio {lt['ratio']:.3f})."
        )
        a("")
    for name in figs:
        a(f"![both laws fitted]({name})")
        a("")
    return L


# --------------------------------------------------------------------------------- plotting


def _style_cycle(i: int) -> dict[str, Any]:
    import matplotlib

    colors = matplotlib.colormaps["tab20"].colors
    return {
        "color": colors[(2 * i) % 20 if i < 10 else (2 * (i - 10) + 1) % 20],
        "ls": ["-", "--", "-."][i % 3],
    }


def _plot_soils(sw: dict[str, Any], out: Path) -> str:
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5), constrained_layout=True)
    for i, (name, c) in enumerate(sw["curves"].items()):
        st = _style_cycle(i)
        lw = 2.6 if name == DEFAULT_SOIL else 1.4
        a1.plot(sw["slips"], c["dp_w"], lw=lw, label=name, **st)
        a2.plot(sw["slips"], 1e3 * c["sinkage"], lw=lw, label=name, **st)
    a1.plot(TABLE_SLIPS, DESIGN_CHECK_DP_W, "ko", mfc="none", ms=8, label="check values (dry_sand)")
    a1.axhline(0, color="0.5", lw=0.8)
    a1.axvline(0, color="0.5", lw=0.8)
    a1.set_xlabel("longitudinal slip s [-]")
    a1.set_ylabel("drawbar pull / load  DP/W [-]")
    a1.set_title(f"DP/W, R = b = {REF_RADIUS} m, W = {REF_LOAD:.0f} N, g = {G_EARTH} m/s²")
    a1.grid(alpha=0.3)
    a2.set_yscale("log")
    a2.set_xlabel("longitudinal slip s [-]")
    a2.set_ylabel("sinkage z [mm] (log scale)")
    a2.set_title("sinkage: independent of slip in the first-order model")
    a2.grid(alpha=0.3, which="both")
    a2.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    h, lab = a1.get_legend_handles_labels()
    a1.legend([h[-1]], [lab[-1]], loc="lower right", fontsize=8)
    name = "soils_dp_sinkage.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def _plot_lateral(sw: dict[str, Any], out: Path) -> str:
    plt = _pyplot()
    lat = sw["lateral"]
    b = lat["slip_angle_deg"]
    fig, ax = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
    ax.plot(b[1:], lat["lateral_force"][1:], "C0-", lw=2, label="lateral force F_l (soil reaction)")
    ax.plot(b[1:], lat["drawbar_pull"][1:], "C1--", lw=2, label="drawbar pull DP")
    ax.plot([0], [lat["lateral_force"][0]], "C0o", mfc="none", label="F_l at 0 deg (no bulldozing)")
    ax.plot([0], [lat["drawbar_pull"][0]], "C1s", mfc="none")
    ax.axhline(-lat["bulldozing"], color="0.4", lw=0.8, ls=":", label=f"-R_b = {-lat['bulldozing']:.2f} N")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_xlabel("slip angle beta [deg] (hub moves to the left)")
    ax.set_ylabel("force [N]")
    ax.set_title(f"{DEFAULT_SOIL}, s = {LATERAL_SLIP}, R = b = {REF_RADIUS} m, W = {REF_LOAD:.0f} N")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    name = "lateral_force.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def _plot_closed_forms(cf: dict[str, Any], out: Path) -> str:
    plt = _pyplot()
    floor = 1e-17
    fig, axs = plt.subplots(2, 2, figsize=(12, 8.5), constrained_layout=True)
    z_mm = 1e3 * cf["z"]
    show = list(range(len(cf["soils"])))
    if len(show) > 5:  # a readable subset of curves; every soil is in the error panels
        by_n = np.argsort(cf["n"])
        show = sorted({int(by_n[k]) for k in np.linspace(0, len(by_n) - 1, 5).round().astype(int)})
    ax = axs[0, 0]
    for c_i, i in enumerate(show):
        lab = f"{cf['soils'][i]} (n = {cf['n'][i]:g})"
        ax.loglog(z_mm, cf["normal_force"]["closed"][i], "-", color=f"C{c_i}", label=lab)
        ax.loglog(z_mm, cf["normal_force"]["quad"][i], "o", color=f"C{c_i}", mfc="none", ms=5)
    ax.axvline(1e3 * REF_WIDTH**2 / (2 * REF_RADIUS), color="0.5", ls=":", lw=1)
    ax.set_xlabel("sinkage z [mm]")
    ax.set_ylabel("normal force Fn [N]")
    ax.set_title("Fn(z): closed form (lines) vs quad (circles); dotted: l_c = b")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)

    ax = axs[0, 1]
    for i in range(len(cf["soils"])):
        ax.semilogy(
            z_mm, np.maximum(cf["normal_force"]["rel_err"][i], floor), "o", color="C0", ms=3, alpha=0.6
        )
        ax.semilogy(z_mm, np.maximum(cf["compaction"]["rel_err"][i], floor), "s", color="C1", ms=3, alpha=0.6)
    ax.plot([], [], "o", color="C0", label="Fn(z)")
    ax.plot([], [], "s", color="C1", label="R_r(z), k at final z")
    ax.set_xscale("log")
    ax.set_xlabel("sinkage z [mm]")
    ax.set_ylabel("|closed - quad| / |quad|")
    ax.set_title(f"relative error, all {len(cf['soils'])} soils (exact 0 drawn at {floor:g})")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)

    ax = axs[1, 0]
    m = cf["loads"].index(REF_LOAD) if REF_LOAD in cf["loads"] else 0
    for c_i, i in enumerate(show):
        ax.plot(cf["slips"], cf["shear"]["closed"][i, m], "-", color=f"C{c_i}", label=cf["soils"][i])
        ax.plot(cf["slips"], cf["shear"]["quad"][i, m], "o", color=f"C{c_i}", mfc="none", ms=4)
    ax.set_xlabel("longitudinal slip s [-]")
    ax.set_ylabel("shear force F(s, 0) [N]")
    ax.set_title(f"Janosi-Hanamoto over the patch, Fn = {cf['loads'][m]:g} N: closed (lines) vs quad")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)

    ax = axs[1, 1]
    for m, W in enumerate(cf["loads"]):
        for i in range(len(cf["soils"])):
            ax.semilogy(
                cf["slips"],
                np.maximum(cf["shear"]["rel_err"][i, m], floor),
                "o",
                color=f"C{m}",
                ms=3,
                alpha=0.6,
            )
        ax.plot([], [], "o", color=f"C{m}", label=f"Fn = {W:g} N")
    ax.set_xlabel("longitudinal slip s [-]")
    ax.set_ylabel("|closed - quad| / |quad|")
    ax.set_title("shear force relative error, all soils")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    name = "closed_forms.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


_MODEL_STYLE = {
    "default": dict(color="C1", ls="--", label="model, dry_sand (unfitted)"),
    "fitted": dict(color="C0", ls="-", label="model, fitted soil"),
    "driving_only": dict(color="C2", ls=":", label="model, fitted to driving rows only"),
}


def _plot_k10(k10: dict[str, Any], out: Path) -> tuple[str, str]:
    plt = _pyplot()
    d = k10["data"]
    s = d["slip"]
    lv = k10["levels"]
    # smooth model curves at the measured load, interpolated between the slip levels
    sl = np.array([v["slip"] for v in lv])
    ld = np.array([v["load_N"] for v in lv])
    grid = np.linspace(max(-1.0, s.min()), min(1.0, s.max()), 200)
    load_grid = np.interp(grid, sl, ld) if sl.size > 1 else np.full_like(grid, ld[0])
    models = {"default": k10["base"], "fitted": k10["fitted"]}
    if k10["driving_only"] is not None:
        models["driving_only"] = k10["driving_only"]

    fig, (a1, a2) = plt.subplots(
        2, 1, figsize=(9, 8), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]}, constrained_layout=True
    )
    a1.errorbar(
        s,
        d["longitudinal_force_N"],
        yerr=d["longitudinal_force_std_N"],
        fmt="ko",
        ms=4,
        capsize=3,
        label="K10 data (mean +- std)",
    )
    for k, soil in models.items():
        r = single_wheel(soil, K10_RADIUS, K10_WIDTH, load_grid, grid, 0.0, G_EARTH)
        a1.plot(grid, r.drawbar_pull, lw=2, **_MODEL_STYLE[k])
        a2.plot(
            s,
            k10["force"][k] - d["longitudinal_force_N"],
            "o",
            ms=4,
            color=_MODEL_STYLE[k]["color"],
            label=_MODEL_STYLE[k]["label"].replace("model, ", ""),
        )
    a1.axhline(0, color="0.5", lw=0.8)
    a1.axvline(0, color="0.5", lw=0.8)
    a1.set_ylabel("longitudinal force (drawbar pull) [N]")
    a1.set_title(
        f"K10 smooth wheel, R = {K10_RADIUS} m, b = {K10_WIDTH} m, slip angle 0 "
        "(model at the measured normal load)"
    )
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8, loc="upper left")
    a2.errorbar(s, np.zeros_like(s), yerr=d["longitudinal_force_std_N"], fmt="none", ecolor="0.6", capsize=2)
    a2.axhline(0, color="0.5", lw=0.8)
    a2.set_xlabel("longitudinal slip s [-]")
    a2.set_ylabel("model - data [N]")
    a2.set_title("residuals (grey bars: data std)")
    a2.legend(fontsize=7, loc="upper right")
    a2.grid(alpha=0.3)
    f_name = "k10_longitudinal_force.png"
    fig.savefig(out / f_name, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8.5, 5), constrained_layout=True)
    yerr = d.get("wheel_depth_std_mm")
    ax.errorbar(
        s, k10["depth_diff"], yerr=yerr, fmt="ko", ms=4, capsize=3, label="K10 wheel depth - depth at s ~ 0"
    )
    for k in models:
        st = dict(_MODEL_STYLE[k])
        st["label"] = st["label"].replace("model", "model sinkage")
        ax.plot(s, k10["sinkage_diff"][k], marker="s", ms=4, lw=0, mfc="none", color=st.pop("color"), **st)
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_xlabel("longitudinal slip s [-]")
    ax.set_ylabel("depth difference [mm] (deeper is positive)")
    ax.set_title("wheel depth vs model sinkage, as differences (unknown datum); no slip-sinkage in the model")
    ax.title.set_fontsize(10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper center")
    d_name = "k10_depth.png"
    fig.savefig(out / d_name, dpi=110)
    plt.close(fig)
    return f_name, d_name


# ---------------------------------------------------------------------------------- report


def _what_is_wrong(k10: dict[str, Any]) -> list[str]:
    """Bullet points of the model's failures, written from the numbers obtained."""
    lv = k10["levels"]
    st = k10["stats"]
    fitted = k10["fitted"]
    drv = [v for v in lv if v["slip"] > 0.01]
    brk = [v for v in lv if v["slip"] < -0.01]
    zero = [v for v in lv if abs(v["slip"]) <= 0.01]
    out = []
    if len(drv) >= 2:
        fd = [v["force_N"] for v in drv]
        fm = [v["model_fitted_N"] for v in drv]
        fb = [v["model_default_N"] for v in drv]
        slope_d = np.polyfit([v["slip"] for v in drv], fd, 1)[0]
        slope_m = np.polyfit([v["slip"] for v in drv], fm, 1)[0]
        dpw = [v["force_N"] / v["load_N"] for v in drv]
        flat = abs(slope_d) < 0.5 * abs(slope_m)
        digs = drv[-1]["depth_diff_mm"] - drv[0]["depth_diff_mm"]
        why = (
            f" The measured depth grows by {digs:.1f} mm over the same slips: the extra shear at high slip "
            "is spent digging the wheel in, which the model does not represent."
            if digs > 1.0
            else ""
        )
        out.append(
            f"**Driving side.** Over s = {drv[0]['slip']:.2f}..{drv[-1]['slip']:.2f} the measured force "
            f"is {min(fd):.2f}..{max(fd):.2f} N (DP/W {min(dpw):.3f}..{max(dpw):.3f}, "
            f"a fitted slope of {slope_d:.1f} N per unit slip); the fitted model goes "
            f"{fm[0]:.2f} -> {fm[-1]:.2f} N "
            f"({slope_m:.1f} N per unit slip) and the unfitted dry_sand {fb[0]:.2f} -> {fb[-1]:.2f} N. "
            + (
                "The data are nearly flat where the model keeps gaining thrust as the Janosi-Hanamoto shear "
                "develops, so the model over-predicts the drawbar pull at high slip." + why
                if flat
                else "The model's growth of thrust with slip is of the same order as the data's."
            )
        )
    if brk:
        b0 = brk[0]
        ratio = abs(b0["force_N"]) / b0["load_N"]
        cap = b0["braking_cap_fitted_N"]
        beyond = abs(b0["force_N"]) > cap
        out.append(
            f"**Braking strength.** At s = {b0['slip']:.2f} the measured force is {b0['force_N']:.1f} N, "
            f"{ratio:.2f} times the normal load ({b0['load_N']:.1f} N); a cohesionless Mohr-Coulomb "
            f"patch would need phi = {math.degrees(math.atan(ratio)):.0f} deg to carry that by friction. "
            f"The fitted model gives {b0['model_fitted_N']:.1f} N and dry_sand "
            f"{b0['model_default_N']:.1f} N. The model's braking force cannot exceed F_m + R_r "
            f"({cap:.1f} N for the fitted soil at this load"
            + (", less than measured" if beyond else "")
            + "), and it has no longitudinal bulldozing of the soil heaped in front of a skidding, "
            "sunken wheel."
        )
    pairs = []
    for nb in brk:
        best = min(drv, key=lambda v: abs(v["slip"] + nb["slip"]), default=None)
        if best is not None and abs(best["slip"] + nb["slip"]) <= 0.15:
            pairs.append((nb, best))
    if pairs:
        txt = "; ".join(
            f"s = {p['slip']:.2f} / {n['slip']:.2f}: data {p['force_N'] + n['force_N']:.1f} N, "
            f"fitted model {p['model_fitted_N'] + n['model_fitted_N']:.1f} N"
            for n, p in pairs
        )
        ds = [p["force_N"] + n["force_N"] for n, p in pairs]
        ms = [p["model_fitted_N"] + n["model_fitted_N"] for n, p in pairs]
        verdict = (
            f"The measured sum spans {min(ds):.1f}..{max(ds):.1f} N, the model's only "
            f"{min(ms):.1f}..{max(ms):.1f} N: the data's braking/driving asymmetry grows with |s|, "
            "the model's does not."
            if (max(ds) - min(ds)) > 2.0 * (max(ms) - min(ms)) + 1.0
            else f"The measured sum spans {min(ds):.1f}..{max(ds):.1f} N, the model's "
            f"{min(ms):.1f}..{max(ms):.1f} N."
        )
        out.append(
            "**Driving/braking asymmetry.** In the model DP(s) + DP(-s) = -2 R_r (plus the small effect of "
            "the different loads and slips of the paired levels), about constant in |s| because the sinkage "
            f"does not depend on slip. Summing paired levels: {txt}. {verdict}"
        )
    dd = k10["depth_diff"]
    sd = k10["sinkage_diff"]["fitted"]
    s = k10["data"]["slip"]
    i_max = int(np.argmax(dd))
    out.append(
        f"**No slip-sinkage.** The measured depth changes by {dd.min():.1f}..{dd.max():.1f} mm relative to "
        f"s ~ 0 (deepest at s = {s[i_max]:.2f}); the model's sinkage depends only on the load, so its "
        f"differences (from the measured load changes) stay within {sd.min():.1f}..{sd.max():.1f} mm. "
        "The first-order model has no slip-sinkage term at all; more sinkage at high |s| means more "
        "compaction and bulldozing resistance, the likeliest reason for the two effects above."
    )
    if zero:
        z0 = zero[0]
        out.append(
            f"**Free rolling.** At s ~ {z0['slip']:.3f} the data give {z0['force_N']:.2f} N; the model gives "
            f"about -R_r: {z0['model_fitted_N']:.2f} N fitted, {z0['model_default_N']:.2f} N for dry_sand."
        )
    if "lateral_force_N" in k10["data"]:
        lf = k10["data"]["lateral_force_N"]
        out.append(
            f"**Lateral force at 0 deg slip angle.** Measured {lf.min():.2f}..{lf.max():.2f} N "
            f"(mean {lf.mean():.2f} N); the model gives exactly 0 at slip angle 0."
        )
    bounds = ", ".join(f"{n} on its {side} bound ({v:g})" for n, side, v in k10["at_bounds"]) or "none"
    corr = "; ".join(f"{a}-{b} {c:+.3f}" for a, b, c in k10["correlations"][:3])
    out.append(
        f"**The fitted soil is an effective parameter set, not a soil characterisation.** Parameters on a "
        f"bound: {bounds}. Largest estimated correlations between the fitted variables: {corr}. "
        "With one load and one wheel the parameters are barely separable "
        f"(fitted: {_soil_param_str(fitted)})."
    )
    sf, sb = st["fitted"], st["default"]
    drv_change = "improves" if (sf["rmse_driving_N"] or 0) < (sb["rmse_driving_N"] or 0) else "worsens"
    line = (
        f"**The fit is a compromise.** It lowers the std-weighted RMSE from {sb['weighted_rmse']:.2f} "
        f"(dry_sand) to {sf['weighted_rmse']:.2f} and the overall RMSE from {sb['rmse_all_N']:.2f} to "
        f"{sf['rmse_all_N']:.2f} N, but it {drv_change} the driving RMSE ({_fmt(sb['rmse_driving_N'])} -> "
        f"{_fmt(sf['rmse_driving_N'])} N) while braking goes {_fmt(sb['rmse_braking_N'])} -> "
        f"{_fmt(sf['rmse_braking_N'])} N."
    )
    if "driving_only" in st:
        sd_ = st["driving_only"]
        line += (
            f" A soil fitted to the driving rows alone (s >= -0.01) reproduces them to "
            f"{_fmt(sd_['rmse_driving_N'])} N RMSE but then misses braking by {_fmt(sd_['rmse_braking_N'])} N"
            + (
                ": no single soil of this model fits both sides."
                if (sd_["rmse_braking_N"] or 0) > 2 * (sf["rmse_braking_N"] or 0)
                else "."
            )
        )
    out.append(line)
    return out


def _markdown(sw, cf, k10, figs, quick, runtime) -> str:
    L: list[str] = []
    a = L.append
    a("# rover-slip-env: wheel-soil validation report")
    a("")
    a(
        f"Generated by `rover-slip validate` (rover-slip-env {__version__})"
        + (" with --quick (coarse sweeps)" if quick else "")
        + "; "
        f"model: the first-order EDRES wheel-soil model of docs/physics.md. "
        f"Numbers behind every table: `validation.json`, `k10_fit.json`. Runtime {runtime:.1f} s."
    )
    a("")
    # ---------------------------------------------------------------- section 1
    a("## 1. Drawbar pull and sinkage of the shipped soils")
    a("")
    a(
        f"Single-wheel rig (`single_wheel`), reference wheel R = b = {REF_RADIUS} m, "
        f"load W = {REF_LOAD:.0f} N, "
        f"g = {G_EARTH} m/s^2, slip angle 0. In this model the sinkage depends on the load only, so the "
        "sinkage curves are flat in slip. Every soil, planetary ones included, is run at g = 9.81 so the "
        "rows compare; g enters only the lateral bulldozing, which is zero at slip angle 0."
    )
    a("")
    a(f"![DP/W and sinkage against slip for every shipped soil]({figs['soils']})")
    a("")
    hdr = " | ".join(f"s = {s:g}" for s in TABLE_SLIPS)
    a(f"| soil | n | z [mm] | theta_c [deg] | R_r/W | {hdr} |")
    a("|---|---|---|---|---|" + "---|" * len(TABLE_SLIPS))
    flagged = []
    for row in sw["table"]:
        mark = ""
        if row["sinkage_mm"] >= 1e3 * REF_RADIUS:
            mark = " ‡"
        elif row["contact_angle_deg"] > 30:
            mark = " †"
        if mark:
            flagged.append(row["soil"])
        dp = " | ".join(f"{v:.3f}" for v in row["dp_w"])
        zs = f"{row['sinkage_mm']:.3g}" if row["sinkage_mm"] < 0.01 else f"{row['sinkage_mm']:.2f}"
        a(
            f"| {row['soil']}{mark} | {row['n']:g} | {zs} | {row['contact_angle_deg']:.1f} | "
            f"{row['R_r_over_W']:.3f} | {dp} |"
        )
        if row["soil"] == DEFAULT_SOIL:
            chk = " | ".join(f"{v:.3f}" for v in DESIGN_CHECK_DP_W)
            a(f"| *{DEFAULT_SOIL}: published check values* | | 23.93 | | 0.265 | {chk} |")
    a("")
    if sw["check_max_abs_diff"] is not None:
        ok = sw["check_max_abs_diff"] <= 5e-4
        a(
            f"Largest |computed - check| for {DEFAULT_SOIL}: {sw['check_max_abs_diff']:.1e} "
            + ("(agrees to the 3 printed decimals of the check values)." if ok
               else "(DISAGREES with the check values).")
        )
        a("")
    a(
        "theta_c = l_c / R is the first-order contact angle. † theta_c > 30 deg: beyond the small-angle "
        "range the model is derived for; ‡ the sinkage reaches the wheel radius (the wheel is buried to its "
        "hub): the number is outside the model's validity. "
        + (f"Flagged here: {', '.join(flagged)}. " if flagged else "")
        + "Soils with tiny sinkage (heavy clay) have a contact patch so short that the shear barely "
        "develops (u = s l_c / K << 1), so their DP/W stays near 0 whatever their cohesion."
    )
    a("")
    lat = sw["lateral"]
    a(f"### Lateral force against slip angle ({DEFAULT_SOIL}, s = {LATERAL_SLIP})")
    a("")
    a(f"![lateral force against slip angle]({figs['lateral']})")
    a("")
    a("| slip angle [deg] | " + " | ".join(f"{b:g}" for b in (0, 5, 10, 20, 30)) + " |")
    a("|---|---|---|---|---|---|")
    picks = [int(np.argmin(np.abs(lat["slip_angle_deg"] - b))) for b in (0, 5, 10, 20, 30)]
    a("| F_l [N] | " + " | ".join(f"{lat['lateral_force'][i]:.2f}" for i in picks) + " |")
    a("| DP [N] | " + " | ".join(f"{lat['drawbar_pull'][i]:.2f}" for i in picks) + " |")
    a("")
    a(
        f"The lateral force opposes the hub's sideways motion. At exactly 0 deg there is no lateral "
        f"motion and no bulldozing; any slip angle > 0 adds the full lateral bulldozing R_b = "
        f"{lat['bulldozing']:.2f} N (a Coulomb-like step, the rig's counterpart of the dead band "
        "max(|F_l| - R_b, 0) of the rover's inverse model). The drawbar pull falls with slip angle as "
        "the shear turns sideways."
    )
    a("")
    # ---------------------------------------------------------------- section 2
    mx = cf["max_rel_err"]
    a("## 2. Closed forms against numerical integration")
    a("")
    a(
        f"`scipy.integrate.quad` (epsrel 1e-13) on R = b = {REF_RADIUS} m for {len(cf['soils'])} soils "
        f"(n = {', '.join(f'{n:g}' for n in sorted(set(cf['n'])))}), {cf['z'].size} sinkages "
        f"{1e3 * cf['z'][0]:g}..{1e3 * cf['z'][-1]:g} mm (both sides of l_c = b at z = "
        f"{1e3 * REF_WIDTH**2 / (2 * REF_RADIUS):g} mm), {cf['slips'].size} slips in [-1, 1] at Fn = "
        f"{', '.join(f'{w:g}' for w in cf['loads'])} N."
    )
    a("")
    a("| closed form | integral compared | max relative error |")
    a("|---|---|---|")
    a(
        "| `normal_force(z)` = b k sqrt(R) z^(n+1/2) sqrt(pi) G(n+1) / (sqrt(2) G(n+3/2)) | "
        f"b k(z) int_0^sqrt(2Rz) (z - x^2/2R)^n dx | {_sci(mx['normal_force'])} |"
    )
    a(
        "| `compaction_resistance(z)` = b k z^(n+1)/(n+1) | b k(z) int_0^z z'^n dz' (k at the final z) | "
        f"{_sci(mx['compaction_resistance'])} |"
    )
    a(
        "| `shear_force(s, 0)` = F_m [1 - K/(s l_c) (1 - e^(-s l_c/K))] | "
        f"(F_m/l_c) int_0^l_c (1 - e^(-s x/K)) dx | {_sci(mx['shear_force'])} |"
    )
    a("")
    a(f"![closed forms against quad]({figs['closed']})")
    a("")
    a("| soil | n | Fn | R_r (k at final z) | shear | R_r with k(z') varying: (closed - it)/it |")
    a("|---|---|---|---|---|---|")
    for name, n in zip(cf["soils"], cf["n"], strict=True):
        e = cf["max_rel_err_by_soil"][name]
        a(
            f"| {name} | {n:g} | {_sci(e['normal_force'])} | {_sci(e['compaction_resistance'])} | "
            f"{_sci(e['shear_force'])} | {e['compaction_k_varying_rel_diff_min']:+.1%} .. "
            f"{e['compaction_k_varying_rel_diff_max']:+.1%} |"
        )
    a("")
    rd = cf["compaction_k_varying"]["rel_diff"]
    a(
        "What is compared for R_r: the closed form takes k = k_c / l_w + k_phi at the final sinkage z, "
        "so it equals b k(z) int_0^z z'^n dz' exactly, and that is what the error column checks (it tests "
        "the implementation, including the k_c / l_w rewrite near z = 0). It is not the work of pressing "
        "the wheel down while l_w = min(b, sqrt(2 R z')) grows with z': that integral, b int_0^z k(z') "
        f"z'^n dz', is larger wherever k_c matters (the last column; from {rd.min():+.1%} to "
        f"{rd.max():+.1%}, 0 for soils with k_c = 0). This is a modelling choice of the paper, kept here, "
        "not a numerical error."
    )
    a("")
    # ---------------------------------------------------------------- section 3
    d = k10["data"]
    s = d["slip"]
    st = k10["stats"]
    fitted, base = k10["fitted"], k10["base"]
    a("## 3. Model against the measured K10 smooth wheel")
    a("")
    a(
        f"Data: `{k10['path']}` ({s.size} rows at slip angle 0"
        + (f" of {k10['rows_total']}" if k10["rows_total"] != s.size else "")
        + f"; slip {s.min():.2f}..{s.max():.2f}; normal load {d['normal_load_N'].min():.1f}.."
        f"{d['normal_load_N'].max():.1f} N). Smooth rigid wheel R = {K10_RADIUS} m, b = {K10_WIDTH} m in "
        "dry sand (C. Pavlov, CMU 2022, MIT licence). The model is the rig `single_wheel` at each row's "
        "measured normal load and slip, g = 9.81."
    )
    a("")
    a(
        "Fit: `scipy.optimize.least_squares` (trf, bounds) of "
        + ", ".join(
            f"{n} ({'log10, ' if lg else ''}{lo:g}..{hi:g} {UNITS[n]})" for n, lg, lo, hi, _ in FIT_SPEC
        )
        + f" to the longitudinal force, residuals divided by the data std (floored at {STD_FLOOR} N), "
        f"starting from {DEFAULT_SOIL}; k_c = {base.k_c:g} and rho = {base.rho:g} fixed. "
        f'Optimizer: {k10["fit_result"].nfev} evaluations, "{k10["fit_result"].message}"'
    )
    a("")
    a("| soil | c [Pa] | phi [deg] | n | k_c | k_phi | K [mm] |")
    a("|---|---|---|---|---|---|---|")
    rows = [(f"{DEFAULT_SOIL} (start)", base), ("**fitted**", fitted)]
    if k10["driving_only"] is not None:
        rows.append(("fitted to driving rows only", k10["driving_only"]))
    for lab, so in rows:
        a(
            f"| {lab} | {so.c:.4g} | {so.phi_deg:.4g} | {so.n:.4g} | {so.k_c:.4g} | {so.k_phi:.4g} | "
            f"{so.K * 1e3:.4g} |"
        )
    a("")
    a(
        "On a bound after the fit: "
        + (", ".join(f"{n} ({side}, {v:g})" for n, side, v in k10["at_bounds"]) or "none")
        + (
            "; driving-only fit: "
            + (", ".join(f"{n} ({side}, {v:g})" for n, side, v in k10["driving_only_at_bounds"]) or "none")
            if k10["driving_only"] is not None
            else ""
        )
        + ". (k_phi's unit N/m^(n+2) changes with n, so its values are not comparable across rows.)"
    )
    a("")
    nd, nb = int((s > 0).sum()), int((s < 0).sum())
    a(
        f"| longitudinal force RMSE [N] | driving (s > 0, {nd} rows) | braking (s < 0, {nb} rows) "
        "| all | std-weighted |"
    )
    a("|---|---|---|---|---|")
    labels = {
        "default": f"{DEFAULT_SOIL} (unfitted)",
        "fitted": "**fitted**",
        "driving_only": "fitted to driving only",
    }
    for k, v in st.items():
        a(
            f"| {labels[k]} | {_fmt(v['rmse_driving_N'])} | {_fmt(v['rmse_braking_N'])} | "
            f"{_fmt(v['rmse_all_N'])} | {_fmt(v['weighted_rmse'])} |"
        )
    a("")
    nz = int(((s < 0) & (s > -0.01)).sum())
    if nz:
        a(f"(The braking rows include the {nz} free-rolling rows at s ~ -0.001.)")
        a("")
    a(f"![longitudinal force against slip, model and data]({figs['k10_force']})")
    a("")
    has_do = k10["driving_only"] is not None
    a(
        "| slip | rows | load [N] | data F [N] | std [N] | model dry_sand | model fitted |"
        + (" fitted driving-only |" if has_do else "")
        + " data depth diff [mm] | model sinkage diff [mm] |"
    )
    a("|---|---|---|---|---|---|---|" + ("---|" if has_do else "") + "---|---|")
    for v in k10["levels"]:
        a(
            f"| {v['slip']:.3f} | {v['rows']} | {v['load_N']:.1f} | {v['force_N']:.2f} | "
            f"{v['force_std_N']:.2f} | "
            f"{v['model_default_N']:.2f} | {v['model_fitted_N']:.2f} |"
            + (f" {v['model_driving_only_N']:.2f} |" if has_do else "")
            + f" {v['depth_diff_mm']:+.1f} | {v['sinkage_diff_fitted_mm']:+.2f} |"
        )
    a("")
    a(
        "Depth: the data's wheel depth is measured from a fixed datum whose offset from the undisturbed "
        "surface is unknown, so the report compares differences from the mean depth of the rows at the "
        f"smallest |slip| (s ~ {s[k10['ref_rows']].mean():.3f}, {int(k10['ref_rows'].sum())} rows) with the "
        "model's sinkage differences from the same rows. The first-order model predicts a sinkage that "
        "depends on the normal load only, not on slip (no slip-sinkage): its differences come only from the "
        "measured load changing between runs."
    )
    a("")
    a(f"![wheel depth differences against model sinkage differences]({figs['k10_depth']})")
    a("")
    a("### What the model gets wrong")
    a("")
    for item in _what_is_wrong(k10):
        a(f"- {item}")
    a("")
    return "\n".join(L)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def write_report(
    out: str | Path, data: str | Path | None = None, quick: bool = False, laws: tuple[str, ...] | str = LAWS
) -> Path:
    """Write the validation report to ``out/report.md`` (PNGs and JSON beside it); return its path.

    ``data``: a single-wheel CSV to use instead of the shipped K10 data (same columns);
    ``quick``: coarser sweeps and fewer quadratures (same fit); ``laws``: the wheel-soil laws of
    section 4 (one joint :func:`~rover_slip_env.physics.fit_soil` each; their soils are written
    as ``fitted_<law>.toml`` beside the report). A missing ``data`` file raises
    ``FileNotFoundError`` before anything is written.
    """
    laws = (laws,) if isinstance(laws, str) else tuple(laws)
    bad = [x for x in laws if x not in LAWS]
    if bad or not laws:
        raise ValueError(f"laws = {list(laws)!r}: each must be one of {list(LAWS)}")
    t0 = time.perf_counter()
    data_path = Path(default_data_path() if data is None else data)
    if not data_path.is_file():
        raise FileNotFoundError(f"measured single-wheel data file not found: {str(data_path)!r}")
    _pyplot()  # fail early, with the install hint, if matplotlib is missing
    out = Path(out)
    k10 = k10_comparison(data_path)
    table = load_wheel_data(data_path)
    fits = {law: fit_soil(table, law=law, name=f"k10_sand_{law}") for law in laws}
    lat = {law: lateral_plausibility(f.soil, law) for law, f in fits.items()}
    sw = soil_sweeps(quick)
    cf = closed_form_checks(quick)

    out.mkdir(parents=True, exist_ok=True)
    figs = {
        "soils": _plot_soils(sw, out),
        "lateral": _plot_lateral(sw, out),
        "closed": _plot_closed_forms(cf, out),
    }
    figs["k10_force"], figs["k10_depth"] = _plot_k10(k10, out)
    law_figs = _plot_law_fits(fits, table, out)
    tomls = {}
    for law, f in fits.items():
        tomls[law] = f"fitted_{law}.toml"
        cmd = (
            f"python -m rover_slip_env.cli validate --law {law} --out report && "
            f"cp report/{tomls[law]} configs/soils/k10_sand_{law}.toml"
        )
        _atomic_write(out / tomls[law], fitted_soil_toml(f, data_path, cmd))

    fit = _fit_json(k10)
    (out / "k10_fit.json").write_text(json.dumps(_jsonable(fit), indent=2) + "\n")
    summary = {
        "version": __version__,
        "quick": quick,
        "soils": {
            "reference_wheel": {
                "radius_m": REF_RADIUS,
                "width_m": REF_WIDTH,
                "load_N": REF_LOAD,
                "g": G_EARTH,
            },
            "table_slips": list(TABLE_SLIPS),
            "design_check_dp_w": {DEFAULT_SOIL: list(DESIGN_CHECK_DP_W)},
            "check_max_abs_diff": sw["check_max_abs_diff"],
            "table": sw["table"],
        },
        "closed_forms": {
            "soils": cf["soils"],
            "n": cf["n"],
            "max_rel_err": cf["max_rel_err"],
            "max_rel_err_by_soil": cf["max_rel_err_by_soil"],
        },
        "k10": {**fit, "levels": k10["levels"]},
        "figures": figs,
        "laws": {
            law: {
                "rmse": f.rmse,
                "values": f.values,
                "stderr": f.stderr,
                "names": list(f.names),
                "correlation": f.correlation,
                "at_bounds": list(f.at_bounds),
                "datum_offset_mm": f.datum_offset_mm,
                "soil": {**f.soil.params(), **f.soil.law_params()},
                "lateral_plausibility": lat[law],
                "optimizer": f.optimizer,
                "soil_file": tomls[law],
            }
            for law, f in fits.items()
        },
    }
    runtime = time.perf_counter() - t0
    summary["runtime_s"] = runtime
    (out / "validation.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n")
    path = out / "report.md"
    md = (
        _markdown(sw, cf, k10, figs, quick, runtime)
        + "\n"
        + "\n".join(_laws_markdown(fits, lat, law_figs, tomls))
    )
    _atomic_write(path, md + "\n")
    return path


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
