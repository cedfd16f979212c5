"""Raw ``RoverSim.step`` speed, numpy vs the compiled backend (issue 13), and numba start-up.

Rover-steps per second (``N`` rovers x steps / wall time) of ``RoverSim.step`` alone (no env
layer), IARES at dt = 0.5 s (the envs' step) with random wheel rates, on flat ground
(``terrain.flat()``, 20 m x 8 m) and on ``crater_field``; numpy and ``backend="numba"`` at
``--threads`` numba threads (``numba.set_num_threads``; numpy does not use them). Each figure
is the median of ``--repeats`` timed blocks of at least ``--target-s`` seconds (numpy at large
N: at least one step per block).

``--startup`` also measures, in fresh interpreters with an empty ``NUMBA_CACHE_DIR``: the first
run's compile time (import + sim + first compiled step, minus the same with a warm cache) and
the warm-cache start (import + sim + first step).

Run from a checkout root: ``python benchmarks/stepper_speed.py [--sizes 1,64,1024]
[--threads 1,2] [--startup]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

# the checkout this script lies in, before an installed copy
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _sims(terrain_name: str, n: int, seed: int = 0):
    from rover_slip_env.physics import RoverSim, load_rover, load_terrain
    from rover_slip_env.physics import terrain as T

    ter = T.flat() if terrain_name == "flat" else load_terrain(terrain_name)
    rov = load_rover("iares")
    rng = np.random.default_rng(seed)
    x0, y0 = ter.origin
    ny, nx = ter.heights.shape
    lx, ly = (nx - 1) * ter.cell_size, (ny - 1) * ter.cell_size
    x = rng.uniform(x0 + 2.0, x0 + lx - 6.0, n)
    y = rng.uniform(y0 + 1.5, y0 + ly - 1.5, n)
    yaw = rng.normal(0.0, 0.3, n)
    acts = [rng.uniform(-1.0, 1.0, (n, 6)) * rov.max_wheel_rate for _ in range(CYCLE)]
    out = {}
    for backend in ("numpy", "numba"):
        sim = RoverSim([rov] * n, ter, backend=backend)
        out[backend] = (sim, sim.initial_state(x, y, yaw))
    return out, acts


#: steps after which the rovers go back to their start poses (random rates: they wander little)
CYCLE = 32


def _rate(sim, st0, acts, n, target_s, repeats):
    sim.step(st0, acts[0], 0.5)  # warm (compile, caches)
    rates = []
    for _ in range(repeats):
        k = 0
        st = st0
        t0 = time.perf_counter()
        while True:
            if k % CYCLE == 0:
                st = st0  # back to the start poses (the rovers stay on the map)
            st, _ = sim.step(st, acts[k % CYCLE], 0.5)
            k += 1
            el = time.perf_counter() - t0
            if el >= target_s:
                break
        rates.append(n * k / el)
    return statistics.median(rates), min(rates), max(rates)


_STARTUP = """
import time
t0 = time.perf_counter()
import numpy as np
from rover_slip_env.physics import RoverSim, load_rover
from rover_slip_env.physics import terrain as T
sim = RoverSim(load_rover("iares"), T.flat(), backend="numba")
sim.step(sim.initial_state(5.0, 0.0, 0.0), np.full((1, 6), 2.0), 0.5)
print(time.perf_counter() - t0)
"""


def startup():
    """(first run [s], warm cache [s]) of import + sim + first compiled step, fresh processes."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)

        def run():
            root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
            out = subprocess.run(
                [sys.executable, "-c", _STARTUP], env=env, capture_output=True, text=True, cwd=root
            )
            if out.returncode:
                raise RuntimeError(out.stderr)
            return float(out.stdout.strip().splitlines()[-1])

        cold = run()
        warm = [run() for _ in range(3)]
    return cold, statistics.median(warm)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,64,1024")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--terrains", default="flat,crater_field")
    ap.add_argument("--target-s", type=float, default=1.0, help="seconds per timed block")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--startup", action="store_true", help="also the compile and warm start-up times")
    a = ap.parse_args(argv)
    import numba as nb

    threads = [int(t) for t in a.threads.split(",")]
    print("| terrain | N | numpy rover-steps/s | numba threads | numba rover-steps/s (min..max) | speed-up |")
    print("|---|---|---|---|---|---|")
    for tname in a.terrains.split(","):
        for n in (int(s) for s in a.sizes.split(",")):
            sims, acts = _sims(tname, n)
            sim, st = sims["numpy"]
            rn = _rate(sim, st, acts, n, a.target_s, a.repeats)
            for th in threads:
                nb.set_num_threads(th)
                sim, st = sims["numba"]
                rk = _rate(sim, st, acts, n, a.target_s, a.repeats)
                print(
                    f"| {tname} | {n} | {rn[0]:,.0f} | {th} | {rk[0]:,.0f} ({rk[1]:,.0f}..{rk[2]:,.0f})"
                    f" | {rk[0] / rn[0]:.1f}x |",
                    flush=True,
                )
    if a.startup:
        cold, warm = startup()
        print(
            f"first run (empty numba cache): import + sim + first step {cold:.1f} s; warm cache {warm:.2f} s;"
            f" compile time ~{cold - warm:.1f} s"
        )


if __name__ == "__main__":
    main()
