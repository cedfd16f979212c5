"""Scenes shared by the compiled-stepper tests (tests/test_kernel_step.py): sims on every
shipped terrain, rover and soil, plus flat ground, slopes and step edges, each with a batch
of poses and wheel rates chosen to reach lift-off, saturation and traction limits."""

from __future__ import annotations

import zlib

import numpy as np

from rover_slip_env.physics import (
    RoverSim,
    available_rovers,
    available_soils,
    load_rover,
    load_soil,
    load_terrain,
)
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.terrain import available_terrains

ROVERS = {name: load_rover(name) for name in available_rovers()}


def _rates(rng, N, wmax):
    """Random wheel rates in [-wmax, wmax], with some rows all equal (driving, braking) and
    some wheels locked (0), which slide when saturated."""
    om = rng.uniform(-1.0, 1.0, (N, 6)) * wmax
    om[0::4] = wmax  # full forward
    om[1::4, :3] = 0.0  # left side locked
    om[2::8] = -0.5 * wmax
    return om


def _poses(rng, ter, N, margin=1.2, x=None):
    x0, y0 = ter.origin
    ny, nx = ter.heights.shape
    lx, ly = (nx - 1) * ter.cell_size, (ny - 1) * ter.cell_size
    xs = rng.uniform(x0 + margin, x0 + lx - margin, N) if x is None else np.asarray(x, float)
    ys = rng.uniform(y0 + margin, y0 + ly - margin, N)
    yaw = rng.uniform(-np.pi, np.pi, N)
    return xs, ys, yaw


def scenes(seed=0, n=12, which=None):
    """(name, sim, state, wheel_rates) for each scene; ``which``: a subset of names."""
    rng = np.random.default_rng(seed)
    out = []

    def add(name, sim, state, om):
        if which is None or name in which:
            out.append((name, sim, state, om))

    iares = ROVERS["iares"]
    # the shipped terrains, IARES (terrains shipped after these scenes were drawn come last, each
    # from its own generator, so that adding one moves none of the other scenes' random poses)
    late = ("mixed_soil_v1",)
    for tname in [t for t in available_terrains() if t not in late]:
        ter = load_terrain(tname)
        sim = RoverSim([iares] * n, ter)
        add(
            f"terrain:{tname}",
            sim,
            sim.initial_state(*_poses(rng, ter, n)),
            _rates(rng, n, iares.max_wheel_rate),
        )
    # every rover on flat ground, a 15 deg slope, a cross slope and a 0.1 m step edge
    step = T.step(0.1, 10.0, size=(20.0, 6.0), origin=(0.0, -3.0))
    gens = {
        "flat": T.flat(),
        "slope15": T.slope(15.0),
        "cross20": T.slope(20.0, 90.0),
        "step": step,
        "drop": T.step(-0.4, 10.0, size=(20.0, 6.0), origin=(0.0, -3.0)),  # wheels hang, lift off
    }
    for rname, rov in ROVERS.items():
        for gname, ter in gens.items():
            sim = RoverSim([rov] * n, ter)
            if gname in ("step", "drop"):
                # hubs at and around the edge (x = 10 m), heading at it, across it, away
                xs = 10.0 + rng.uniform(-0.8, 0.8, n)
                _, ys, yaw = _poses(rng, ter, n)
                yaw[: n // 2] = rng.normal(0.0, 0.3, n // 2)
            else:
                xs, ys, yaw = _poses(rng, ter, n)
            add(f"{gname}:{rname}", sim, sim.initial_state(xs, ys, yaw), _rates(rng, n, rov.max_wheel_rate))
    for tname in late:
        ter = load_terrain(tname)
        sim = RoverSim([iares] * n, ter)
        g = np.random.default_rng([seed, zlib.crc32(tname.encode())])
        st = sim.initial_state(*_poses(g, ter, n))
        add(f"terrain:{tname}", sim, st, _rates(g, n, iares.max_wheel_rate))
    # every shipped soil, mixed within one batch, on crater_field (IARES)
    soils = [load_soil(s) for s in available_soils()]
    ter = load_terrain("crater_field")
    N = max(n, len(soils))
    sim = RoverSim([iares] * N, ter, soils=[soils[i % len(soils)] for i in range(N)])
    add(
        "soils:crater_field",
        sim,
        sim.initial_state(*_poses(rng, ter, N)),
        _rates(rng, N, iares.max_wheel_rate),
    )
    return out
