"""The one-off checks behind docs/envs.md "Difficulty levels" (CrossSlope 12.5-17.5 deg, the
-v1 findings), as harness episodes (``rover_slip_env.tools.evaluate.run_episode``) on the
fixed seeds of ``benchmarks/difficulty_levels.py``::

    NUMBA_NUM_THREADS=1 nice -n 10 python benchmarks/difficulty_checks.py
"""

from __future__ import annotations

import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rover_slip_env.tools.evaluate import Scenario, run_episode  # noqa: E402


def cell(env_id, ctrl, kw, n=4, seed=18000):
    sc = Scenario(name="x", group="x", env_id=env_id, seed=seed, env_kwargs=kw)
    eps = [run_episode(sc, ctrl, k)[0] for k in range(n)]
    ends = dict(collections.Counter(e["termination"] for e in eps))
    ok = sum(e["success"] == "1" for e in eps)
    r2 = [round(float(e[k]), 2) for k in ("distance_m",) for e in eps]
    drift = [round(float(e["lateral_drift_m"]), 2) for e in eps]
    slip = [round(float(e["mean_slip"]), 2) for e in eps]
    print(f"{env_id} {ctrl} {kw}: {ok}/{n} {ends} distance {r2} drift {drift} slip {slip}", flush=True)


def main() -> int:
    cross = "RoverSlip/CrossSlope-v0"
    for a in (12.5, 15.0, 17.5):
        cell(cross, "heading", {"task_options": {"angles_deg": [a]}}, n=3)
        cell(cross, "heading[slip_limit=1.0;max_crab_deg=45.0]", {"task_options": {"angles_deg": [a]}}, n=2)
    for c in (
        "heading[slip_limit=0.6]",
        "heading[slip_limit=0.7;max_crab_deg=25.0]",
        "heading[slip_limit=0.8;max_crab_deg=20.0;k_e=3.0]",
    ):
        cell(cross, c, {"task_options": {"angles_deg": [12.5]}}, n=2)
    hard = {"difficulty": "hard"}
    cell("RoverSlip/SlopeClimb-v1", "slip_control+heading", hard)
    cell("RoverSlip/SlopeClimb-v1", "slip_control+heading", {**hard, "immobilised_rule": "command"})
    cell("RoverSlip/SlopeClimb-v1", "heading", {"difficulty": "easy", "model": "edres"})
    cell("RoverSlip/FlatTraction-v1", "heading", {})
    cell("RoverSlip/FlatTraction-v1", "heading", {"model": "edres"})
    for a in (5.0, 6.0, 7.0):
        straight = {"task_options": {"angles_deg": [a], "start_yaw_deg": [0.0, 0.0]}}
        cell("RoverSlip/SlopeClimb-v1", "open_loop", straight, n=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
