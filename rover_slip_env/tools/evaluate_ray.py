"""The Ray backend of ``rover-slip eval`` (``--backend ray [--address ADDR]``).

::

    rover-slip eval --scenarios blocking --backend ray                      # a local Ray instance
    rover-slip eval --scenarios blocking --backend ray --address HEAD:6379  # a running cluster

Each (scenario, controller, episode) job of :func:`rover_slip_env.tools.evaluate.evaluate` becomes
one Ray task running :func:`rover_slip_env.tools.evaluate.run_episode` (the same function the local
pool runs, so the rows are the same). The driver keeps a bounded window of tasks in flight,
takes results as they finish (``ray.wait``) and hands each to the harness's ``record``, so the
driver alone appends to ``episodes.csv``, row by row and fsync'd, with the local backend's
columns and resume semantics. Tasks rather than a pool of actors: on this project's 2-core
machine the actor pool measured no faster (see docs/scaling-out.md), and Ray reuses its
worker processes for tasks anyway, so per-process caches persist between episodes.

* **Lost workers / nodes**: a task whose worker process or node dies is resubmitted by Ray
  (``max_retries``, default :data:`MAX_RETRIES`); an exception raised BY the episode is a bug
  or a bad scenario and is not retried (``retry_exceptions=False``): it stops the run, with
  every row finished before it kept.
* **Threads**: every task runs with ``OMP_NUM_THREADS = OPENBLAS_NUM_THREADS =
  MKL_NUM_THREADS = NUMBA_NUM_THREADS = 1`` (:data:`THREAD_ENV`, a task-level
  ``runtime_env``; torch reads OMP_NUM_THREADS and MKL_NUM_THREADS when it starts) and asks
  for one CPU, so a node runs as many episodes at once as it has CPUs and no more threads.
* **Local instance** (no ``address``): ``ray.init(address="local", num_cpus=workers,
  include_dashboard=False)`` with usage statistics off (``RAY_USAGE_STATS_ENABLED=0``) and
  every Ray server bound to the loopback address (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``,
  which makes Ray use 127.0.0.1 as the node address; without it ``ray.init`` listens on all
  interfaces). Both are set in the environment before ``ray`` is first imported. The
  instance is shut down when the evaluation ends; should the driver be killed outright, Ray
  stops the instance's gcs_server, raylet and workers, and :mod:`rover_slip_env._reaper`
  (Linux) the two agents Ray 2.61 leaves running.
* **Cluster** (``address``): ``ray.init(address=...)`` joins it; the driver disconnects at
  the end and leaves the cluster running. Every node needs the same Python, the same Ray and
  this package (with its data) installed; see docs/scaling-out.md.
* An already initialised Ray session (a caller's own ``ray.init``) is used as it is and left
  running.

Ray is the optional extra ``rover-slip-env[ray]``; this module imports it only when called.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

from .._cli import UserError

__all__ = ["MAX_RETRIES", "THREAD_ENV", "check_backend", "import_ray", "run_jobs", "task_options"]

#: environment of every task: one thread each for OpenMP, OpenBLAS, MKL and numba
THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
#: resubmissions of a task lost with its worker process or node
MAX_RETRIES = 3
#: set (unless set) before ray is imported: no usage statistics, and, for a local instance
#: only, 127.0.0.1 as the node address (a driver joining a cluster keeps its real address)
DRIVER_ENV = {"RAY_USAGE_STATS_ENABLED": "0"}
LOCAL_ENV = {**DRIVER_ENV, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}

MISSING = "--backend ray needs Ray, which is not installed: pip install 'rover-slip-env[ray]' (the ray extra)"


def import_ray(local: bool = True):
    """``import ray``; a :class:`UserError` naming the extra when it is not installed.
    Sets :data:`LOCAL_ENV` (``local``: a local instance will be started) or :data:`DRIVER_ENV`
    first, unless already set or ray already imported."""
    if "ray" not in sys.modules:
        for k, v in (LOCAL_ENV if local else DRIVER_ENV).items():
            os.environ.setdefault(k, v)
    try:
        import ray
    except ImportError:
        raise UserError(MISSING) from None
    return ray


def check_backend(address: str | None = None):
    """What evaluate() checks before anything runs: ray importable (:func:`import_ray`) and,
    with ``address``, a cluster reachable there. Returns the ray module."""
    ray = import_ray(local=address is None)
    if address:
        _probe(address)
    return ray


def task_options(max_retries: int = MAX_RETRIES) -> dict[str, Any]:
    """The ``.options(...)`` of every episode task: one CPU, one thread, retried when lost."""
    return {
        "num_cpus": 1,
        "max_retries": int(max_retries),
        "retry_exceptions": False,
        "runtime_env": {"env_vars": dict(THREAD_ENV)},
    }


def _episode(job):
    from .evaluate import _job

    return _job(job)


class _Reaper:
    """The :mod:`rover_slip_env._reaper` process watching a local instance this driver owns."""

    def __init__(self):
        import subprocess

        from .. import _reaper

        self.mod = _reaper
        self.proc = None
        self.sent: set[int] = set()
        self.t_last = 0.0
        if sys.platform.startswith("linux"):
            # children this driver had before Ray started are never its business
            self.before = set(_reaper.descendants(os.getpid()))
            self.proc = subprocess.Popen(
                [sys.executable, _reaper.__file__],
                stdin=subprocess.PIPE,
                text=True,
                start_new_session=True,
            )

    def update(self, force: bool = False) -> None:
        """Send this driver's Ray descendants not sent yet (at most once a second)."""
        import time

        if self.proc is None or (not force and time.monotonic() - self.t_last < 1.0):
            return
        self.t_last = time.monotonic()
        new = {
            p: st
            for p, st in self.mod.descendants(os.getpid()).items()
            if p != self.proc.pid and p not in self.before and self.mod.is_ray(p)
        }
        lines = [f"{p} {st}\n" for p, st in new.items() if p not in self.sent]
        if lines:
            self.proc.stdin.write("".join(lines))
            self.proc.stdin.flush()
            self.sent.update(new)

    def close(self) -> None:
        """After ray.shutdown(): let it stop whatever outlived the shutdown, and wait for it."""
        if self.proc is None:
            return
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=15)
        except Exception:  # noqa: BLE001 - it goes on alone; nothing of ours is lost
            pass


def _probe(address: str, timeout: float = 10.0) -> None:
    """A ``HOST:PORT`` address must accept a TCP connection (``ray.init`` would otherwise retry
    for minutes); other forms (``auto``, ``ray://...``) are left to Ray."""
    import re
    import socket

    m = re.fullmatch(r"\[?([^\[\]/]+?)\]?:(\d+)", address.strip())
    if not m:
        return
    try:
        socket.create_connection((m.group(1), int(m.group(2))), timeout=timeout).close()
    except OSError as e:
        raise UserError(
            f"--address {address}: no Ray cluster reachable there ({e.strerror or e}); start one with "
            "`ray start --head` (see docs/scaling-out.md) or leave --address out for a local instance"
        ) from None


def _connect(ray, address: str | None, num_cpus: int):
    """Start or join Ray. Returns ``(owned, reaper)``: ``owned`` False if a session was
    already up (it is left as it is); ``reaper`` (a local instance, on Linux) stops the
    instance's processes should this driver die."""
    if ray.is_initialized():
        return False, None
    quiet = {"logging_level": "WARNING", "log_to_driver": True}
    if address:
        _probe(address)
        try:
            ray.init(address=address, **quiet)
        except (ConnectionError, ValueError, RuntimeError) as e:
            raise UserError(f"--address {address}: cannot connect to a Ray cluster there ({e})") from None
        return True, None
    reaper = _Reaper()
    try:
        ray.init(address="local", num_cpus=int(num_cpus), include_dashboard=False, **quiet)
    finally:
        reaper.update(force=True)
    gcs = ray.get_runtime_context().gcs_address
    if not gcs.startswith("127.0.0.1:"):
        import warnings

        warnings.warn(
            f"the local Ray instance listens on {gcs}, not on the loopback address: ray was imported "
            "before rover_slip_env.tools.evaluate_ray could set RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0",
            RuntimeWarning,
            stacklevel=3,
        )
    return True, reaper


def run_jobs(
    jobs: Sequence[tuple],
    record: Callable[[dict[str, str], Any], None],
    bar=None,
    address: str | None = None,
    num_cpus: int = 2,
    max_retries: int = MAX_RETRIES,
    window: int | None = None,
) -> int:
    """Run ``jobs`` (``evaluate._job`` argument tuples) as Ray tasks; call ``record(row,
    records)`` in the driver for each as it finishes (and ``bar.update()``). ``num_cpus``: CPUs
    of the local instance (ignored with ``address``); ``window``: tasks in flight (default
    twice the cluster's CPUs, at least 4). Returns the number of episodes recorded."""
    if not jobs:
        return 0
    ray = import_ray(local=address is None)
    owned, reaper = _connect(ray, address, num_cpus)
    pending: dict[Any, tuple] = {}
    done = 0
    try:
        fn = ray.remote(_episode).options(**task_options(max_retries))
        if window is None:
            window = max(4, 2 * int(ray.cluster_resources().get("CPU", 1)))
        todo = iter(jobs)

        def submit(n):
            for _ in range(n):
                j = next(todo, None)
                if j is None:
                    return
                pending[fn.remote(j)] = j

        submit(window)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                pending.pop(ref)
                row, recs = ray.get(ref)
                record(row, recs)
                done += 1
                if bar is not None:
                    bar.update()
                if reaper is not None:
                    reaper.update()
            submit(len(ready))
    finally:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - best effort: the session is going away
                pass
        if owned:
            ray.shutdown()
        if reaper is not None:
            reaper.close()
    return done
