"""EDRES vs the coupled model on flat dry sand (IARES, g = 9.81): forces, slips, twist, torques
and energy per metre for equal rates, a left/right split, a locked middle pair and a turn in place.

    python examples/compare_models.py            # the table (markdown)
    python examples/compare_models.py --timing   # also: cost of a step, N = 1 and N = 1024

Every row is one quasi-static evaluation (``RoverSim.evaluate``) at rest on flat ground;
energy per metre is ``sum |tau_i omega_i| / |V|`` (the env's energy rate over the speed of
G). The Newton statistics come from a 60 s drive of each case (``RoverSim.step``, dt 0.5 s).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rover_slip_env.physics import RoverSim, load_rover
from rover_slip_env.physics import terrain as T

W = 2.0  # rad/s
CASES = {
    "all w": [W] * 6,
    "all 3w / 2": [1.5 * W] * 6,
    "left w, right 0.5 w": [W, 0.5 * W] * 3,
    "middle pair at 0": [W, W, 0.0, 0.0, W, W],
    "turn in place (L w, R -w)": [W, -W] * 3,
}


def _flat():
    return T.flat(size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))


def table(rover) -> str:
    lines = [
        "| model | wheel rates (FL FR ML MR RL RR) | Fn [N] | Ft [N] | Fl [N] | slip | v_x [m/s] | "
        "yaw rate [rad/s] | torque [N m] | energy per metre [J/m] | traction_limited |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for model in ("edres", "coupled"):
        for name, rates in CASES.items():
            sim = RoverSim(rover, _flat(), model=model)
            ev = sim.evaluate(sim.initial_state(), np.array([rates], float))
            f = ev.contacts.forces[0]
            v = np.linalg.norm(ev.twist[0, :2])
            P = np.sum(np.abs(ev.drive.power[0]))
            epm = f"{P / v:.0f}" if v > 1e-3 else "-"

            def fmt(a, d=1):
                return " ".join(f"{x:.{d}f}" for x in a)

            lines.append(
                f"| {model} | {name} | {fmt(f[:, 0])} | {fmt(f[:, 1])} | {fmt(f[:, 2])} | "
                f"{fmt(ev.wheels.slip[0], 3)} | {ev.twist[0, 0]:.4f} | {ev.twist[0, 5]:.4f} | "
                f"{fmt(ev.drive.torque[0], 2)} | {epm} | {bool(ev.traction_limited[0])} |"
            )
    return "\n".join(lines)


def newton_stats(rover, seconds=60.0, dt=0.5):
    its = []
    for rates in CASES.values():
        sim = RoverSim(rover, _flat(), model="coupled")
        st = sim.initial_state(-2.0)
        for _ in range(int(seconds / dt)):
            st, info = sim.step(st, np.array([rates], float), dt)
            its.append(int(info.newton_iterations[0]) / int(info.substeps[0]))
    # random rates on the shipped crater field, 64 rovers
    ter = T.load_terrain("crater_field")
    rng = np.random.default_rng(0)
    N = 64
    sim = RoverSim([rover] * N, ter, model="coupled")
    x0 = ter.extent[0] + rng.uniform(2.0, 10.0, N)
    st = sim.initial_state(x=x0, y=rng.uniform(-2, 2, N), yaw=rng.uniform(-np.pi, np.pi, N))
    rand = []
    for _ in range(20):
        rates = rng.uniform(-1, 1, (N, 6)) * rover.max_wheel_rate
        st, info = sim.step(st, rates, dt)
        rand.extend((info.newton_iterations / info.substeps).tolist())
    return np.array(its), np.array(rand)


def timing(rover, reps=5):
    out = {}
    ter = _flat()
    for N in (1, 1024):
        rng = np.random.default_rng(1)
        rates = np.abs(rng.uniform(0.5, 1.0, (N, 6))) * rover.max_wheel_rate
        for model in ("edres", "coupled"):
            sim = RoverSim([rover] * N, ter, model=model)
            st = sim.initial_state(x=rng.uniform(-1, 0, N))
            st, _ = sim.step(st, rates, 0.5)  # warm-up (and the coupled warm start)
            ts = []
            for _ in range(reps):
                t0 = time.perf_counter()
                st, _ = sim.step(st, rates, 0.5)
                ts.append(time.perf_counter() - t0)
            out[(model, N)] = float(np.median(ts))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rover", default="iares")
    p.add_argument("--timing", action="store_true")
    p.add_argument("--newton", action="store_true")
    a = p.parse_args()
    rover = load_rover(a.rover)
    print(table(rover))
    if a.newton:
        cases, rand = newton_stats(rover)
        print(
            f"\nNewton iterations per evaluation, table cases driven 60 s: median {np.median(cases):.1f}, "
            f"max {cases.max():.1f}; random rates on crater_field (64 rovers x 20 steps): "
            f"median {np.median(rand):.1f}, max {rand.max():.1f}"
        )
    if a.timing:
        t = timing(rover)
        for N in (1, 1024):
            e, c = t[("edres", N)], t[("coupled", N)]
            print(
                f"N = {N}: EDRES step {e * 1e3:.1f} ms, coupled step {c * 1e3:.1f} ms "
                f"(ratio {c / e:.2f}; per rover-step {e / N * 1e6:.0f} / {c / N * 1e6:.0f} us)"
            )


if __name__ == "__main__":
    main()
