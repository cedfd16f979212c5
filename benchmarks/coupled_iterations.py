"""Newton (Levenberg-Marquardt) iterations of the coupled model's solver (``-v1``) per
evaluation, under commands that change by a chosen fraction each step (issue 13).

The solver's cost is its iterations times ~12 us; this counts them on the numpy reference
(the compiled step takes the same iterations: ``tests/test_kernel_coupled.py`` holds the
counts equal), separately for a step's first evaluation (a new command) and its sub-steps
(the same command), with the rest start on and off::

    python benchmarks/coupled_iterations.py
    python benchmarks/coupled_iterations.py --env RoverSlip/SlopeClimb-v1 --change 0.2 --steps 40

``--change 1`` draws a new uniform command in [-1, 1] x the rate limit every step (random
actions); ``--change f`` moves the command by ``f`` of the way to a new draw.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np


def count(env_id: str, n: int, steps: int, change: float, seed: int, rest: bool) -> dict:
    import gymnasium as gym

    import rover_slip_env  # noqa: F401  (registers the ids)
    import rover_slip_env.physics.stepper as stepper
    from rover_slip_env.physics import RoverSim

    env = gym.make(env_id)
    env.reset(seed=seed)
    src = env.unwrapped.core.sim
    soil = src.soil_overrides([0])[0] or src.world.soils[0]
    sim = RoverSim([src.rover.rovers[0]] * n, src.world.terrains[0], soils=[soil] * n,
                   model="coupled", dig_in=src.dig_in)  # fmt: skip
    first, later, flag = [], [], {"first": False}
    solve = stepper.solve_coupled

    def counted(*a, **k):
        if not rest:
            k["rest_start"] = None
        sol = solve(*a, **k)
        (first if flag["first"] else later).append(sol.iterations)
        flag["first"] = False
        return sol

    stepper.solve_coupled = counted
    try:
        rng = np.random.default_rng(seed)
        wmax = sim.rover.max_wheel_rate[:, None]
        st = sim.initial_state(x=np.full(n, 3.0))
        w = rng.uniform(-1, 1, (n, 6)) * wmax
        for _ in range(steps):
            w = (1 - change) * w + change * rng.uniform(-1, 1, (n, 6)) * wmax
            flag["first"] = True
            st, _ = sim.step(st, w, env.unwrapped.core.dt)
    finally:
        stepper.solve_coupled = solve
    f = np.concatenate(first[1:])  # (the first step's first evaluation is a cold start)
    s = np.concatenate(later) if later else np.zeros(0)
    return {
        "first_mean": float(f.mean()),
        "first_p90": float(np.percentile(f, 90)),
        "first_max": int(f.max()),
        "substep_mean": float(s.mean()) if len(s) else float("nan"),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="RoverSlip/FlatTraction-v1", help="a -v1 id (rover, terrain, soil, dt)")
    p.add_argument("--rovers", type=int, default=32)
    p.add_argument("--steps", type=int, default=25)
    p.add_argument("--change", type=float, default=1.0, help="step-to-step move to a new command")
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args(argv)
    if not 0 <= a.change <= 1:
        p.error(f"--change = {a.change}: must be in [0, 1]")
    warnings.simplefilter("ignore", DeprecationWarning)
    print("| start | first evaluation: mean / p90 / max | sub-steps: mean |")
    print("|---|---|---|")
    for rest in (False, True):
        r = count(a.env, a.rovers, a.steps, a.change, a.seed, rest)
        name = "warm twist or rest (the solver's rule)" if rest else "warm twist only"
        first = f"{r['first_mean']:.2f} / {r['first_p90']:.0f} / {r['first_max']}"
        print(f"| {name} | {first} | {r['substep_mean']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
