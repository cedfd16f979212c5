"""Fit a soil to single-wheel trials: :func:`fit_soil` (both wheel-soil laws).

``data`` is a table with the columns of ``configs/data/k10_smooth_wheel.csv`` (a mapping of
column name -> 1-D array, e.g. a dict or a pandas DataFrame, or the path of such a CSV):

===========================  ====  ==========================================================
column                       unit  use
===========================  ====  ==========================================================
slip                         -     imposed longitudinal slip, [-1, 1]
slip_angle_deg               deg   imposed slip angle (optional, default 0)
longitudinal_force_N         N     measured drawbar pull (fitted)
longitudinal_force_std_N     N     its standard deviation (residual weight)
lateral_force_N              N     measured lateral force (optional; fitted where the
                                   slip angle is not 0, reported everywhere)
lateral_force_std_N          N     its standard deviation (optional)
normal_load_N                N     measured normal load (> 0; the model runs at it)
wheel_depth_mm               mm    wheel depth below a fixed datum, larger is deeper
wheel_depth_std_mm           mm    its standard deviation (optional)
===========================  ====  ==========================================================

A table with a missing column, a value that is not a finite number or a load <= 0 is refused
with a ``ValueError`` naming the column (and the row).

Objective (``scipy.optimize.least_squares``, trf, box bounds), residuals stacked:

* force: ``(F_model - F) / max(std, 0.01 N)`` for the longitudinal force of every row, and
  the lateral force of rows with a slip angle;
* sinkage: ``(1000 z_model + d - depth_mm) / max(depth_std, 1 mm)`` with a fitted datum
  offset ``d`` [mm] (the rig's depth zero is not the undisturbed surface); 1 mm is the
  run-to-run spread of the K10 depths at equal slip (std columns there are ~1e-5 mm);
* priors (physically sensible for a dry sand; K10 rig: Pavlov & Johnson's sand, 1330 kg/m^3,
  phi ~29 deg), :data:`DEFAULT_PRIORS`, each ``(value - mean) / sd`` on a free parameter:
  phi 29 +- 3 deg, c 0 +- 500 Pa (small cohesion), n 1.0 +- 0.3 (dry sands), a0 0.4 +- 0.15.
  Without the last two the sinkage datum offset lets the fit trade a stiff soil at zero slip
  (k_phi on its bound, ~0 mm sinkage) against an extreme slip-sinkage exponent. ``rho`` is
  fixed at 1330 kg/m^3 by default (it enters only the side wall / bulldozing).

Parameters are fitted in log10 where they span decades (k_phi, K). Standard errors come from
the Jacobian at the solution, ``cov = (J^T J)^-1 * 2 cost / (m - p)``, converted to the
natural unit (delta method for the log10 ones); correlations are those of the fitted
variables.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .soil import LAWS, Soil, load_soil

__all__ = [
    "FitResult",
    "fit_soil",
    "model_table",
    "check_wheel_table",
    "read_wheel_csv",
    "FIT_COLUMNS",
    "OPTIONAL_FIT_COLUMNS",
    "DEFAULT_BOUNDS",
    "DEFAULT_FREE",
    "DEFAULT_PRIORS",
    "K10_RADIUS",
    "K10_WIDTH",
    "K10_PRIOR_SOIL",
]

FIT_COLUMNS = (
    "slip",
    "longitudinal_force_N",
    "longitudinal_force_std_N",
    "normal_load_N",
    "wheel_depth_mm",
)
OPTIONAL_FIT_COLUMNS = (
    "slip_angle_deg",
    "lateral_force_N",
    "lateral_force_std_N",
    "wheel_depth_std_mm",
    "normal_load_std_N",
)

K10_RADIUS = 0.058  # m, K10 smooth wheel (docs/physics.md, measured data)
K10_WIDTH = 0.05  # m
FORCE_STD_FLOOR = 0.01  # N
DEPTH_STD_FLOOR = 1.0  # mm
#: Gaussian priors (mean, sd) added as residuals (name: (mean, sd)), natural units.
DEFAULT_PRIORS: dict[str, tuple[float, float]] = {
    "phi_deg": (29.0, 3.0),  # K10 sand friction angle [deg]
    "c": (0.0, 500.0),  # dry sand: small cohesion [Pa]
    "n": (1.0, 0.3),  # dry sands: n 0.7..1.1 (Wong, Theory of Ground Vehicles, Table 2.3)
    "a0": (0.4, 0.15),  # theta_m / theta_f of sands ~0.3..0.5 (Wong & Reece 1967; Ishigami 2007)
    # log10-fitted parameters: mean in natural units, sd in decades
    "k_phi": (1.5e6, 0.5),  # dry sands: 0.5e6 (the paper) .. 1.5e6 (Wong's LLL dry sand) N/m^(n+2)
}

#: Start and fixed values of a K10-sand fit: the K10 sand's density and friction angle
#: (Pavlov & Johnson, the CMU K10 rig); the rest from the paper's dry sand, k_c = 0 (with one
#: wheel width, k_c / b and k_phi are one parameter) and the stress-law defaults.
K10_PRIOR_SOIL = dict(rho=1330.0, phi_deg=29.0, c=200.0, k_c=0.0, k_phi=2.0e6, n=1.0, K=0.01)

#: (fitted in log10, lower, upper, x_scale in the fitted variable) per parameter.
DEFAULT_BOUNDS: dict[str, tuple[bool, float, float, float]] = {
    "k_phi": (True, 1e3, 1e11, 1.0),
    "k_c": (True, 1.0, 1e6, 1.0),
    "c": (False, 0.0, 3000.0, 300.0),
    "phi_deg": (False, 20.0, 40.0, 3.0),
    "K": (True, 5e-4, 0.1, 0.5),
    "n": (False, 0.3, 1.6, 0.3),
    "rho": (False, 1000.0, 2000.0, 100.0),
    "a0": (False, 0.0, 0.9, 0.1),
    "a1": (False, -0.9, 0.9, 0.1),
    "a1_brake": (False, -0.9, 0.9, 0.1),
    "n1": (False, 0.0, 2.0, 0.2),
    "n1_brake": (False, 0.0, 2.0, 0.2),
    "exit_ratio": (False, 0.0, 0.9, 0.1),
}

#: Parameters fitted by default, per law.
DEFAULT_FREE = {
    "bekker_janosi": ("k_phi", "c", "phi_deg", "K", "n"),
    "wong_reece": ("k_phi", "n", "n1", "n1_brake", "a0", "a1", "a1_brake", "c", "phi_deg", "K"),
}

UNITS = {
    "c": "Pa",
    "phi_deg": "deg",
    "rho": "kg/m^3",
    "n": "-",
    "k_c": "N/m^(n+1)",
    "k_phi": "N/m^(n+2)",
    "K": "m",
    "a0": "-",
    "a1": "-",
    "a1_brake": "-",
    "n1": "-",
    "n1_brake": "-",
    "exit_ratio": "-",
    "datum_offset_mm": "mm",
}


# ------------------------------------------------------------------------------ the table


def read_wheel_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a single-wheel CSV into float arrays (no checks beyond parsing; see
    :func:`check_wheel_table`). Values that do not parse become NaN."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"measured single-wheel data file not found: {str(p)!r}")
    with open(p, newline="") as fh:
        reader = csv.DictReader(fh)
        header = [h.strip() for h in (reader.fieldnames or [])]
        cols: dict[str, list[float]] = {h: [] for h in header}
        for row in reader:
            row = {(k or "").strip(): v for k, v in row.items()}
            for h in header:
                try:
                    cols[h].append(float(row[h]))
                except (TypeError, ValueError):
                    cols[h].append(math.nan)
    return {h: np.array(v, dtype=float) for h, v in cols.items()}


def check_wheel_table(
    data: Mapping[str, Any] | str | Path, source: str | None = None
) -> dict[str, np.ndarray]:
    """Validate a single-wheel table and return its columns as float arrays (``slip_angle_deg``
    added as zeros when absent). Raises ``ValueError`` naming the column (and first bad row,
    counted from 1 over the data rows) for a missing column, a non-finite value, a slip outside
    [-1, 1], a load <= 0 or columns of unequal length."""
    if isinstance(data, (str, Path)):
        source = source or str(data)
        data = read_wheel_csv(data)
    where = f"{source!r}: " if source else "data table: "
    try:
        keys = [str(k) for k in data.keys()]
    except AttributeError:
        raise ValueError(
            f"{where}expected a mapping of column name -> values, got {type(data).__name__}"
        ) from None
    missing = [c for c in FIT_COLUMNS if c not in keys]
    if missing:
        raise ValueError(
            f"{where}missing column(s) {missing}; required: {list(FIT_COLUMNS)}, "
            f"optional: {list(OPTIONAL_FIT_COLUMNS)}"
        )
    out: dict[str, np.ndarray] = {}
    for c in FIT_COLUMNS + OPTIONAL_FIT_COLUMNS:
        if c not in keys:
            continue
        try:
            v = np.asarray(data[c], dtype=float).ravel()
        except (TypeError, ValueError):
            raise ValueError(f"{where}column {c!r} holds values that are not numbers") from None
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}column {c!r} row {i + 1}: value {v[i]!r} is not a finite number")
        out[c] = v
    n = out["slip"].size
    if n == 0:
        raise ValueError(f"{where}no data rows")
    for c, v in out.items():
        if v.size != n:
            raise ValueError(f"{where}column {c!r} has {v.size} values, column 'slip' {n}")
    out.setdefault("slip_angle_deg", np.zeros(n))
    bad = np.abs(out["slip"]) > 1.0 + 1e-9
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{where}column 'slip' row {i + 1}: {out['slip'][i]!r} is outside [-1, 1]")
    bad = out["normal_load_N"] <= 0
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{where}column 'normal_load_N' row {i + 1}: {out['normal_load_N'][i]!r} must be > 0 N"
        )
    for c in ("longitudinal_force_std_N", "lateral_force_std_N", "wheel_depth_std_mm"):
        if c in out and (out[c] < 0).any():
            i = int(np.flatnonzero(out[c] < 0)[0])
            raise ValueError(f"{where}column {c!r} row {i + 1}: a standard deviation must be >= 0")
    return out


# ------------------------------------------------------------------------------ the model


def model_table(
    soil: Soil,
    data: Mapping[str, np.ndarray],
    law: str | None = None,
    radius: float = K10_RADIUS,
    width: float = K10_WIDTH,
    g: float = 9.81,
) -> dict[str, np.ndarray]:
    """Model longitudinal force, lateral force [N] and sinkage [m] of each row of a checked
    table, on the rig (:func:`~.wheel.single_wheel` with ``law``, default ``soil.law``) at the
    row's measured load, slip and slip angle."""
    from .wheel import single_wheel

    r = single_wheel(
        soil, radius, width, data["normal_load_N"], data["slip"], data["slip_angle_deg"], g, law=law
    )
    return {
        "longitudinal_force_N": np.asarray(r.drawbar_pull, dtype=float),
        "lateral_force_N": np.asarray(r.lateral_force, dtype=float),
        "sinkage_m": np.broadcast_to(np.asarray(r.sinkage, dtype=float), data["slip"].shape).copy(),
    }


@dataclass(frozen=True)
class FitResult:
    """Output of :func:`fit_soil`.

    ``soil``: the fitted :class:`Soil` (its ``law`` set); ``names``: fitted parameters (plus
    ``datum_offset_mm`` when the sinkage is fitted); ``values``/``stderr``: their values and
    standard errors in the natural units of :data:`UNITS`; ``correlation``: correlation matrix of
    the fitted variables (log10 ones in log10); ``residuals``: model - data per row
    (``longitudinal_force_N``, ``lateral_force_N``, ``sinkage_mm`` with the datum offset applied)
    and the weighted vector minimised (``weighted``); ``rmse``: RMSE of the longitudinal force
    over driving (s > 0), braking (s < 0) and all rows, of the lateral force and of the depth
    [N, N, N, N, mm], and each normalised by the data's range (``nrmse_*``); ``at_bounds``:
    parameters that ended on a bound.
    """

    soil: Soil
    law: str
    names: tuple[str, ...]
    values: dict[str, float]
    stderr: dict[str, float]
    correlation: np.ndarray
    residuals: dict[str, np.ndarray]
    rmse: dict[str, float]
    datum_offset_mm: float
    at_bounds: tuple[str, ...]
    model: dict[str, np.ndarray]
    optimizer: dict[str, Any] = field(default_factory=dict)


def _rmse(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2))) if e.size else float("nan")


def fit_statistics(
    data: Mapping[str, np.ndarray], model: Mapping[str, np.ndarray], datum_offset_mm: float
) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """RMSE (and RMSE / data range) of each force and of the depth; the residual arrays."""
    s = data["slip"]
    eF = model["longitudinal_force_N"] - data["longitudinal_force_N"]
    res = {"longitudinal_force_N": eF}
    rng = lambda v: float(np.ptp(v)) if v.size and np.ptp(v) > 0 else float("nan")  # noqa: E731
    out = {
        "longitudinal_driving_N": _rmse(eF[s > 0]),
        "longitudinal_braking_N": _rmse(eF[s < 0]),
        "longitudinal_all_N": _rmse(eF),
    }
    out["nrmse_longitudinal"] = out["longitudinal_all_N"] / rng(data["longitudinal_force_N"])
    if "lateral_force_N" in data:
        eL = model["lateral_force_N"] - data["lateral_force_N"]
        res["lateral_force_N"] = eL
        out["lateral_N"] = _rmse(eL)
        out["nrmse_lateral"] = out["lateral_N"] / rng(data["lateral_force_N"])
    eZ = 1e3 * model["sinkage_m"] + datum_offset_mm - data["wheel_depth_mm"]
    res["sinkage_mm"] = eZ
    out["sinkage_mm"] = _rmse(eZ)
    out["nrmse_sinkage"] = out["sinkage_mm"] / rng(data["wheel_depth_mm"])
    return out, res


def fit_soil(
    data: Mapping[str, Any] | str | Path,
    law: str = "wong_reece",
    free: Sequence[str] | None = None,
    fixed: Mapping[str, Any] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    *,
    base: Soil | str | None = None,
    fit_sinkage: bool = True,
    priors: Mapping[str, tuple[float, float]] | bool = True,
    radius: float = K10_RADIUS,
    width: float = K10_WIDTH,
    g: float = 9.81,
    name: str = "fitted",
) -> FitResult:
    """Fit the soil parameters ``free`` of wheel-soil ``law`` to a single-wheel table.

    ``free``: parameter names (default :data:`DEFAULT_FREE` of the law); ``fixed``: values to set
    before fitting (any :class:`Soil` field); ``bounds``: ``{name: (lo, hi)}`` overriding
    :data:`DEFAULT_BOUNDS` (natural units); ``base``: the start soil (default: the paper's dry
    sand with :data:`K10_PRIOR_SOIL`); ``fit_sinkage``: add the depth residual with a fitted
    datum offset; ``priors``: add the phi and cohesion priors (module docstring). The wheel is
    the K10 smooth wheel unless ``radius``/``width`` say otherwise. See :class:`FitResult`.
    """
    if law not in LAWS:
        raise ValueError(f"law = {law!r} is not one of {list(LAWS)}")
    table = check_wheel_table(data)
    if base is None:
        base = load_soil("dry_sand").replace(**K10_PRIOR_SOIL)
    base = load_soil(base)
    kw = dict(fixed or {})
    kw["law"] = law
    try:
        start = base.replace(name=name, source="fit_soil", assumed=(), notes="", **kw)
    except Exception as e:  # SoilError names the field
        raise ValueError(f"fixed: {e}") from e
    names = list(DEFAULT_FREE[law] if free is None else free)
    unknown = [p for p in names if p not in DEFAULT_BOUNDS]
    if unknown:
        raise ValueError(f"free: unknown parameter(s) {unknown}; allowed: {list(DEFAULT_BOUNDS)}")
    both = set(names) & set(kw)
    if both:
        raise ValueError(f"parameter(s) {sorted(both)} are both free and fixed")
    spec = {}
    for p in names:
        lg, lo, hi, xs = DEFAULT_BOUNDS[p]
        if bounds and p in bounds:
            lo, hi = (float(v) for v in bounds[p])
            if not lo < hi or (lg and lo <= 0):
                raise ValueError(
                    f"bounds[{p!r}] = {bounds[p]!r}: need lo < hi" + (" and lo > 0" if lg else "")
                )
        spec[p] = (lg, lo, hi, xs)
    extra = set(bounds or {}) - set(names)
    if extra:
        raise ValueError(f"bounds given for parameter(s) {sorted(extra)} that are not free")

    to_x = lambda p, v: math.log10(v) if spec[p][0] else v  # noqa: E731
    from_x = lambda p, x: 10.0**x if spec[p][0] else x  # noqa: E731
    lo = np.array([to_x(p, spec[p][1]) for p in names])
    hi = np.array([to_x(p, spec[p][2]) for p in names])
    x0 = np.array([to_x(p, min(max(getattr(start, p), spec[p][1]), spec[p][2])) for p in names])
    xs = [spec[p][3] for p in names]
    if fit_sinkage:
        lo = np.append(lo, -200.0)
        hi = np.append(hi, 200.0)
        x0 = np.append(x0, 0.0)
        xs.append(2.0)

    sF = np.maximum(table["longitudinal_force_std_N"], FORCE_STD_FLOOR)
    lat_rows = np.abs(table["slip_angle_deg"]) > 1e-9
    fit_lat = "lateral_force_N" in table and lat_rows.any()
    sL = np.maximum(table.get("lateral_force_std_N", np.ones_like(sF)), FORCE_STD_FLOOR)
    sZ = np.maximum(table.get("wheel_depth_std_mm", np.zeros_like(sF)), DEPTH_STD_FLOOR)

    def soil_of(x: np.ndarray) -> Soil:
        vals = {p: float(from_x(p, v)) for p, v in zip(names, x[: len(names)], strict=True)}
        # a trial soil outside a joint validity range (e.g. n1 < -n) is clipped into it
        if "n1" in vals:
            vals["n1"] = max(vals["n1"], -0.99 * vals.get("n", start.n))
        return start.replace(**vals)

    def residuals(x: np.ndarray) -> np.ndarray:
        soil = soil_of(x)
        m = model_table(soil, table, law, radius, width, g)
        r = [(m["longitudinal_force_N"] - table["longitudinal_force_N"]) / sF]
        if fit_lat:
            r.append(((m["lateral_force_N"] - table["lateral_force_N"]) / sL)[lat_rows])
        if fit_sinkage:
            r.append((1e3 * m["sinkage_m"] + x[-1] - table["wheel_depth_mm"]) / sZ)
        if prior_list:
            r.append(
                np.array(
                    [
                        (
                            (math.log10(getattr(soil, p)) - math.log10(m))
                            if spec[p][0]
                            else (getattr(soil, p) - m)
                        )
                        / sd
                        for p, m, sd in prior_list
                    ]
                )
            )
        return np.concatenate(r)

    pri = DEFAULT_PRIORS if priors is True else (dict(priors) if priors else {})
    bad = [p for p in pri if p not in DEFAULT_BOUNDS]
    if bad:
        raise ValueError(f"priors: unknown parameter(s) {bad}; allowed: {list(DEFAULT_BOUNDS)}")
    prior_list = [(p, float(m), float(sd)) for p, (m, sd) in pri.items() if p in names]

    x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    from scipy import optimize  # (here: not part of every import of the package)

    res = optimize.least_squares(residuals, x0, bounds=(lo, hi), x_scale=np.array(xs), method="trf")
    x = np.where(np.abs(res.x - lo) <= 1e-9 * (hi - lo), lo, res.x)
    x = np.where(np.abs(x - hi) <= 1e-9 * (hi - lo), hi, x)
    soil = soil_of(x)
    offset = float(x[-1]) if fit_sinkage else 0.0

    all_names = names + (["datum_offset_mm"] if fit_sinkage else [])
    J = np.asarray(res.jac, dtype=float)
    m_res, p_par = J.shape
    dof = max(m_res - p_par, 1)
    cov = np.linalg.pinv(J.T @ J) * (2.0 * res.cost / dof)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    values, stderr = {}, {}
    for i, p in enumerate(all_names):
        if p == "datum_offset_mm":
            values[p], stderr[p] = offset, float(sd[i])
        else:
            v = float(from_x(p, x[i]))
            values[p] = v
            stderr[p] = float(v * math.log(10.0) * sd[i]) if spec[p][0] else float(sd[i])
    tol_b = 1e-6 * (hi - lo)
    at_b = tuple(p for i, p in enumerate(names) if x[i] <= lo[i] + tol_b[i] or x[i] >= hi[i] - tol_b[i])
    model = model_table(soil, table, law, radius, width, g)
    stats, resid = fit_statistics(table, model, offset)
    resid["weighted"] = np.asarray(res.fun, dtype=float)
    return FitResult(
        soil=soil,
        law=law,
        names=tuple(all_names),
        values=values,
        stderr=stderr,
        correlation=corr,
        residuals=resid,
        rmse=stats,
        datum_offset_mm=offset,
        at_bounds=at_b,
        model=model,
        optimizer={
            "success": bool(res.success),
            "status": int(res.status),
            "message": str(res.message),
            "nfev": int(res.nfev),
            "cost": float(res.cost),
        },
    )
