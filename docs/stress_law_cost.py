"""Cost of the wheel-soil laws at N = 1024 rovers x 6 wheels (batch 6144), one process.

Run from the repository root: ``python docs/stress_law_cost.py`` (``--repeats 7``).
Measures, interleaved and as medians: a first-order rover step (``RoverSim.step``, IARES on
flat dry sand, dt 0.5 s), the first-order wheel law inside it (``wheel_response`` on the
step's forces, the EDRES inverse; and the forward rig form ``single_wheel``), and the
Wong-Reece forward law ``wong_reece_wheel_forces`` on the same wheels (loads from the step,
rim speed R omega from the wheel rates, hub velocity from the step's slips). The estimated
rover step on the stress law replaces each first-order wheel-law call the step makes (counted:
one per sub-step and per traction-limited re-solve) by one stress-law call at the full batch.

``--coupled`` instead measures the coupled rover model itself (``RoverSim(model="coupled")``,
issue 14b), the same run on both laws: IARES on flat ground on the fitted K10 sand
(``k10_sand_wong_reece``) and on the same soil with ``law = "bekker_janosi"`` (its Bekker
fields on the first-order law), rates 0.5-1 w_max, a warm-started ``RoverSim.step`` (dt 0.5 s),
interleaved medians, at N = 1 and N = ``--rovers``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from rover_slip_env.physics import (
    RoverSim,
    load_rover,
    load_soil,
    single_wheel,
    terrain,
    wheel_response,
    wong_reece_wheel_forces,
)


def _median(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rovers", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--coupled", action="store_true", help="time the coupled model's step on both laws")
    args = ap.parse_args(argv)
    if args.coupled:
        return coupled_cost(args.rovers, args.repeats)
    n = args.rovers
    rover = load_rover("iares")
    soil = load_soil("dry_sand")
    ter = terrain.flat(size=(400.0, 40.0), cell_size=0.1, origin=(-5.0, -20.0))
    sim = RoverSim([rover] * n, ter)
    rng = np.random.default_rng(0)
    state0 = sim.initial_state(y=np.linspace(-15, 15, n))
    rates = rng.uniform(0.2, 1.0, (n, 6)) * rover.max_wheel_rate
    state, info = sim.step(state0, rates, 0.5)  # warm-up (compiles)
    R, b = rover.wheel_radius, rover.wheel_width
    Fn, Ft, Fl = info.Fn, info.Ft, info.Fl
    s = info.slip
    rim = R * rates
    v_t = np.where(s >= 0, rim * (1 - s), rim / (1 + s))
    v_l = -info.lateral_slip * np.maximum(np.abs(rim), np.abs(v_t))
    wong_reece_wheel_forces(soil, R, b, Fn[:1], v_t[:1], v_l[:1], rim[:1])  # compile

    # how many first-order wheel-law calls one rover step makes (sub-steps, traction cascade)
    from rover_slip_env.physics import stepper as _stepper

    calls = {"n": 0}
    _orig = _stepper.wheel_response

    def _counting(*a, **k):
        calls["n"] += 1
        return _orig(*a, **k)

    _stepper.wheel_response = _counting
    sim.step(state0, rates, 0.5)
    _stepper.wheel_response = _orig
    k_calls = calls["n"]

    box = {"s": state0}

    def step():
        box["s"], _ = sim.step(state0, rates, 0.5)

    res = {
        "rovers": n,
        "wheels": 6 * n,
        "substeps": int(info.substeps.max()),
        "wheel_law_calls_per_step": k_calls,
    }
    z_prev = wong_reece_wheel_forces(soil, R, b, Fn, v_t, v_l, rim).sinkage
    # warm start: the previous step's sinkage, loads changed by up to +-5 %
    Fn2 = Fn * rng.uniform(0.95, 1.05, Fn.shape)
    t = {"step": [], "bj_inverse": [], "bj_forward": [], "wr_forward": [], "wr_forward_warm": []}
    for _ in range(args.repeats):  # interleaved, so that machine load hits all alike
        t["step"].append(_median(step, 1))
        t["bj_inverse"].append(_median(lambda: wheel_response(Fn, Ft, Fl, rates, soil, R, b), 1))
        t["bj_forward"].append(_median(lambda: single_wheel(soil, R, b, Fn, s, 0.0), 1))
        t["wr_forward"].append(_median(lambda: wong_reece_wheel_forces(soil, R, b, Fn, v_t, v_l, rim), 1))
        t["wr_forward_warm"].append(
            _median(lambda: wong_reece_wheel_forces(soil, R, b, Fn2, v_t, v_l, rim, sinkage_guess=z_prev), 1)
        )
    med = {k: float(np.median(v)) for k, v in t.items()}
    wr = wong_reece_wheel_forces(soil, R, b, Fn, v_t, v_l, rim)
    res.update({f"{k}_ms": 1e3 * v for k, v in med.items()})
    res["wr_iterations_mean"] = float(wr.iterations[Fn > 0].mean())
    res["wr_converged"] = bool(wr.converged[Fn > 0].all())
    warm = wong_reece_wheel_forces(soil, R, b, Fn2, v_t, v_l, rim, sinkage_guess=z_prev)
    res["wr_warm_iterations_mean"] = float(warm.iterations[Fn > 0].mean())
    res["wr_per_wheel_us"] = 1e6 * med["wr_forward"] / (6 * n)
    res["bj_inverse_per_wheel_us"] = 1e6 * med["bj_inverse"] / (6 * n)
    res["wr_over_bj_inverse"] = med["wr_forward"] / med["bj_inverse"]
    # each first-order wheel-law call of the step replaced by one stress-law call
    est = med["step"] + k_calls * (med["wr_forward"] - med["bj_inverse"])
    res["wheel_law_share_of_step"] = k_calls * med["bj_inverse"] / med["step"]
    res["estimated_step_on_wr_ms"] = 1e3 * est
    res["estimated_step_ratio"] = est / med["step"]
    est_w = med["step"] + k_calls * (med["wr_forward_warm"] - med["bj_inverse"])
    res["estimated_step_ratio_warm_start"] = est_w / med["step"]
    print(json.dumps(res, indent=2))


def coupled_cost(n_max, repeats):
    """Coupled-model step on the stress law vs the first-order law (module docstring)."""
    rover = load_rover("iares")
    wr = load_soil("k10_sand_wong_reece")
    laws = {"wong_reece": wr, "bekker_janosi": wr.replace(law="bekker_janosi")}
    ter = terrain.flat(size=(400.0, 40.0), cell_size=0.1, origin=(-5.0, -20.0))
    res = {}
    for n in sorted({1, n_max}):
        rng = np.random.default_rng(0)
        rates = rng.uniform(0.5, 1.0, (n, 6)) * rover.max_wheel_rate
        sims, states, t = {}, {}, {}
        for law, soil in laws.items():
            sim = RoverSim([rover] * n, ter, soils=soil, model="coupled")
            st = sim.initial_state(y=np.linspace(-15, 15, n))
            st, info = sim.step(st, rates, 0.5)  # warm-up (compiles) and the warm start
            sims[law], states[law], t[law] = sim, st, []
            res[f"N{n}_{law}_newton_iterations_warm_step"] = int(
                sim.step(st, rates, 0.5)[1].newton_iterations.max()
            )
            res[f"N{n}_{law}_traction_limited"] = int(info.traction_limited.sum())
        for _ in range(repeats):  # interleaved
            for law in laws:
                sim, st0 = sims[law], states[law]
                t[law].append(_median(lambda sim=sim, st0=st0, r=rates: sim.step(st0, r, 0.5), 1))
        for law in laws:
            res[f"N{n}_{law}_step_ms"] = 1e3 * float(np.median(t[law]))
        res[f"N{n}_ratio_wong_reece_over_bekker_janosi"] = float(
            np.median(t["wong_reece"]) / np.median(t["bekker_janosi"])
        )
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
