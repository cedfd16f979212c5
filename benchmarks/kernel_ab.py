"""Interleaved in-process A/B of the compiled step against a git revision (issue 13).

On a shared machine the wall time of one run swings by 30-50 % with the neighbours' load
(HalfCheetah-v5 read 9,481-11,829 steps/s in four runs ten minutes apart on 2026-12-17), so two
separate runs of ``rover-slip bench`` cannot show a 5 % change. This script loads both versions
of the package into one interpreter and times them alternately on the same workloads, so that
both see the same load; the figure to read is the median over repeats of the paired ratio
(base time / this tree's time, > 1: this tree is faster).

How: ``git archive BASE rover_slip_env configs terrains`` is unpacked into a work folder (kept,
so the base's numba cache compiles once) and its package renamed ``rover_slip_env_base``
(a textual rename of the package name in its ``.py`` files). Only the physics layer is used
(``RoverSim`` with ``backend="numba"`` stepped in place by ``kernel.sim.InPlaceStepper``, the
envs' hot path), so the two packages' env registrations never meet. Each workload is built the
same way in both (seeded poses and rates), stepped twice, then one step is timed from the same
saved state, repeatedly; the first timed step of each also checks that the two versions give
the same result bit for bit (``same``) or the largest pose difference.

    NUMBA_NUM_THREADS=1 python benchmarks/kernel_ab.py --base b6d1fe4
    python benchmarks/kernel_ab.py --base HEAD~3 --cases slope,mixed --reps 31 --json ab.json

Workloads (IARES, dt = 0.5 s, rates uniform in 20-100 % of the maximum, seeded):

========== =====================================================================
flat       level dry sand, 256 rovers turning (the EDRES sub-step reuse applies)
flat_soils the same with four soils over the rows (one override per rover)
slope      a 5 deg plane (planar fast path; every sub-step placed and evaluated)
mixed      the shipped mixed_soil DEM (the general contact search, a soil map)
flat_coupled, slope_coupled  the coupled model (``-v1``), 64 rovers, the command held
new_command the coupled model on level ground, a new random command at the timed step
           (in -100..100 %: what an RL policy's random actions give the solver)
========== =====================================================================

The first run with a new base compiles its kernels (a few minutes; cached in the work folder).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tarfile
import time
from importlib import import_module
from io import BytesIO
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASES = ("flat", "flat_soils", "slope", "mixed", "flat_coupled", "slope_coupled", "new_command")
SOILS4 = ("dry_sand", "dlr_mars_simulant", "wong_snow_us", "wong_lete_sand")
BASE_NAME = "rover_slip_env_base"


def export_base(rev: str, workdir: Path) -> Path:
    """The package of git revision ``rev`` as ``BASE_NAME`` under ``workdir/<sha>`` (made once)."""
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    dest = workdir / sha
    if (dest / BASE_NAME / "__init__.py").is_file():
        return dest
    tmp = workdir / f"{sha}.partial"
    if tmp.exists():
        import shutil

        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    data = subprocess.run(
        ["git", "-C", str(ROOT), "archive", sha, "rover_slip_env", "configs", "terrains"],
        check=True, capture_output=True,
    ).stdout  # fmt: skip
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(tmp, filter="data")
    (tmp / "rover_slip_env").rename(tmp / BASE_NAME)
    word = re.compile(r"\brover_slip_env\b")
    for p in (tmp / BASE_NAME).rglob("*.py"):
        p.write_text(word.sub(BASE_NAME, p.read_text()))
    tmp.rename(dest)  # complete or absent
    return dest


def workload(pkg: str, case: str):
    """``one()`` -> (seconds per row of one timed step, the stepper) for ``case`` in package ``pkg``."""
    ph = import_module(f"{pkg}.physics")
    T = import_module(f"{pkg}.physics.terrain")
    L = import_module(f"{pkg}.physics.kernel.layout")
    S = import_module(f"{pkg}.physics.kernel.sim")
    rover = ph.load_rover("iares")
    coupled = case.endswith("_coupled") or case == "new_command"
    n = 64 if coupled else 256
    rng = np.random.default_rng(0)
    soils = None
    if case.startswith("mixed"):
        ter = ph.load_terrain("mixed_soil")
        x0, y0 = ter.origin
        xs, ys = x0 + rng.uniform(2, 17, n), y0 + rng.uniform(2, 4, n)
    else:
        size, origin = (40.0, 40.0), (-20.0, -20.0)
        make = T.slope if case.startswith("slope") else T.flat
        ter = make(*((5.0,) if make is T.slope else ()), size=size, origin=origin)
        xs, ys = rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)
        if case == "flat_soils":
            soils = [ph.load_soil(SOILS4[i % 4]) for i in range(n)]
    sim = ph.RoverSim([rover] * n, ter, soils=soils, backend="numba", model="coupled" if coupled else "edres")
    st = sim.initial_state(xs, ys, rng.uniform(-3, 3, n))
    ip = S.InPlaceStepper(sim._compiled, st, L.placement_to_records(sim.place(st)))
    om = rng.uniform(0.2, 1.0, (n, 6)) * rover.max_wheel_rate
    for _ in range(2):
        ip.step(om, 0.5)
    if case == "new_command":  # the timed step's command differs from the warm start's
        om = rng.uniform(-1.0, 1.0, (n, 6)) * rover.max_wheel_rate
    saved = ip.saved()
    saved_pl = ip.pl.copy()  # (the step writes the placement records in place)

    def one():
        ip.restore(saved)
        np.copyto(ip.pl, saved_pl)
        ip.cache_ok[:] = True
        t = time.perf_counter()
        ip.step(om, 0.5)
        return (time.perf_counter() - t) / n, ip

    return one


def compare(case: str, reps: int) -> dict:
    fb, fc = workload(BASE_NAME, case), workload("rover_slip_env", case)
    (_, a), (_, b) = fb(), fc()
    same = bool(np.array_equal(a.pose, b.pose) and np.array_equal(a.ev["forces"], b.ev["forces"]))
    dpose = float(np.max(np.abs(a.pose - b.pose)))
    tb, tc = [], []
    for r in range(reps):  # alternate the order: neither version always runs second
        for f, acc in ((fb, tb), (fc, tc)) if r % 2 == 0 else ((fc, tc), (fb, tb)):
            acc.append(f()[0] * 1e6)
    ratio = np.array(tb) / np.array(tc)
    q1, med, q3 = np.percentile(ratio, [25, 50, 75])
    return {
        "base_us_per_row": float(np.median(tb)),
        "this_us_per_row": float(np.median(tc)),
        "paired_ratio_median": float(med),
        "paired_ratio_iqr": [float(q1), float(q3)],
        "same": same,
        "max_pose_difference_m": dpose,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", required=True, help="git revision to compare against (e.g. HEAD~1, a sha)")
    p.add_argument("--cases", default=",".join(CASES), help=f"comma-separated workloads from {list(CASES)}")
    p.add_argument("--reps", type=int, default=21, help="timed steps per version and workload (default 21)")
    p.add_argument("--workdir", default=None, help="where the base is unpacked and compiled "
                   "(default: ~/.cache/rover-slip-env/kernel_ab)")  # fmt: skip
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    a = p.parse_args(argv)
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad:
        p.error(f"--cases: {bad[0]!r} is not a workload; allowed: {list(CASES)}")
    if a.reps < 3:
        p.error(f"--reps = {a.reps}: need at least 3")
    workdir = Path(a.workdir or Path.home() / ".cache" / "rover-slip-env" / "kernel_ab")
    base = export_base(a.base, workdir)
    sys.path.insert(0, str(base))
    sys.path.insert(0, str(ROOT))
    import warnings

    warnings.simplefilter("ignore", DeprecationWarning)
    out = {"base": a.base, "threads": os.environ.get("NUMBA_NUM_THREADS", "default"), "cases": {}}
    print("| workload | base us/row | this us/row | base / this (median, IQR) | same result |")
    print("|---|---|---|---|---|")
    for case in cases:
        r = out["cases"][case] = compare(case, a.reps)
        lo, hi = r["paired_ratio_iqr"]
        same = "bit for bit" if r["same"] else f"no (pose {r['max_pose_difference_m']:.2e} m)"
        print(f"| {case} | {r['base_us_per_row']:.1f} | {r['this_us_per_row']:.1f} | "
              f"{r['paired_ratio_median']:.3f} ({lo:.3f}-{hi:.3f}) | {same} |", flush=True)  # fmt: skip
    if a.json:
        tmp = Path(a.json).with_suffix(".json.partial")
        tmp.write_text(json.dumps(out, indent=2))
        os.replace(tmp, a.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
