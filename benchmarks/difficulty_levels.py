"""Which reference controller solves each difficulty level (``difficulty=`` of the envs)?

Runs the evaluation harness's episode (``rover_slip_env.tools.evaluate.run_episode``: the same
episode, seeds and metrics as ``rover-slip eval``) for every level of every task that has
``[levels]`` in ``configs/envs/<task>.toml``, each reference controller, both versions, on fixed
episode seeds, and prints a markdown table (success rate, mean distance, energy per metre,
mean slip, how the failures ended). The table in docs/envs.md ("Difficulty levels") is its
output::

    NUMBA_NUM_THREADS=1 nice -n 10 python benchmarks/difficulty_levels.py --episodes 4 \
        --json results/difficulty_levels.json
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rover_slip_env.envs import TASK_NAMES, task_levels  # noqa: E402
from rover_slip_env.tools.evaluate import Scenario, run_episode  # noqa: E402

CONTROLLERS = ("open_loop", "heading", "slip_control+heading", "oracle+heading")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--versions", default="v0,v1")
    ap.add_argument("--tasks", default="", help="comma-separated task keys (default: every task with levels)")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--seed", type=int, default=18000)
    ap.add_argument("--json", default="")
    ap.add_argument("--from-json", default="", help="print the table of a previous run's --json file")
    a = ap.parse_args(argv)
    if a.from_json:
        _table(json.loads(Path(a.from_json).read_text()))
        return 0
    tasks = [t for t in (a.tasks.split(",") if a.tasks else TASK_NAMES) if task_levels(t)]
    rows = []
    t0 = time.time()
    for version in a.versions.split(","):
        for task in tasks:
            for level in task_levels(task):
                env_id = f"RoverSlip/{TASK_NAMES[task]}-{version}"
                sc = Scenario(
                    name=f"{task}-{level}", group=task, env_id=env_id, seed=a.seed,
                    env_kwargs={"difficulty": level},
                )  # fmt: skip
                for ctrl in a.controllers.split(","):
                    eps = [run_episode(sc, ctrl, k)[0] for k in range(a.episodes)]
                    rows.append({"env_id": env_id, "level": level, "controller": ctrl, "episodes": eps})
                    print(_line(rows[-1]), flush=True)
    print(f"\n{len(rows)} cells in {time.time() - t0:.0f} s\n")
    _table(rows)
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(a.json + ".tmp")
        tmp.write_text(json.dumps(rows, indent=1))
        tmp.replace(a.json)
    return 0


def _table(rows) -> None:
    print("| id | difficulty | controller | success | distance (m) | energy per m (J/m) | mean slip | ends |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(_line(r))


def _mean(eps, k):
    v = [float(e[k]) for e in eps if e[k] not in ("", "nan") and math.isfinite(float(e[k]))]
    return sum(v) / len(v) if v else float("nan")


def _line(r) -> str:
    eps = r["episodes"]
    ok = sum(e["success"] == "1" for e in eps)
    ends = collections.Counter(e["termination"] for e in eps)
    ends_s = ", ".join(f"{k} {n}" for k, n in sorted(ends.items()))
    return (
        f"| `{r['env_id']}` | {r['level']} | {r['controller']} | {ok}/{len(eps)} | "
        f"{_mean(eps, 'distance_m'):.2f} | {_mean(eps, 'energy_per_m'):.1f} | "
        f"{_mean(eps, 'mean_slip'):.2f} | {ends_s} |"
    )


if __name__ == "__main__":
    raise SystemExit(main())
