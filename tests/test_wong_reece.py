"""The Wong-Reece stress law (physics/wong_reece.py), its fit (physics/fit.py) and its soil.

Every reference value here is computed independently: the stresses are re-implemented in
plain Python and integrated by ``scipy.integrate.quad``; the first-order law comes from
``wheel_soil``; RMSEs are recomputed from the CSV.
"""

import math

import numpy as np
import pytest
from scipy import integrate

from rover_slip_env.physics import (
    FitResult,
    Soil,
    SoilError,
    check_wheel_table,
    fit_soil,
    load_soil,
    normal_force,
    single_wheel,
    slip_ratio,
    wong_reece_forces_at_sinkage,
    wong_reece_single_wheel,
    wong_reece_wheel_forces,
)
from rover_slip_env.physics.fit import read_wheel_csv
from rover_slip_env.physics.wong_reece import side_wall_coefficients
from rover_slip_env.tools.validate import default_data_path

R10, B10 = 0.058, 0.05  # K10 wheel


# ------------------------------------------------------------------ independent reference


def _reference(soil, R, b, z, vt, vl, Vr, g=9.81, veps=1e-3, direction="displacement", d=None):
    """(Fz, Ft, Fl, torque) at sinkage z, from the module docstring's equations, by quad."""
    if d is None:
        x = (Vr + vt) / veps
        if abs(x) < 1.0:  # |R omega + v_t| < v_eps: the C1 blend of both travel directions
            w = 0.5 * (1.0 + x * (3.0 - x * x) / 2.0)
            hi = _reference(soil, R, b, z, vt, vl, Vr, g, veps, direction, d=1.0)
            lo = _reference(soil, R, b, z, vt, vl, Vr, g, veps, direction, d=-1.0)
            return tuple(w * a + (1.0 - w) * c for a, c in zip(hi, lo, strict=True))
        d = 1.0
        if abs(Vr) >= abs(vt):
            d = -1.0 if Vr < 0 else 1.0
        elif vt < 0:
            d = -1.0
    Vr, vt = d * Vr, d * vt
    ref = max(abs(Vr), abs(vt), veps)
    s = min(max((Vr - vt) / ref, -1.0), 1.0)
    a1 = soil.a1 if s >= 0 else soil.a1_brake
    n = soil.n + (soil.n1 if s >= 0 else soil.n1_brake) * abs(s)
    am = min(max(soil.a0 + a1 * s, 0.0), 1.0)
    thf = math.acos(1.0 - z / R)
    thr = -math.acos(1.0 - soil.exit_ratio * (1.0 - math.cos(thf))) if soil.exit_ratio > 0 else 0.0
    thm = max(am * thf, thr)
    k = (soil.k_c / b + soil.k_phi) * R**n

    def sigma(t):
        if t >= thm:
            a = math.cos(t) - math.cos(thf)
        else:
            a = math.cos(thf - (t - thr) / (thm - thr) * (thf - thm)) - math.cos(thf)
        return k * max(a, 0.0) ** n

    def tau(t):
        jt = R / ref * (Vr * (thf - t) - vt * (math.sin(thf) - math.sin(t)))
        jl = -R / ref * vl * (thf - t)
        j = math.hypot(jt, jl)
        if j == 0:
            return 0.0, 0.0
        T = (soil.c + sigma(t) * math.tan(soil.phi)) * (-math.expm1(-j / soil.K))
        et, el = jt / j, jl / j
        if direction == "velocity":
            vx, vy = Vr - vt * math.cos(t), -vl
            if math.hypot(vx, vy) > 0:
                et, el = vx / math.hypot(vx, vy), vy / math.hypot(vx, vy)
        return T * et, T * el

    def q(f):
        return sum(
            integrate.quad(f, lo, hi, epsabs=0.0, epsrel=1e-12, limit=400)[0]
            for lo, hi in ((thr, thm), (thm, thf))
            if hi > lo
        )

    Fz = R * b * q(lambda t: sigma(t) * math.cos(t) + tau(t)[0] * math.sin(t))
    Ft = R * b * q(lambda t: tau(t)[0] * math.cos(t) - sigma(t) * math.sin(t))
    Fl = R * b * q(lambda t: tau(t)[1])
    T = R * R * b * q(lambda t: tau(t)[0])
    if soil.side_wall and vl != 0:
        D1, D2 = side_wall_coefficients(soil.phi)

        def h(t):
            return R * (math.cos(t) - math.cos(thf))

        Fs = q(
            lambda t: D1 * (soil.c * h(t) + 0.5 * D2 * soil.rho * g * h(t) ** 2) * (R - h(t) * math.cos(t))
        )
        Fl += -vl / max(abs(vl), veps) * Fs
    sig_int = R * b * q(sigma)
    return np.array([Fz, d * Ft, Fl, d * T]), sig_int, R * b * (thf - thr)


SOILS = {
    "dry_sand_slip_sinkage_rebound": load_soil("dry_sand").replace(
        n1=0.3, n1_brake=0.5, a1_brake=0.1, exit_ratio=0.2
    ),
    "snow_n1.6": load_soil("wong_snow_us").replace(n1=0.2),
    "heavy_clay_n0.13": load_soil("wong_heavy_clay_wes"),
    "k10_fitted": load_soil("k10_sand_wong_reece"),
}
# (z [m], v_t, v_l, R omega): driving, combined slip, braking, locked and sliding sideways,
# reversing, standstill, deep combined
CASES = [
    (0.01, 0.9, 0.0, 1.0),
    (0.02, 0.5, 0.2, 1.0),
    (0.03, 1.0, 0.0, 0.3),
    (0.015, 1.0, -0.4, 0.0),
    (0.02, -1.0, 0.1, -1.2),
    (0.005, 0.0, 0.0, 0.0),
    (0.04, 0.2, 0.5, 0.9),
]


@pytest.mark.parametrize("name", sorted(SOILS))
def test_forces_match_adaptive_quadrature(name):
    soil = SOILS[name]
    z, vt, vl, vr = (np.array(c) for c in zip(*CASES, strict=True))
    r = wong_reece_forces_at_sinkage(soil, R10, B10, z, vt, vl, vr)
    got = np.stack([r.Fn, r.Ft, r.Fl, r.torque], axis=1)
    for i, case in enumerate(CASES):
        ex, sig_int, area = _reference(soil, R10, B10, *case)
        scale = np.abs(ex).max()
        # each component to 1e-6 relative (components below 1e-3 of the largest: absolute 1e-9 of it)
        np.testing.assert_allclose(got[i], ex, rtol=1e-6, atol=1e-9 * scale, err_msg=f"{name} case {case}")
        np.testing.assert_allclose(r.normal_stress_integral[i], sig_int, rtol=1e-6)
        np.testing.assert_allclose(r.contact_area[i], area, rtol=1e-12)


def test_velocity_direction_option_matches_quadrature_when_driving():
    soil = SOILS["dry_sand_slip_sinkage_rebound"]
    for case in [(0.02, 0.5, 0.2, 1.0), (0.03, 0.8, -0.3, 1.0)]:
        r = wong_reece_forces_at_sinkage(soil, R10, B10, *case, shear_direction="velocity")
        got = np.array([float(r.Fn), float(r.Ft), float(r.Fl), float(r.torque)])
        ex = _reference(soil, R10, B10, *case, direction="velocity")[0]
        np.testing.assert_allclose(got, ex, rtol=1e-6)
        other = wong_reece_forces_at_sinkage(soil, R10, B10, *case)
        assert abs(float(other.Fl) - float(r.Fl)) > 1e-6 * abs(ex[2])  # the option changes something
    with pytest.raises(ValueError, match="shear_direction"):
        wong_reece_wheel_forces(soil, R10, B10, 20.0, 0.1, 0.0, 0.1, shear_direction="sideways")


def test_load_sinkage_load_round_trip():
    rng = np.random.default_rng(3)
    m = 400
    vr = rng.uniform(-1.0, 1.0, m)
    vt = rng.uniform(-1.0, 1.0, m)
    vl = rng.uniform(-0.5, 0.5, m)
    vt[:20] = vr[:20] = vl[:20] = 0.0  # standstill
    vr[20:40] = 0.0  # locked wheels
    frac = rng.uniform(0.01, 0.95, m)
    for soil in SOILS.values():
        # loads below what the soil carries at sinkage R for the same kinematics
        cap = wong_reece_forces_at_sinkage(soil, R10, B10, R10, vt, vl, vr).Fn
        W = frac * cap
        r = wong_reece_wheel_forces(soil, R10, B10, W, vt, vl, vr)
        assert r.converged.all()
        assert r.iterations.max() < 40
        back = wong_reece_forces_at_sinkage(soil, R10, B10, r.sinkage, vt, vl, vr)
        np.testing.assert_allclose(back.Fn, W, rtol=1e-9)
        np.testing.assert_allclose(back.Ft, r.Ft, rtol=1e-6, atol=1e-9 * W.max())
        # overloaded: the wheel is buried to its hub, flagged
        over = wong_reece_wheel_forces(soil, R10, B10, 1.5 * cap, vt, vl, vr)
        assert not over.converged.any()
        np.testing.assert_allclose(over.sinkage, R10, rtol=1e-12)


def test_batched_equals_looped_and_any_leading_shape():
    soil = SOILS["k10_fitted"]
    rng = np.random.default_rng(1)
    shape = (2, 3, 6)
    W, vt, vl, vr = (
        rng.uniform(lo, hi, shape) for lo, hi in ((5, 30), (-0.1, 0.1), (-0.05, 0.05), (-0.1, 0.1))
    )
    r = wong_reece_wheel_forces(soil, R10, B10, W, vt, vl, vr)
    assert r.Ft.shape == shape and r.slip_angle.shape == shape
    for idx in np.ndindex(shape):
        one = wong_reece_wheel_forces(soil, R10, B10, W[idx], vt[idx], vl[idx], vr[idx])
        for f in ("Ft", "Fl", "torque", "sinkage", "slip"):
            assert getattr(one, f) == getattr(r, f)[idx], f


def test_standstill_reversal_and_side_wall_signs():
    soil = SOILS["dry_sand_slip_sinkage_rebound"]
    st = wong_reece_wheel_forces(soil, R10, B10, 20.0, 0.0, 0.0, 0.0)
    assert np.isfinite([st.Ft, st.Fl, st.torque, st.sinkage]).all()
    assert st.slip == 0 and st.torque == 0 and st.Fl == 0
    # no shear at rest, and the normal stresses' drag of the two travel directions cancels
    # (the C1 blend over |R omega + v_t| < v_eps); just outside the band it is -R_r
    assert st.Ft == 0 and st.compaction_resistance > 0
    mv = wong_reece_wheel_forces(soil, R10, B10, 20.0, 1e-3, 0.0, 1e-3)
    assert mv.Ft < 0 and mv.Ft == pytest.approx(mv.Ft_shear - mv.compaction_resistance, rel=1e-12)
    fwd = wong_reece_wheel_forces(soil, R10, B10, 20.0, 0.07, 0.02, 0.1)
    back = wong_reece_wheel_forces(soil, R10, B10, 20.0, -0.07, 0.02, -0.1)
    np.testing.assert_allclose([back.Ft, back.torque], [-fwd.Ft, -fwd.torque], rtol=1e-12)
    np.testing.assert_allclose(
        [back.Fl, back.sinkage, back.slip], [fwd.Fl, fwd.sinkage, fwd.slip], rtol=1e-12
    )
    # the slip follows the project's convention (slip_ratio): positive when driving, either way
    np.testing.assert_allclose(fwd.slip, slip_ratio(0.07, 0.1, 1.0), rtol=1e-12)
    np.testing.assert_allclose(back.slip, slip_ratio(-0.07, -0.1, 1.0), rtol=1e-12)
    # the side wall pushes against the lateral motion, and switches off with the soil field
    left = wong_reece_wheel_forces(soil, R10, B10, 20.0, 0.07, 0.02, 0.1)
    assert left.side_wall < 0 and left.Fl < 0
    off = wong_reece_wheel_forces(soil.replace(side_wall=False), R10, B10, 20.0, 0.07, 0.02, 0.1)
    assert off.side_wall == 0
    np.testing.assert_allclose(left.Fl - left.side_wall, off.Fl, rtol=1e-9)
    with pytest.raises(ValueError, match="v_eps"):
        wong_reece_wheel_forces(soil, R10, B10, 20.0, 0.0, 0.0, 0.0, v_eps=0.0)


def test_slip_sinkage_rises_with_slip_on_both_sides():
    soil = SOILS["k10_fitted"]
    s = np.array([-1.0, -0.7, -0.4, -0.1, 0.0, 0.1, 0.4, 0.7, 0.9])
    z = wong_reece_single_wheel(soil, R10, B10, 20.0, s).sinkage
    i0 = 4
    assert np.all(np.diff(z[: i0 + 1]) < 0) and np.all(np.diff(z[i0:]) > 0)
    assert z[0] > 10 * z[i0]  # the measured wheel goes ~36 mm deeper at s = -1


def test_first_order_limit():
    """The two laws coincide for: small sinkage (theta_f -> 0), l_c >= b (k_c / b in both),
    theta_r = theta_m = 0 (a0 = a1 = 0, exit_ratio = 0), n1 = 0, no side wall, fully developed
    shear (s = 1, K -> 0) and c = 0 (a cohesive shear's vertical part, c R b theta_f^2 / 2, does
    not vanish against the load for n > 1/2). Then sinkage, drawbar pull, torque and the
    compaction resistance agree to first order in theta_f: |WR / first-order - 1| <= tan(phi)
    theta_f (measured: 0.14-0.28 theta_f), the leading terms being tau sin(theta) in the load
    and the sin/cos expansions."""
    soil = load_soil("dry_sand").replace(
        a0=0.0, a1=0.0, a1_brake=0.0, n1=0.0, n1_brake=0.0, exit_ratio=0.0, side_wall=False, K=1e-4, c=0.0
    )
    # the mathematical limit K -> 0 lies below the physical-sanity bound K >= 0.1 mm that Soil
    # enforces, so the limit soil is set past that check (a test-only construction)
    object.__setattr__(soil, "K", 1e-7)
    R, b = 1.0, 0.01
    errs = []
    for z in (3.2e-3, 0.8e-3, 0.2e-3):
        assert math.sqrt(2 * R * z) >= b
        W = float(normal_force(z, soil, R, b))
        bj = single_wheel(soil, R, b, W, 1.0, 0.0, law="bekker_janosi")
        wr = wong_reece_single_wheel(soil, R, b, W, 1.0, 0.0)
        thf = float(wr.theta_f)
        e = np.abs(
            np.array(
                [
                    float(wr.sinkage) / z,
                    float(wr.Ft) / float(bj.drawbar_pull),
                    float(wr.torque) / float(bj.torque),
                    float(wr.compaction_resistance) / float(bj.compaction_resistance),
                ]
            )
            - 1.0
        )
        assert np.all(e <= soil.tan_phi * thf), (z, e, thf)
        errs.append(e.max())
    # first order: quartering the sinkage halves theta_f and the difference
    assert errs[1] / errs[0] == pytest.approx(0.5, abs=0.05)
    assert errs[2] / errs[1] == pytest.approx(0.5, abs=0.05)


def test_single_wheel_dispatches_on_law():
    soil = load_soil("k10_sand_wong_reece")
    assert soil.law == "wong_reece"
    a = single_wheel(soil, R10, B10, 20.0, [0.2, -0.5], 10.0)
    b = wong_reece_single_wheel(soil, R10, B10, 20.0, [0.2, -0.5], 10.0)
    np.testing.assert_array_equal(a.drawbar_pull, b.Ft)
    np.testing.assert_array_equal(a.lateral_force, b.Fl)
    c = single_wheel(soil, R10, B10, 20.0, [0.2, -0.5], 10.0, law="bekker_janosi")
    assert not np.allclose(c.drawbar_pull, a.drawbar_pull)
    with pytest.raises(ValueError, match="law"):
        single_wheel(soil, R10, B10, 20.0, 0.2, law="wong")


def test_soil_law_fields_are_validated():
    base = load_soil("dry_sand")
    assert base.law == "bekker_janosi"
    for field, value, allowed in [
        ("law", "bekker", "not one of"),
        ("a0", 1.5, "0 <= a0 <= 1"),
        ("a1", -2.0, "-1 <= a1 <= 1"),
        ("n1", -1.0, "n1 <= 3"),
        ("exit_ratio", 1.0, "0 <= exit_ratio < 1"),
        ("side_wall", "yes", "true or false"),
    ]:
        with pytest.raises(SoilError, match=field) as exc:
            base.replace(**{field: value})
        assert allowed in str(exc.value)


# -------------------------------------------------------------------------------- the fit


@pytest.fixture(scope="module")
def k10():
    return check_wheel_table(default_data_path())


@pytest.fixture(scope="module")
def wr_fit(k10) -> FitResult:
    return fit_soil(k10, law="wong_reece")


def _rmse_from_csv(soil, law):
    d = read_wheel_csv(default_data_path())
    r = single_wheel(soil, R10, B10, d["normal_load_N"], d["slip"], d["slip_angle_deg"], 9.81, law=law)
    e = np.asarray(r.drawbar_pull) - d["longitudinal_force_N"]
    s = d["slip"]
    return math.sqrt(np.mean(e[s > 0] ** 2)), math.sqrt(np.mean(e[s < 0] ** 2))


def test_joint_fit_beats_the_first_order_joint_fit_on_both_sides(wr_fit):
    drv, brk = _rmse_from_csv(wr_fit.soil, "wong_reece")
    assert drv < 5.69 and brk < 11.07  # issue 2's first-order joint fit
    assert wr_fit.rmse["longitudinal_driving_N"] == pytest.approx(drv, rel=1e-9)
    assert wr_fit.rmse["longitudinal_braking_N"] == pytest.approx(brk, rel=1e-9)
    assert wr_fit.rmse["sinkage_mm"] < 3.0  # depth, with its datum offset
    assert set(wr_fit.names) >= {"k_phi", "n", "n1", "n1_brake", "a0", "c", "phi_deg", "K", "datum_offset_mm"}
    assert all(np.isfinite(wr_fit.stderr[p]) and wr_fit.stderr[p] > 0 for p in wr_fit.names)
    C = wr_fit.correlation
    np.testing.assert_allclose(np.diag(C), 1.0, rtol=1e-9)
    np.testing.assert_allclose(C, C.T, atol=1e-12)
    # the shipped soil is this fit (to the printed digits of the file)
    shipped = load_soil("k10_sand_wong_reece")
    for p in ("k_phi", "n", "n1", "n1_brake", "a0", "a1", "a1_brake", "phi_deg", "K"):
        assert getattr(shipped, p) == pytest.approx(getattr(wr_fit.soil, p), rel=1e-3, abs=1e-6), p
    drv_s, brk_s = _rmse_from_csv(shipped, None)
    assert drv_s < 5.69 and brk_s < 11.07


def test_fitted_soil_is_physical_and_lateral_force_below_mohr_coulomb():
    soil = load_soil("k10_sand_wong_reece")
    assert soil.rho == 1330.0 and 24.0 <= soil.phi_deg <= 34.0 and soil.c <= 1000.0
    # K10 wheel, 20 N, slip angle 30 deg, zero longitudinal slip
    r = wong_reece_single_wheel(soil, R10, B10, 20.0, 0.0, 30.0)
    vt, vl = 1.0, math.tan(math.radians(30.0))
    ex, sig_int, area = _reference(soil, R10, B10, float(r.sinkage), vt, vl, 1.0, veps=1e-9)
    limit = soil.c * area + soil.tan_phi * sig_int + abs(float(r.side_wall))
    assert float(r.Fl) < 0  # against the hub's motion to the left
    assert abs(float(r.Fl)) <= limit
    assert abs(float(r.Fl)) > 0.1 * 20.0  # and not negligible: the wheel does resist side slip
    # the same bound holds over slip angles and slips
    rr = wong_reece_single_wheel(
        soil, R10, B10, 20.0, np.array([[-0.5], [0.0], [0.5]]), np.array([15, 45, 90])
    )
    bound = soil.c * rr.contact_area + soil.tan_phi * rr.normal_stress_integral + np.abs(rr.side_wall)
    assert np.all(np.abs(rr.Fl) <= bound * (1 + 1e-9))


@pytest.mark.parametrize(
    "change,column",
    [
        ("drop", "normal_load_N"),
        ("nan", "longitudinal_force_N"),
        ("zero", "normal_load_N"),
        ("drop", "wheel_depth_mm"),
    ],
)
def test_bad_tables_are_refused_with_the_column_named(k10, tmp_path, change, column):
    d = {k: v.copy() for k, v in k10.items()}
    if change == "drop":
        del d[column]
    elif change == "nan":
        d[column][3] = np.nan
    else:
        d[column][5] = 0.0
    with pytest.raises(ValueError, match=column):
        fit_soil(d, law="wong_reece")
    # the same through a CSV file
    path = tmp_path / "bad.csv"
    cols = list(d)
    lines = [",".join(cols)] + [",".join(repr(float(d[c][i])) for c in cols) for i in range(d["slip"].size)]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=column):
        fit_soil(path, law="bekker_janosi")


def test_fit_arguments_are_checked(k10):
    with pytest.raises(ValueError, match="law"):
        fit_soil(k10, law="wong")
    with pytest.raises(ValueError, match="unknown parameter"):
        fit_soil(k10, free=["k_phi", "stiffness"])
    with pytest.raises(ValueError, match="both free and fixed"):
        fit_soil(k10, free=["k_phi"], fixed={"k_phi": 1e6})
    with pytest.raises(ValueError, match="a0"):
        fit_soil(k10, fixed={"a0": 2.0})


def test_fit_recovers_a_known_soil_from_synthetic_data(k10):
    """Data made by the law itself (with a datum offset) are fitted back to the soil."""
    true = load_soil("k10_sand_wong_reece").replace(a1=0.1, n1=0.5)
    d = {k: v.copy() for k, v in k10.items()}
    r = wong_reece_single_wheel(true, R10, B10, d["normal_load_N"], d["slip"], 0.0)
    d["longitudinal_force_N"] = np.asarray(r.Ft)
    d["wheel_depth_mm"] = 1e3 * np.asarray(r.sinkage) + 7.0
    f = fit_soil(
        d,
        law="wong_reece",
        free=["k_phi", "n1", "n1_brake", "a1", "phi_deg"],
        priors=False,
        base=true.replace(k_phi=3e6, n1=0.2, n1_brake=0.5, a1=0.0, phi_deg=30.0),
    )
    assert f.rmse["longitudinal_all_N"] < 1e-4
    assert f.datum_offset_mm == pytest.approx(7.0, abs=1e-3)
    for p in ("n1", "n1_brake", "a1", "phi_deg"):
        assert f.values[p] == pytest.approx(getattr(true, p), rel=1e-3, abs=1e-4), p


def test_soil_type_is_unchanged_for_first_order_files():
    s = load_soil("dry_sand")
    assert isinstance(s, Soil) and s.law == "bekker_janosi" and s.side_wall


def test_soil_batch_per_wheel_soils_match_single_soils():
    from rover_slip_env.physics import SoilBatch

    a, b = SOILS["k10_fitted"], SOILS["dry_sand_slip_sinkage_rebound"].replace(side_wall=False)
    labels = np.array([[0, 1, 1], [1, 0, 0]])
    batch = SoilBatch.stack([a, b]).take(labels)
    W = np.full(labels.shape, 15.0)
    r = wong_reece_wheel_forces(batch, R10, B10, W, 0.05, 0.01, 0.07)
    for idx in np.ndindex(labels.shape):
        one = wong_reece_wheel_forces((a, b)[labels[idx]], R10, B10, 15.0, 0.05, 0.01, 0.07)
        assert one.Fl == r.Fl[idx] and one.Ft == r.Ft[idx] and one.sinkage == r.sinkage[idx]


def test_fit_uses_lateral_rows_when_the_table_has_slip_angles(k10, tmp_path):
    """A table with slip angles: its lateral forces enter the fit (K is recovered from them
    alone when the longitudinal force carries no information), and the report draws them."""
    true = load_soil("k10_sand_wong_reece")
    n = 12
    beta = np.linspace(5.0, 60.0, n)
    d = {
        "slip": np.zeros(n),
        "slip_angle_deg": beta,
        "normal_load_N": np.full(n, 20.0),
        "longitudinal_force_std_N": np.ones(n),
        "lateral_force_std_N": np.full(n, 0.1),
    }
    r = wong_reece_single_wheel(true, R10, B10, 20.0, 0.0, beta)
    d["lateral_force_N"] = np.asarray(r.Fl)
    d["longitudinal_force_N"] = np.asarray(r.Ft)
    d["wheel_depth_mm"] = 1e3 * np.asarray(r.sinkage)
    f = fit_soil(d, law="wong_reece", free=["K"], priors=False, base=true.replace(K=0.02))
    assert f.values["K"] == pytest.approx(true.K, rel=1e-4)
    assert f.rmse["lateral_N"] < 1e-4
    from rover_slip_env.tools.validate import _plot_law_fits

    names = _plot_law_fits({"wong_reece": f}, check_wheel_table(d), tmp_path)
    assert "laws_lateral_vs_slip_angle.png" in names and (tmp_path / names[-1]).stat().st_size > 10_000
