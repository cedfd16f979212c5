"""Per-row cost of the compiled placement: general search vs the exact planar fast path.

    NUMBA_NUM_THREADS=1 python -m rover_slip_env.tools.bench_placement

For each terrain, 64 seeded random IARES poses; for each pose one compiled loop of ``CALLS``
``place_row`` calls (the same row, so no Python in the timed path) timed with
``time.perf_counter`` (and ``time.process_time``, the CPU time, less sensitive to other load
on a shared machine); the table gives the median per call over poses and ``REPS`` repeats.
``numpy`` is ``RoverSim.place`` on all 64 rows at once, per row (median of 5). ``planar
hubs`` is the fraction of hub placements (last pass) that took the fast path.
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np

from rover_slip_env.physics import RoverSim, load_rover, load_terrain, terrain
from rover_slip_env.physics.kernel.layout import PLACEMENT_DTYPE, pack_options, pack_rovers, pack_soils
from rover_slip_env.physics.kernel.placement import place_row, placement_scratch
from rover_slip_env.physics.kernel.terrain import CompiledTerrain

N, CALLS, REPS = 64, 200, 3


@nb.njit
def _loop(M, T, rov, opts, soils, pose, dig, out, scr):
    for _ in range(M):
        place_row(T, rov, opts, soils, pose, dig, out, scr)
    return scr.plane.sum()


def _time(T, rov, opts, soils, poses, dig, out, scr):
    wall, cpu, planar = [], [], 0
    for i in range(len(poses)):
        _loop(1, T, rov[0], opts[0], soils, poses[i], dig, out[0], scr[0])
        for _ in range(REPS):
            w, c = time.perf_counter(), time.process_time()
            planar_i = _loop(CALLS, T, rov[0], opts[0], soils, poses[i], dig, out[0], scr[0])
            wall.append((time.perf_counter() - w) / CALLS)
            cpu.append((time.process_time() - c) / CALLS)
        planar += planar_i
    return np.median(wall) * 1e6, np.median(cpu) * 1e6, planar / (6 * len(poses))


def main() -> None:
    rng = np.random.default_rng(0)
    cases = {
        "flat": terrain.flat(size=(14.0, 6.0), cell_size=0.05),
        "slope 15 deg @ 30 deg": terrain.slope(15.0, 30.0, size=(14.0, 6.0), cell_size=0.05),
        "slope_ramp": load_terrain("slope_ramp"),
        "crater_field": load_terrain("crater_field"),
        "step_field": load_terrain("step_field"),
    }
    print(f"{'terrain':22s} {'general us':>11s} {'(cpu)':>7s} {'planar us':>10s} {'(cpu)':>7s} "
          f"{'planar hubs':>12s} {'numpy us/row':>13s}")
    for name, ter in cases.items():
        sim = RoverSim([load_rover("iares")] * N, ter)
        x0, x1, y0, y1 = ter.extent
        poses = np.stack([rng.uniform(x0 + 1.5, x1 - 1.5, N), rng.uniform(y0 + 1.5, y1 - 1.5, N),
                          rng.uniform(-np.pi, np.pi, N)], -1)
        rov, opts, soils = pack_rovers(sim), pack_options(sim).reshape(1), pack_soils(sim.soils)
        scr, out, dig = placement_scratch(1), np.zeros(1, PLACEMENT_DTYPE), np.zeros(6)
        g = _time(CompiledTerrain.from_sim(sim, planar=False), rov, opts, soils, poses, dig, out, scr)
        p = _time(CompiledTerrain.from_sim(sim), rov, opts, soils, poses, dig, out, scr)
        st = sim.initial_state(x=poses[:, 0], y=poses[:, 1], yaw=poses[:, 2])
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            sim.place(st)
            ts.append(time.perf_counter() - t0)
        print(f"{name:22s} {g[0]:11.2f} {g[1]:7.2f} {p[0]:10.2f} {p[1]:7.2f} {p[2]:12.2f} "
              f"{np.median(ts) / N * 1e6:13.1f}")


if __name__ == "__main__":
    main()
