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

from .._cli import UserError, run, write_text_atomic
from ..physics import RoverSim, available_soils, load_rover, load_soil
from ..physics import terrain as T

__all__ = [
    "LimitResult",
    "format_table",
    "slope_progress",
    "step_crossing",
    "to_json",
    "traversability_limits",
    "main",
]


@dataclass(frozen=True)
class LimitResult:
    soil: str
    g: float  # m/s^2
    critical_slope_deg: float  # nan: climbs every slope on the grid
    blocking_step_R: float  # in wheel radii; nan: crosses every step on the grid
    flat_slip: float  # mean wheel slip on flat ground at full wheel rate


def _gravity(soils, g):
    return np.array([s.g if g is None else g for s in soils])


#: RoverSim options of ``--fine``: a smooth rim-profile search and 2 mm sub-steps EVERYWHERE,
#: so that a rover cannot step over the narrow zero-velocity zones at step edges (slow: for
#: measuring). The default RoverSim already does both near DEM edges (edge refinement,
#: physics/edges.py); ``--fine`` is the reference it is checked against.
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


def slope_progress(rover, soils, angles_deg, g=None, dt=0.5, steps=4, sim_options=None, bar=None):
    """Uphill speed over rim speed and mean slip, arrays (len(soils), len(angles)).

    ``bar``: a tqdm bar advanced by one per step (optional)."""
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
        if bar is not None:
            bar.update(1)
    along = st.pose[:, 0] / np.cos(np.radians(np.tile(A, nS)))
    speed = along / (steps * dt) / rover.max_rim_speed
    return speed.reshape(nS, nA), np.mean(slips, axis=0).reshape(nS, nA)


def step_crossing(rover, soils, heights_R, g=None, dt=0.5, duration=60.0, sim_options=None, bar=None):
    """Whether the rover gets all wheels over a single step, (len(soils), len(heights)).

    ``bar``: a tqdm bar advanced by one per step; when every rover is over before
    ``duration``, the bar is advanced to its end (the remaining steps are not needed)."""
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
    n_steps = int(round(duration / dt))
    for k in range(n_steps):
        st, _info = sim.step(st, rates, dt)
        if bar is not None:
            bar.update(1)
        if np.all(st.pose[:, 0] > goal):
            if bar is not None:
                bar.update(n_steps - k - 1)
            break
    return (st.pose[:, 0] > goal).reshape(nS, nH)


#: the default grids: slopes 0..40 deg by 1 deg, steps 0.25..1.5 R by 0.125 R
DEFAULT_ANGLES_DEG = np.arange(0.0, 41.0, 1.0)
DEFAULT_HEIGHTS_R = np.arange(0.25, 1.51, 0.125)
SLOPE_STEPS, STEP_DURATION, DT = 4, 60.0, 0.5


def traversability_limits(
    rover="iares", soils=None, angles_deg=None, heights_R=None, g=None, sim_options=None, progress=False
):
    """One :class:`LimitResult` per soil (all shipped soils by default); ``progress``: a tqdm bar.

    Names are checked first (an unknown rover or soil raises before anything runs)."""
    from tqdm.auto import tqdm

    soils = available_soils() if soils is None else list(soils)
    load_rover(rover)
    for s in soils:
        load_soil(s)
    angles = DEFAULT_ANGLES_DEG if angles_deg is None else np.asarray(angles_deg, dtype=float)
    heights = DEFAULT_HEIGHTS_R if heights_R is None else np.asarray(heights_R, dtype=float)
    total = SLOPE_STEPS + int(round(STEP_DURATION / DT))
    with tqdm(
        total=total, desc=f"limits: {rover}, {len(soils)} soils", unit="step", disable=not progress
    ) as bar:
        bar.set_postfix_str("slopes")
        speed, slip = slope_progress(rover, soils, angles, g, DT, SLOPE_STEPS, sim_options, bar)
        bar.set_postfix_str("steps")
        crossed = step_crossing(rover, soils, heights, g, DT, STEP_DURATION, sim_options, bar)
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


def to_json(rows: Sequence[LimitResult]) -> str:
    """Valid JSON (RFC 8259): a value beyond the grid (NaN in :class:`LimitResult`) is ``null``."""
    out = [
        {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in r.__dict__.items()}
        for r in rows
    ]
    return json.dumps(out, indent=2, allow_nan=False)


def _names(text: str | None, what: str) -> list[str] | None:
    if text is None:
        return None
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise UserError(f"--{what} {text!r} names no {what}; give comma-separated names")
    return names


def build_parser(prog: str = "rover-slip limits") -> argparse.ArgumentParser:
    from .._cli import subcommand_parser

    p = subcommand_parser(prog, __doc__.split("\n\n")[0].rstrip(".") + " (10-25 s of CPU per rover).")
    p.add_argument("--rover", default="iares", help="rover name (configs/rovers) or TOML path")
    p.add_argument("--soils", default=None, help="comma-separated soil names (default: every shipped soil)")
    p.add_argument(
        "--g", type=float, default=None, help="gravity for every soil, m/s^2 (default: each soil's body)"
    )
    p.add_argument(
        "--json",
        default=None,
        help="also write the results to this JSON file (default: none; null = beyond the grid)",
    )
    p.add_argument(
        "--fine",
        action="store_true",
        help="61-sample rim search and 2 mm sub-steps everywhere (the default refines both near DEM edges)",
    )
    p.add_argument(
        "--angles",
        default="0:40:1",
        help="slope grid in deg: comma-separated values or start:stop:step (stop included)",
    )
    p.add_argument(
        "--heights",
        default="0.25:1.5:0.125",
        help="step-height grid in wheel radii: comma-separated values or start:stop:step (stop included)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--model",
        choices=["edres", "coupled"],
        default="edres",
        help="rover model: the paper's EDRES chain or the coupled model of the -v1 envs",
    )
    return p


def parse_grid(text: str, option: str, low: float = 0.0) -> np.ndarray:
    """``"a,b,c"`` or ``"start:stop:step"`` (stop included) -> sorted array; values must be >= low."""
    msg = f"{option} {text!r}: expected comma-separated numbers or start:stop:step (numbers >= {low:g})"
    try:
        if ":" in text:
            a, b, c = (float(t) for t in text.split(":"))
            if not c > 0 or b < a:
                raise ValueError
            vals = np.arange(a, b + c / 2, c)
        else:
            vals = np.array([float(t) for t in text.split(",") if t.strip()])
    except ValueError:
        raise UserError(msg) from None
    if vals.size == 0 or not np.all(np.isfinite(vals)) or vals.min() < low:
        raise UserError(msg)
    return np.unique(vals)


def main(argv: Sequence[str] | None = None, prog: str = "rover-slip limits") -> int:
    a = build_parser(prog).parse_args(argv)

    def go():
        if a.g is not None and not (np.isfinite(a.g) and a.g > 0):
            raise UserError(f"--g {a.g!r} must be a finite gravity > 0 m/s^2")
        rows = traversability_limits(
            a.rover,
            _names(a.soils, "soils"),
            angles_deg=parse_grid(a.angles, "--angles"),
            heights_R=parse_grid(a.heights, "--heights", low=1e-9),
            g=a.g,
            sim_options={**(FINE if a.fine else {}), "model": a.model},
            progress=not a.no_progress,
        )
        if a.model != "edres":
            print(f"model: {a.model}")
        print(format_table(rows, a.rover))
        if a.json:
            write_text_atomic(Path(a.json), to_json(rows) + "\n")
            print(f"JSON: {a.json}")

    return run(prog, go)


if __name__ == "__main__":  # pragma: no cover
    import sys

    sys.exit(main(prog="python -m rover_slip_env.tools.limits"))
