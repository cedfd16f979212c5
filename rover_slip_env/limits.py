"""Traversability limits of a rover per soil: critical slope and blocking step height.

``rover-slip limits`` drives the rover straight, wheels at their rate limit, up uniform
slopes and against single steps, every (soil, angle) or (soil, height) case a rover of one
batched :class:`~rover_slip_env.physics.RoverSim`, and reports per soil

* the **critical slope**: the smallest angle on the grid at which the rover makes less than
  ``progress_fraction`` of its rim speed uphill (it stalls with the wheels spinning), and
* the **blocking step height**: the smallest step (as a multiple of the wheel radius) that
  the rover does not get all six wheels over within the time allowed.

Gravity is each soil's body (``Soil.g``: Earth, Mars or Moon) unless ``g`` is given.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .physics import RoverSim, available_soils, load_rover, load_soil
from .physics import terrain as T

__all__ = ["LimitResult", "format_table", "slope_progress", "step_crossing", "traversability_limits", "main"]


@dataclass(frozen=True)
class LimitResult:
    soil: str
    g: float  # m/s^2
    critical_slope_deg: float  # nan: climbs every slope on the grid
    blocking_step_R: float  # in wheel radii; nan: crosses every step on the grid
    flat_slip: float  # mean wheel slip on flat ground at full wheel rate


def _gravity(soils, g):
    return np.array([s.g if g is None else g for s in soils])


#: RoverSim options of ``--fine``: a smooth rim-profile search and 2 mm sub-steps, so that a
#: rover cannot step over the narrow zero-velocity zones at step edges (slow: for measuring).
FINE = {"contact_samples": 61, "max_substep": 0.002, "max_substeps": 512}


def _grid_sim(rover, soils, terrains, g, sim_options=None):
    """One rover per (soil, terrain) pair, soil-major, and full wheel rates for all."""
    nS, nT = len(soils), len(terrains)
    sim = RoverSim(
        [rover] * (nS * nT),
        terrains,
        terrain_index=np.tile(np.arange(nT), nS),
        soils=[s for s in soils for _ in range(nT)],
        g=np.repeat(_gravity(soils, g), nT),
        **(sim_options or {}),
    )
    return sim, sim.initial_state(), np.full((sim.n, 6), rover.max_wheel_rate)


def slope_progress(rover, soils, angles_deg, g=None, dt=0.5, steps=4, sim_options=None):
    """Uphill speed over rim speed and mean slip, arrays (len(soils), len(angles))."""
    rover = load_rover(rover)
    soils = [load_soil(s) for s in soils]
    A = np.asarray(angles_deg, dtype=float)
    ters = [T.slope(a, 0.0, size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0)) for a in A]
    nS, nA = len(soils), len(A)
    sim, st, rates = _grid_sim(rover, soils, ters, g, sim_options)
    slips = []
    for _ in range(steps):
        st, info = sim.step(st, rates, dt)
        slips.append(info.slip.mean(axis=1))
    along = st.pose[:, 0] / np.cos(np.radians(np.tile(A, nS)))
    speed = along / (steps * dt) / rover.max_rim_speed
    return speed.reshape(nS, nA), np.mean(slips, axis=0).reshape(nS, nA)


def step_crossing(rover, soils, heights_R, g=None, dt=0.5, duration=60.0, sim_options=None):
    """Whether the rover gets all wheels over a single step, (len(soils), len(heights))."""
    rover = load_rover(rover)
    soils = [load_soil(s) for s in soils]
    H = np.asarray(heights_R, dtype=float) * rover.wheel_radius
    x_step = 1.0
    length = rover.footprint[0]
    ters = [
        T.step(
            h,
            x_step,
            size=(x_step + length + 3.0, rover.footprint[1] + 1.0),
            cell_size=0.01,
            origin=(-length, -(rover.footprint[1] + 1.0) / 2),
        )
        for h in H
    ]
    nS, nH = len(soils), len(H)
    sim, st, rates = _grid_sim(rover, soils, ters, g, sim_options)
    rear_x = min(x for x, _ in rover.hub_xy) - rover.wheel_radius
    goal = x_step - rear_x + 0.05  # the rear wheels' rims are past the edge
    for _ in range(int(round(duration / dt))):
        st, _info = sim.step(st, rates, dt)
        if np.all(st.pose[:, 0] > goal):
            break
    return (st.pose[:, 0] > goal).reshape(nS, nH)


def traversability_limits(
    rover="iares", soils=None, angles_deg=None, heights_R=None, g=None, sim_options=None
):
    soils = available_soils() if soils is None else list(soils)
    angles = np.arange(0.0, 41.0, 1.0) if angles_deg is None else np.asarray(angles_deg, dtype=float)
    heights = np.arange(0.25, 1.51, 0.125) if heights_R is None else np.asarray(heights_R, dtype=float)
    speed, slip = slope_progress(rover, soils, angles, g, sim_options=sim_options)
    crossed = step_crossing(rover, soils, heights, g, sim_options=sim_options)
    out = []
    for i, name in enumerate(soils):
        stall = np.flatnonzero(speed[i] < 0.02)
        blocked = np.flatnonzero(~crossed[i])
        out.append(
            LimitResult(
                soil=name,
                g=float(_gravity([load_soil(name)], g)[0]),
                critical_slope_deg=float(angles[stall[0]]) if stall.size else float("nan"),
                blocking_step_R=float(heights[blocked[0]]) if blocked.size else float("nan"),
                flat_slip=float(slip[i, 0]),
            )
        )
    return out


def format_table(rows: Sequence[LimitResult], rover: str) -> str:
    lines = [
        f"Traversability of {rover}, wheels at full rate "
        "(critical slope: uphill progress < 2 % of rim speed)",
        "",
        "| soil | g (m/s^2) | slip on flat | critical slope (deg) | blocking step (x R) |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        cs = "> grid" if np.isnan(r.critical_slope_deg) else f"{r.critical_slope_deg:.0f}"
        bs = "> grid" if np.isnan(r.blocking_step_R) else f"{r.blocking_step_R:.3g}"
        if r.critical_slope_deg == 0:
            cs = "0 (stuck on flat)"
        lines.append(f"| {r.soil} | {r.g:.3g} | {r.flat_slip:.3f} | {cs} | {bs} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rover-slip limits", description=__doc__.split("\n\n")[0])
    p.add_argument("--rover", default="iares")
    p.add_argument("--soils", default=None, help="comma-separated soil names (default: all shipped)")
    p.add_argument("--g", type=float, default=None, help="gravity for every soil (default: each soil's body)")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    p.add_argument(
        "--fine",
        action="store_true",
        help="61-sample rim search and 2 mm sub-steps: blocking heights independent of dt (slow)",
    )
    p.add_argument(
        "--model",
        choices=["edres", "coupled"],
        default="edres",
        help="rover model: the paper's EDRES chain (default) or the coupled model of the -v1 envs",
    )
    a = p.parse_args(argv)
    opts = {**(FINE if a.fine else {}), "model": a.model}
    rows = traversability_limits(a.rover, a.soils.split(",") if a.soils else None, g=a.g, sim_options=opts)
    if a.model != "edres":
        print(f"model: {a.model}")
    print(format_table(rows, a.rover))
    if a.json:
        Path(a.json).write_text(json.dumps([r.__dict__ for r in rows], indent=2))
    return 0
