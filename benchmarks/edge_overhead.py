"""Overhead of edge refinement on planar ground: one edge look-up against one RoverSim step.

IARES on flat dry sand (no DEM edge), full wheel rate, dt 0.5 s. A step makes about
1 + 3 x sub-steps edge look-ups (the sub-step plan, two contact searches per placement).

    PYTHONPATH=. python benchmarks/edge_overhead.py
"""

import time

import numpy as np

from rover_slip_env.physics import RoverSim, load_rover, load_soil
from rover_slip_env.physics import terrain as T


def main():
    rover = load_rover("iares")
    ter = T.flat(size=(40.0, 10.0), cell_size=0.05, origin=(-5.0, -5.0))
    for N in (1, 256):
        sim = RoverSim([rover] * N, ter, soils=load_soil("dry_sand"))
        st = sim.initial_state()
        rates = np.full((N, 6), rover.max_wheel_rate)
        st, info = sim.step(st, rates, 0.5)
        n = 5 if N > 1 else 20
        t0 = time.perf_counter()
        for _ in range(n):
            st, info = sim.step(st, rates, 0.5)
        t_step = (time.perf_counter() - t0) / n
        hubs, k, R = info.placement.hubs[..., :2], sim.terrain_index, sim.rover.radius
        t0 = time.perf_counter()
        for _ in range(2000):
            sim._near_edge(k, hubs, R)
        t_near = (time.perf_counter() - t0) / 2000
        sub = int(info.substeps.max())
        calls = 1 + 3 * sub
        print(
            f"N={N}: step {1e3 * t_step:.1f} ms ({sub} sub-steps), one edge look-up {1e6 * t_near:.1f} us, "
            f"~{calls} per step = {100 * calls * t_near / t_step:.2f} % of the step"
        )


if __name__ == "__main__":
    main()
