"""Figures of the coupled model's sinkage state (docs/coupled-model.md, "Sinkage as state").

Run from the repository root: ``python docs/sinkage_state.py`` (everything) or with one or
more of ``--fit`` (the dig-in fit, parameters +- 1 sigma, RMS, n), ``--plot`` (writes
``docs/img/dig_in_fit.png``; needs matplotlib), ``--spin`` (each default rover spinning in
place, 15 deg of dry sand, full rate, 30 s, open loop and with a rate cut at slip > 0.6),
``--settle`` (each default rover on flat dry sand at full rate: slip and sinkage after 10 s and
their change over the next 5 s), ``--kappa`` (per default rover, the largest compaction
fraction for which flat dry sand at full rate still has an equilibrium; single wheel at the
nominal load), ``--cost`` (median ``RoverSim.step`` time, coupled model, IARES on flat dry
sand at full rate, N = 1 and 256; ``--static`` runs the same with the dig-in switched off,
``drive_coeff = 0``, for a before/after on one machine).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rover_slip_env.physics import RoverSim, load_rover, load_soil, terrain
from rover_slip_env.physics.fit import read_wheel_csv
from rover_slip_env.physics.sinkage_state import DEFAULT_DIG_IN, dig_in_target, fit_dig_in

ROOT = Path(__file__).resolve().parents[1]
ROVERS = ("iares", "exomars", "exomader")
SAND = load_soil("dry_sand")


def fit():
    f = fit_dig_in()
    d, b, c = f.drive, f.brake, f.compaction
    print(
        f"driving (0 < s <= 0.9 and |s| < 0.01, n = {d['n']}): e*/R = a s^p, "
        f"a = {d['coeff']:.4f} +- {d['coeff_std']:.4f}, p = {d['exponent']:.3f} +- {d['exponent_std']:.3f}, "
        f"datum {d['datum_mm']:.2f} +- {d['datum_std']:.2f} mm, RMS {d['rms_mm']:.2f} mm"
    )
    print(
        f"braking (s < -0.01 and |s| < 0.01, n = {b['n']}): a_b = {b['coeff']:.4f} +- {b['coeff_std']:.4f}, "
        f"p_b = {b['exponent']:.3f} +- {b['exponent_std']:.3f}, RMS {b['rms_mm']:.2f} mm; cap "
        f"{DEFAULT_DIG_IN.brake_cap} R reached at |s| = "
        f"{(DEFAULT_DIG_IN.brake_cap / b['coeff']) ** (1 / b['exponent']):.2f}"
    )
    print(
        f"compaction fraction (driving drawbar pulls, n = {c['n']}): "
        f"kappa = {c['kappa']:.4f} +- {c['std']:.4f}, "
        f"RMS {c['rms_N']:.2f} N (kappa = 0: {c['rms_N_kappa0']:.2f} N, kappa = 1: {c['rms_N_kappa1']:.1f} N)"
    )
    return f


def plot(f):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = read_wheel_csv(ROOT / "configs" / "data" / "k10_smooth_wheel.csv")
    s, depth = d["slip"], d["wheel_depth_mm"]
    R = 58.0
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(s, (depth - f.drive["datum_mm"]) / R, "ko", ms=4, label="K10 wheel depth - fitted datum")
    sd = np.linspace(0, 1, 200)
    ax.plot(
        sd,
        f.params.drive_coeff * sd**f.params.drive_exponent,
        "C0-",
        label=f"driving: {f.params.drive_coeff:.3f} s^{f.params.drive_exponent:.2f}",
    )
    sb = np.linspace(-1, 0, 200)
    e, cap = dig_in_target(sb, 1.0, f.params)
    raw = f.params.brake_coeff * (-sb) ** f.params.brake_exponent
    lab = f"braking fit: {f.params.brake_coeff:.3f} |s|^{f.params.brake_exponent:.2f}"
    ax.plot(sb, raw, "C1--", label=lab)
    ax.plot(sb, e, "C1-", label=f"braking law, capped at {f.params.brake_cap} R (flagged)")
    ax.set_xlabel("longitudinal slip s")
    ax.set_ylabel("dig-in / R")
    ax.set_title("Dig-in against slip, K10 smooth wheel (R = 58 mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    out = ROOT / "docs" / "img" / "dig_in_fit.png"
    out.parent.mkdir(exist_ok=True)
    tmp = out.with_suffix(".tmp.png")
    fig.tight_layout()
    fig.savefig(tmp, dpi=110)
    tmp.replace(out)
    print(f"wrote {out.relative_to(ROOT)}")


def _slope_run(rover, controlled, seconds=30.0, dt=0.5):
    ter = terrain.slope(15.0, 0.0, size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))
    sim = RoverSim(rover, ter, model="coupled")
    st = sim.initial_state()
    z0 = float(np.max(sim.evaluate(st, np.zeros((1, 6))).wheels.sinkage[0]))
    w = 0.1 * rover.max_wheel_rate if controlled else rover.max_wheel_rate
    info, zmax = None, [z0]
    for _ in range(int(seconds / dt)):
        if controlled and info is not None:
            w = w * 0.5 if np.mean(info.slip[0]) > 0.6 else min(1.25 * w, rover.max_wheel_rate)
        st, info = sim.step(st, np.full((1, 6), w), dt)
        zmax.append(float(np.max(info.sinkage[0])))
    return np.array(zmax), st


def spin():
    for name in ROVERS:
        r = load_rover(name)
        for ctl in (False, True):
            z, st = _slope_run(r, ctl)
            mono = bool(np.all(np.diff(z) >= -1e-12))
            print(
                f"{name:9s} {'rate cut' if ctl else 'open loop'}: largest sinkage {1e3 * z[0]:.1f} -> "
                f"{1e3 * z[-1]:.1f} mm (+{1e3 * (z[-1] - z[0]):.1f}, monotonic {mono}), dig-in "
                f"{1e3 * st.dig_in[0].max():.1f} mm = {st.dig_in[0].max() / r.wheel_radius:.3f} R, "
                f"x {st.pose[0, 0]:.4f} m"
            )


def settle():
    ter = terrain.flat(size=(20.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))
    for name in ROVERS:
        r = load_rover(name)
        out = {}
        for lab, law in (("dig-in", DEFAULT_DIG_IN), ("static", replace(DEFAULT_DIG_IN, drive_coeff=0.0))):
            sim = RoverSim(r, ter, model="coupled", soils=SAND, dig_in=law)
            st = sim.initial_state(x=-3.0)
            h = []
            for _ in range(30):
                st, info = sim.step(st, np.full((1, 6), r.max_wheel_rate), 0.5)
                h.append((info.slip[0].copy(), info.sinkage[0].copy(), info.twist[0, 0]))
            sl = np.array([x[0] for x in h])
            sk = np.array([x[1] for x in h])
            out[lab] = (sl, sk, h[-1][2], st)
        sl, sk, v, st = out["dig-in"]
        sl0, sk0, v0, _ = out["static"]
        print(
            f"{name:9s} settled: slip {sl[-1].mean():.4f} (static law {sl0[-1].mean():.4f}), sinkage "
            f"{1e3 * sk[-1].mean():.2f} mm (static {1e3 * sk0[-1].mean():.2f}), dig-in "
            f"{1e3 * st.dig_in[0].mean():.2f} mm = {st.dig_in[0].mean() / r.wheel_radius:.3f} R, speed "
            f"{v:.4f} m/s (static {v0:.4f}); change over 10-15 s: slip {np.ptp(sl[20:], 0).max():.1e}, "
            f"sinkage {np.ptp(sk[20:], 0).max():.1e} m"
        )


def kappa():
    from scipy.optimize import brentq

    from rover_slip_env.physics.wheel_soil import compaction_resistance, shear_force, sinkage

    for name in ROVERS:
        r = load_rover(name)
        R, b, Fn = r.wheel_radius, r.wheel_width, r.mass * 9.81 / 6
        zs = float(sinkage(Fn, SAND, R, b))

        def has_root(k, R=R, b=b, Fn=Fn, zs=zs):
            s = np.linspace(1e-4, 1.0, 2000)
            e, _ = dig_in_target(s, R)
            g = shear_force(s, 0.0, Fn, SAND, R, b) - compaction_resistance(zs + k * e, SAND, R, b)
            return bool(np.any(g > 0))

        kmax = brentq(lambda k: 0.5 - has_root(k), 0.0, 1.0, xtol=1e-4) if not has_root(1.0) else 1.0
        print(
            f"{name:9s} flat dry sand, nominal load: equilibrium up to kappa = {kmax:.3f} (shipped "
            f"{DEFAULT_DIG_IN.compaction_fraction:.4f})"
        )


def cost(static=False, repeats=7):
    r = load_rover("iares")
    ter = terrain.flat(size=(40.0, 40.0), cell_size=0.1, origin=(-20.0, -20.0))
    law = replace(DEFAULT_DIG_IN, drive_coeff=0.0) if static else DEFAULT_DIG_IN
    for N in (1, 256):
        sim = RoverSim([r] * N, ter, model="coupled", soils=SAND, dig_in=law)
        st = sim.initial_state(x=-15.0, y=np.linspace(-15, 15, N))
        w = np.full((N, 6), r.max_wheel_rate)
        for phase in ("steps 2-8", "steps 30-36"):
            for _ in range(2 if phase == "steps 2-8" else 21):
                st, _ = sim.step(st, w, 0.5)
            ts = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                st, info = sim.step(st, w, 0.5)
                ts.append(time.perf_counter() - t0)
            lab = "static" if static else "dig-in"
            print(
                f"{lab} N = {N:3d} {phase}: median {1e3 * np.median(ts):.1f} ms, "
                f"Newton iterations {int(info.newton_iterations.mean())}/rover on the last step"
            )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for k in ("fit", "plot", "spin", "settle", "kappa", "cost", "static"):
        ap.add_argument(f"--{k}", action="store_true")
    a = ap.parse_args()
    every = not any(vars(a).values())
    if every or a.fit or a.plot:
        f = fit()
        if every or a.plot:
            plot(f)
    if every or a.kappa:
        kappa()
    if every or a.spin:
        spin()
    if every or a.settle:
        settle()
    if every or a.cost or a.static:
        cost(static=a.static)


if __name__ == "__main__":
    main()
