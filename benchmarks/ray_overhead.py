"""What Ray adds per episode of ``rover-slip eval --backend ray``: tasks against a pool of actors.

    PYTHONPATH=. python benchmarks/ray_overhead.py --episodes 60 --max-steps 1 --repeats 3

One local Ray instance of 2 CPUs, one held by the actor for its lifetime, so one job runs at a
time either way (no parallel speed-up: differences are costs):

* real episodes: the same N short episodes (one controller on a flat scenario,
  ``--max-steps`` steps each) run (a) in this process, serially (``evaluate._job`` in a loop:
  the episode's own cost), (b) as Ray tasks through the backend's own
  ``evaluate_ray.run_jobs``, (c) through a pool of one actor (``ray.util.ActorPool``, the
  alternative the backend does not use). (b) - (a) and (c) - (a) per episode are Ray's cost,
  but on a shared machine they drown in the episodes' own timing noise, hence also
* no-op jobs: ``--noop`` jobs carrying the same arguments (Scenario, controller, ...) and
  returning a row of the same size, as tasks (same options, same ray.wait loop) and through
  the actor: that time is ALL overhead (submission, scheduling, serialisation, the wait loop).

Warm-up batches first (numba compilation, worker start); each measurement is repeated
``--repeats`` times, interleaved, and the fastest kept. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import time

from rover_slip_env.tools import evaluate as ev
from rover_slip_env.tools import evaluate_ray as er


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--max-steps", type=int, default=1)
    p.add_argument("--noop", type=int, default=500)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--controller", default="open_loop")
    a = p.parse_args()
    sc = ev.Scenario("flat", "flat", "RoverSlip/FlatTraction-v0", 7, {"soil": "dry_sand"})
    jobs = [(sc, a.controller, k, a.max_steps, False) for k in range(a.episodes)]
    warm = [(sc, a.controller, 10_000 + k, a.max_steps, False) for k in range(4)]
    noops = [(sc, a.controller, k, a.max_steps, False) for k in range(a.noop)]
    row0 = ev._job(warm[0])[0]

    ray = er.import_ray()
    t = time.perf_counter()
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING")
    t_init = time.perf_counter() - t
    best: dict[str, float] = {}
    results: dict[str, list] = {}
    try:

        @ray.remote
        def noop(job):
            return dict(row0), None

        @ray.remote(num_cpus=1, max_restarts=-1, max_task_retries=er.MAX_RETRIES)
        class EpisodeActor:
            def run(self, job):
                return ev._job(job)

            def noop(self, job):
                return dict(row0), None

        actor = EpisodeActor.options(runtime_env={"env_vars": dict(er.THREAD_ENV)}).remote()
        pool = ray.util.ActorPool([actor])
        noop_fn = noop.options(**er.task_options())

        def serial():
            return [ev._job(j)[0] for j in jobs]

        def tasks():
            got = []
            er.run_jobs(jobs, lambda r, x: got.append(r))
            return got

        def actors():
            return [r for r, _ in pool.map_unordered(lambda act, j: act.run.remote(j), jobs)]

        def noop_tasks():  # the loop of evaluate_ray.run_jobs, with the no-op function
            pending, it, got = {}, iter(noops), []
            for j in [next(it) for _ in range(4)]:
                pending[noop_fn.remote(j)] = j
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    pending.pop(ref)
                    got.append(ray.get(ref)[0])
                    j = next(it, None)
                    if j is not None:
                        pending[noop_fn.remote(j)] = j
            return got

        def noop_actors():
            return [r for r, _ in pool.map_unordered(lambda act, j: act.noop.remote(j), noops)]

        for j in warm:
            ev._job(j)
        er.run_jobs(warm, lambda r, x: None)
        list(pool.map_unordered(lambda act, j: act.run.remote(j), warm))
        noop_tasks(), noop_actors()
        for _ in range(a.repeats):
            for name, fn in (
                ("serial", serial),
                ("tasks", tasks),
                ("actors", actors),
                ("noop_tasks", noop_tasks),
                ("noop_actors", noop_actors),
            ):
                t = time.perf_counter()
                results[name] = fn()
                best[name] = min(best.get(name, float("inf")), time.perf_counter() - t)
    finally:
        ray.shutdown()

    def key(rs):
        return sorted(tuple(r.values()) for r in rs)

    same = key(results["serial"]) == key(results["tasks"]) == key(results["actors"])
    n, m = a.episodes, a.noop
    print(f"ray.init (local, 2 CPUs): {t_init:.1f} s; episode rows equal (serial, tasks, actors): {same}")
    print(f"fastest of {a.repeats}; {n} episodes of {a.max_steps} step(s), {m} no-op jobs")
    print("| run | wall (s) | per job (ms) | added by Ray per job (ms) |")
    print("|---|---|---|---|")
    s = best["serial"]
    print(f"| episodes, in-process serial | {s:.2f} | {1e3 * s / n:.1f} | - |")
    for name, label in (("tasks", "episodes, Ray tasks"), ("actors", "episodes, Ray actor pool")):
        tt = best[name]
        print(f"| {label} | {tt:.2f} | {1e3 * tt / n:.1f} | {1e3 * (tt - s) / n:+.1f} |")
    for name, label in (("noop_tasks", "no-op, Ray tasks"), ("noop_actors", "no-op, Ray actor pool")):
        tt = best[name]
        print(f"| {label} | {tt:.2f} | {1e3 * tt / m:.2f} | {1e3 * tt / m:.2f} |")


if __name__ == "__main__":
    main()
