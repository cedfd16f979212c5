"""The compiled step on level ground with and without the EDRES sub-step reuse (issue 13).

1,024 IARES rovers on a flat 40 m x 40 m dry-sand plane, each turning (left side at 80 % of the
right side's rate), stepped in place (:class:`rover_slip_env.physics.kernel.sim.InPlaceStepper`,
the envs' path) for dt = 0.5 s: median microseconds per row-step over 5 steps with the reuse on
(the default: the first evaluation reused and the placement moved rigidly, docs/physics.md
section 1) and off (every sub-step placed and evaluated). Run with ``NUMBA_NUM_THREADS=1`` for
one thread::

    NUMBA_NUM_THREADS=1 python benchmarks/substep_reuse_speed.py
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rover_slip_env.physics import RoverSim, load_rover
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.kernel.layout import placement_to_records
from rover_slip_env.physics.kernel.sim import InPlaceStepper


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1024)
    p.add_argument("--steps", type=int, default=5)
    a = p.parse_args()
    rover = load_rover("iares")
    ter = T.flat(size=(40.0, 40.0), origin=(-20.0, -20.0))
    for reuse in (True, False):
        rng = np.random.default_rng(0)
        sim = RoverSim([rover] * a.n, ter, backend="numba")
        sim._substep_reuse = reuse  # private switch of the reuse (kernel.layout OPTIONS substep_reuse)
        sim._repack()
        st = sim.initial_state(rng.uniform(-5, 5, a.n), rng.uniform(-5, 5, a.n), rng.uniform(-3, 3, a.n))
        ip = InPlaceStepper(sim._compiled, st, placement_to_records(sim.place(st)))
        om = np.full((a.n, 6), 0.8 * rover.max_wheel_rate)
        om[:, :3] *= 0.8
        ip.step(om, 0.5)  # compile / warm
        ts = []
        for _ in range(a.steps):
            t = time.perf_counter()
            ip.step(om, 0.5)
            ts.append(time.perf_counter() - t)
        print(f"reuse {'on ' if reuse else 'off'}: {np.median(ts) / a.n * 1e6:.1f} us per row-step "
              f"({ip.substeps.mean():.1f} sub-steps per step)")  # fmt: skip


if __name__ == "__main__":
    main()
