"""Stops a local Ray instance's processes when the driver that started it dies (Linux).

Run as a script (``python _reaper.py``, no package import) by
:mod:`rover_slip_env.tools.evaluate_ray` with a pipe on its stdin: the driver writes ``pid
starttime`` lines (its Ray descendants, from ``/proc``: only processes started after
``ray.init`` began and recognised by :func:`is_ray`); when the pipe closes (the driver
ended: normally, after ``ray.shutdown()``, or killed outright) every listed process still
alive with the same start time gets SIGTERM, and SIGKILL 3 s later.

Why: with Ray 2.61, a driver killed with SIGKILL takes its local instance's ``gcs_server``,
``raylet`` and workers with it, but the per-node ``DashboardAgent`` and ``RuntimeEnvAgent``
log "Raylet is dead" and stay alive (measured: still running 80 s later, reparented to init).
"""

from __future__ import annotations

import os
import signal
import sys
import time


def start_time(pid: int) -> str | None:
    """Field 22 of /proc/PID/stat (start time in clock ticks), None if gone or a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            stat = fh.read()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()
    if fields[0] == "Z":
        return None
    return fields[19]


def descendants(root: int) -> dict[int, str]:
    """Living descendants of ``root``: pid -> start time."""
    children: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as fh:
                stat = fh.read()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(name))
    out: dict[int, str] = {}
    todo = list(children.get(root, []))
    while todo:
        p = todo.pop()
        st = start_time(p)
        if st is not None:
            out[p] = st
        todo.extend(children.get(p, []))
    return out


def is_ray(pid: int) -> bool:
    """A Ray process: gcs_server, raylet, a ``ray::`` titled worker or agent, or a Python
    process running a file of the ray package (log monitor, ...)."""
    try:
        with open(f"/proc/{pid}/comm") as fh:
            comm = fh.read().strip()
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            cmd = fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return False
    return comm in ("gcs_server", "raylet") or cmd.startswith("ray::") or "/ray/" in cmd


def _reap(procs: dict[int, str], grace: float = 3.0) -> None:
    alive = {p: s for p, s in procs.items() if start_time(p) == s}
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for p in alive:
            try:
                os.kill(p, sig)
            except OSError:
                pass
        t_end = time.monotonic() + grace
        while time.monotonic() < t_end:
            alive = {p: s for p, s in alive.items() if start_time(p) == s}
            if not alive:
                return
            time.sleep(0.1)


def main() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C meant for the driver
    procs: dict[int, str] = {}
    for line in sys.stdin:
        pid, st = line.split()
        procs[int(pid)] = st
    _reap(procs)


if __name__ == "__main__":
    main()
