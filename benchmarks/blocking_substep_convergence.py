"""Does the blocking outcome converge as the edge sub-step shrinks? (issue 11 item 3;
docs/physics.md section 4)::

    python benchmarks/blocking_substep_convergence.py                 # the 45 cases, 4 sub-step lengths
    python benchmarks/blocking_substep_convergence.py --substeps 0.002,0.001 --only-mixed
    python benchmarks/blocking_substep_convergence.py --substeps 0.001,0.0005 --edge-samples 241

For each ``edge_substep`` (with ``edge_max_substeps`` raised so that the cap never lengthens a
sub-step: 4 x the hub travel of a 1 s step over it), the 45 cases of
``configs/scenarios/blocking.toml`` run under the five (dt, rate) configurations of
``tests/test_edge_refinement.py`` (the ObstacleCrossing geometry of its ``crossings``). Prints
per sub-step length the cases whose outcome changes with the configuration ("mixed"), and the
CPU time. If the outcome converged with the sub-step, the mixed set would shrink to nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--substeps", default="0.002,0.001,0.0005,0.00025", help="edge_substep values, m")
    p.add_argument("--only-mixed", action="store_true", help="run only the cases mixed at 2 mm (faster)")
    p.add_argument(
        "--edge-samples", type=int, default=None, help="rim samples near an edge (default: the sim's, 61)"
    )
    a = p.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_edge_refinement import CONFIGS, _blocking_cases, crossings

    from rover_slip_env.physics import load_rover

    cases = _blocking_cases()
    if a.only_mixed:
        mixed_at_2mm = {("iares", "wong_lete_sand"), ("exomader", "marssim_sand")}
        cases = [c for c in cases if (c[0], c[1]) in mixed_at_2mm]
    fastest = max(load_rover(r).max_rim_speed for r in {c[0] for c in cases})
    print(f"{len(cases)} cases x {len(CONFIGS)} configurations (dt s, rate): {CONFIGS}")
    for sub in (float(x) for x in a.substeps.split(",")):
        cap = max(64, int(np.ceil(4 * fastest * 1.0 / sub)))
        t = time.process_time()
        opts = {"edge_substep": sub, "edge_max_substeps": cap}
        if a.edge_samples is not None:
            opts["edge_samples"] = a.edge_samples
        out = np.array([crossings(cases, dt, rate, **opts) for dt, rate in CONFIGS])
        mixed = np.flatnonzero(out.any(0) & ~out.all(0))
        samples = "" if a.edge_samples is None else f", {a.edge_samples} edge samples"
        print(
            f"edge_substep {sub * 1e3:g} mm (cap {cap}{samples}): {len(mixed)} of {len(cases)} mixed, "
            f"{int(out[0].sum())} cross at (0.5 s, 1.0); {time.process_time() - t:.0f} s CPU"
        )
        for i in mixed:
            r, s, h = cases[i]
            R = load_rover(r).wheel_radius
            print(f"    {r} / {s} at {h / R:g} R: crosses in {''.join('x' if o else '.' for o in out[:, i])}")


if __name__ == "__main__":
    main()
