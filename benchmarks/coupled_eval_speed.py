"""Per-row time of the coupled model's evaluation: numpy (RoverSim._evaluate_coupled at a given
placement) against the compiled kernel (kernel.coupled.coupled_eval_rows), one thread.

Each evaluation warm-starts from the solution of the other of two poses 2 cm apart (as a
sub-step does), so the Newton work is that of a step, not of a repeated identical call.
Cold evaluations (EDRES start) are timed separately. The first-compile time is measured in
a subprocess with an empty numba cache.

    NUMBA_NUM_THREADS=1 python benchmarks/coupled_eval_speed.py [--repeat 20] [--compile]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from rover_slip_env.physics import RoverSim, load_rover
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.kernel import layout as L
from rover_slip_env.physics.kernel.coupled import coupled_eval_rows, make_scratch
from rover_slip_env.physics.terrain import load_terrain


def _cases():
    grid = dict(size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))
    return {
        "flat": (T.flat(**grid), (0.0, 0.0)),
        "slope 6 deg": (T.slope(6.0, 30.0, **grid), (0.0, 0.0)),
        "crater_field": (load_terrain("crater_field"), (-6.0, 0.5)),
    }


def _timeit(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def bench(name, ter, xy, n, repeat):
    rng = np.random.default_rng(0)
    rover = load_rover("iares")
    sim = RoverSim([rover] * n, ter, model="coupled")
    x = xy[0] + rng.uniform(-0.3, 0.3, n)
    y = xy[1] + rng.uniform(-0.3, 0.3, n)
    yaw = rng.uniform(-np.pi, np.pi, n)
    om = np.ascontiguousarray(rng.uniform(1.0, 3.0, (n, 6)))
    sts = [sim.initial_state(x=x + d, y=y, yaw=yaw) for d in (0.0, 0.02)]
    pls = [sim.place(s) for s in sts]
    idx = np.arange(n)
    # numpy, warm (alternating poses)
    sim._evaluate_coupled(sts[0], om, idx, pl=pls[0])
    k = [0]

    def np_warm():
        k[0] ^= 1
        sim._evaluate_coupled(sts[k[0]], om, idx, pl=pls[k[0]])

    t_np = _timeit(np_warm, repeat) / n

    def np_cold():
        sim._warm_ok[:] = False
        sim._evaluate_coupled(sts[0], om, idx, pl=pls[0])

    t_np_cold = _timeit(np_cold, max(3, repeat // 4)) / n
    # compiled
    rov, opt, soils = L.pack_rovers(sim), L.pack_options(sim).reshape(1), L.pack_soils(sim.soils)
    prs = [L.placement_to_records(p) for p in pls]
    recs = L.state_records(sts[0], sim)
    recs["warm_ok"] = False
    ed = sim._evaluate_edres(sts[0], om, idx, pls[0])
    eds = np.zeros(n, L.EVAL_DTYPE)
    eds["twist"], eds["forces"] = ed.twist, ed.contacts.forces
    outs = np.zeros(n, L.EVAL_DTYPE)
    codes = np.zeros(n, np.int64)
    ctx, its = make_scratch()
    coupled_eval_rows(rov, opt, soils, prs[0], recs, om, eds, outs, codes, ctx, its)
    iters = []

    def k_warm():
        k[0] ^= 1
        coupled_eval_rows(rov, opt, soils, prs[k[0]], recs, om, eds, outs, codes, ctx, its)
        iters.append(outs["newton_iterations"].mean())

    t_k = _timeit(k_warm, repeat) / n

    def k_cold():
        recs["warm_ok"] = False
        coupled_eval_rows(rov, opt, soils, prs[0], recs, om, eds, outs, codes, ctx, its)

    t_k_cold = _timeit(k_cold, max(3, repeat // 4)) / n
    print(
        f"{name:14s} N={n:3d}  numpy warm {t_np * 1e6:9.1f} us/row  cold {t_np_cold * 1e6:9.1f}"
        f" | compiled warm {t_k * 1e6:7.1f} us/row  cold {t_k_cold * 1e6:7.1f}"
        f" | speed-up warm {t_np / t_k:6.1f}x  cold {t_np_cold / t_k_cold:6.1f}x"
        f" | Newton iterations per warm row {np.mean(iters):.1f}"
    )


def compile_time():
    """Import + first call with an empty numba cache (a fresh process)."""
    code = (
        "import time; t0 = time.perf_counter();"
        "import numpy as np;"
        "from rover_slip_env.physics.kernel import coupled as K;"
        "from rover_slip_env.physics.kernel import layout as L;"
        "from rover_slip_env.physics import RoverSim, load_rover;"
        "from rover_slip_env.physics import terrain as T;"
        "sim = RoverSim(load_rover('iares'), T.flat(size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0)),"
        " model='coupled'); st = sim.initial_state(); pl = sim.place(st);"
        "t1 = time.perf_counter();"
        "K.coupled_eval_rows(L.pack_rovers(sim), L.pack_options(sim).reshape(1), L.pack_soils(sim.soils),"
        " L.placement_to_records(pl), L.state_records(st, sim), np.full((1, 6), 2.0),"
        " np.zeros(1, L.EVAL_DTYPE),"
        " np.zeros(1, L.EVAL_DTYPE), np.zeros(1, np.int64), *K.make_scratch());"
        "print(f'{time.perf_counter() - t1:.2f}')"
    )
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        t_first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        t_cached = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    print(f"first call, empty cache: {t_first.stdout.strip()} s; next process, cache warm: "
          f"{t_cached.stdout.strip()} s {t_first.stderr[-300:]}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--compile", action="store_true", help="also measure the first-compile time")
    a = ap.parse_args(argv)
    for name, (ter, xy) in _cases().items():
        for n in (1, 64):
            bench(name, ter, xy, n, a.repeat)
    if a.compile:
        compile_time()


if __name__ == "__main__":
    main()
