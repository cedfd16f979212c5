"""``rover-slip eval --backend ray`` and ``train/sweep.py`` (skipped without the ray extra).

Default run (about a minute on 2 cores): the missing-extra error, ray never imported by
default, and on ONE local Ray instance of 2 CPUs (module fixture, started by the backend's
own ``_connect``): one thread per task (env vars, numba), every Ray port on the loopback
address, and rows equal to the local backend's with a worker killed mid-run (retried, no row
lost). Slow: the same comparison without a kill (and torch's thread count in a task), a
driver killed mid-run and restarted (CLI subprocesses; no Ray process left behind), a
two-trial sweep.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rover_slip_env import _reaper
from rover_slip_env._cli import UserError
from rover_slip_env.tools import evaluate_ray as er
from rover_slip_env.tools.evaluate import COLUMNS, _job, evaluate, load_scenarios, main, read_rows

try:
    ray = er.import_ray()
except UserError:
    ray = None
needs_ray = pytest.mark.skipif(ray is None, reason="the ray extra is not installed")
linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
ROOT = Path(__file__).resolve().parents[1]

SET = """
[set]
episodes = 2
trace = "flat-dry"

[[scenario]]
name = "flat-dry"
env_id = "RoverSlip/FlatTraction-v0"
seed = 11
env_kwargs = { soil = "dry_sand" }

[[grid]]
name = "step-{step_height_R}R"
env_id = "RoverSlip/ObstacleCrossing-v0"
seed = 20
env_kwargs = { rover = "iares", soil = "dry_sand", task_options = { start_yaw_deg = [0.0, 0.0] } }
[grid.axes]
step_height_R = [0.5]
"""
CTRLS = ["open_loop", "slip_control+heading"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    p = tmp_path_factory.mktemp("set") / "small.toml"
    p.write_text(SET)
    return p


def _local_rows(sets, ctrls, episodes, max_steps):
    """The reference: every job run in this process (the local backend's own function)."""
    out = {}
    for st in sets:
        for sc in st.scenarios:
            for c in ctrls:
                for k in range(episodes):
                    row, _ = _job((sc, c, k, max_steps, False))
                    out[(row["scenario"], row["controller"], row["episode"])] = row
    return out


def _keyed(path):
    rows = read_rows(path)
    keyed = {(r["scenario"], r["controller"], r["episode"]): r for r in rows}
    assert len(keyed) == len(rows), "duplicate (scenario, controller, episode) rows"
    return keyed


# --- no ray needed ------------------------------------------------------------------------
def test_missing_extra_is_one_line_naming_it(small, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    out = tmp_path / "o"
    rc = main(["--scenarios", str(small), "--backend", "ray", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert err.startswith("rover-slip eval: error:") and "rover-slip-env[ray]" in err
    assert not (out / "episodes.csv").exists()  # refused before anything ran
    rc = main(["--scenarios", str(small), "--address", "10.0.0.1:6379", "--out", str(out), "--no-progress"])
    assert rc == 2 and "needs --backend ray" in capsys.readouterr().err


def test_ray_is_not_imported_unless_chosen(tmp_path):
    code = (
        "import sys, rover_slip_env, rover_slip_env.cli, rover_slip_env.tools.evaluate, "
        "rover_slip_env.tools.evaluate_ray\n"
        "from rover_slip_env.tools.evaluate import evaluate, load_scenarios\n"
        f"evaluate(load_scenarios([{str(tmp_path / 's.toml')!r}]), ['open_loop'], {str(tmp_path / 'o')!r}, "
        "episodes=1, max_steps=2, workers=1, progress=False, plots=False)\n"
        "assert 'ray' not in sys.modules, 'ray imported'\n"
    )
    (tmp_path / "s.toml").write_text(SET)
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]


@needs_ray
def test_unreachable_address_is_one_line(small, tmp_path, capsys):
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "o"
    argv = [
        "--scenarios",
        str(small),
        "--backend",
        "ray",
        "--address",
        f"127.0.0.1:{port}",
        "--out",
        str(out),
    ]
    assert main([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"127.0.0.1:{port}: no Ray cluster reachable" in err
    assert not (out / "episodes.csv").exists() and not ray.is_initialized()


# --- one local Ray instance ---------------------------------------------------------------
@pytest.fixture(scope="module")
def local_ray():
    if ray is None:
        pytest.skip("the ray extra is not installed")
    assert not ray.is_initialized()
    owned, reaper = er._connect(ray, None, 2)
    assert owned
    yield ray
    ray.shutdown()
    if reaper is not None:
        reaper.close()


@pytest.mark.slow
@needs_ray
def test_ray_rows_equal_local_rows(local_ray, small, tmp_path):
    sets = load_scenarios([small])
    res = evaluate(sets, CTRLS, tmp_path / "ray", episodes=2, max_steps=8, progress=False, plots=False,
                   backend="ray")  # fmt: skip
    got = _keyed(res.csv_path)
    ref = _local_rows(sets, CTRLS, 2, 8)
    assert res.n_run == 8 and set(got) == set(ref)
    for k in ref:  # every column (the CSV has no wall-clock column)
        assert [got[k][c] for c in COLUMNS] == [ref[k][c] for c in COLUMNS], k
    # the traced episode came back to the driver and was written there
    assert (tmp_path / "ray" / "traces" / "flat-dry__open_loop.csv").exists()
    assert local_ray.is_initialized()  # a caller's session is left running
    # torch, as an SB3 policy would start it in a task, runs one thread
    pytest.importorskip("torch")
    env, _, th_threads = local_ray.get(_probe.options(**er.task_options()).remote(True))
    assert env == er.THREAD_ENV and th_threads == 1


def _probe(with_torch):
    """What a task sees: the thread variables, numba's and (optionally) torch's thread counts."""
    import numba

    th = None
    if with_torch:
        import torch

        th = torch.get_num_threads()
    return {k: os.environ.get(k) for k in er.THREAD_ENV}, numba.config.NUMBA_NUM_THREADS, th


if ray is not None:
    _probe = ray.remote(_probe)


@needs_ray
def test_one_thread_per_task_and_loopback_only(local_ray):
    env, nb_threads, _ = local_ray.get(_probe.options(**er.task_options()).remote(False))
    assert env == er.THREAD_ENV and nb_threads == 1  # torch's threads: the slow test below
    assert local_ray.get_runtime_context().gcs_address.startswith("127.0.0.1:")
    if sys.platform.startswith("linux"):
        listening = _listening_addresses(_reaper.descendants(os.getpid()))
        assert listening, "found no listening socket of the Ray processes"
        assert {a for a, _ in listening} <= {"127.0.0.1"}, listening


def _listening_addresses(pids):
    """(ip, port) of the IPv4/IPv6 TCP sockets in LISTEN state owned by ``pids`` (/proc)."""
    inodes = set()
    for p in pids:
        try:
            for fd in os.listdir(f"/proc/{p}/fd"):
                link = os.readlink(f"/proc/{p}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue
    out = set()
    for f, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        try:
            lines = Path(f).read_text().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            parts = ln.split()
            if parts[3] != "0A" or parts[9] not in inodes:  # 0A: LISTEN
                continue
            ip_hex, port_hex = parts[1].split(":")
            if v6:  # only the two loopback forms are spelled out
                v6_names = {"0" * 24 + "01000000": "::1", "0" * 16 + "FFFF0000" + "0100007F": "127.0.0.1"}
                ip = v6_names.get(ip_hex, ip_hex)
            else:
                ip = ".".join(str(int(ip_hex[i : i + 2], 16)) for i in (6, 4, 2, 0))
            out.add((ip, int(port_hex, 16)))
    return out


@needs_ray
@linux
def test_killed_worker_is_retried_rows_equal_local(local_ray, small, tmp_path):
    """The Ray backend's rows equal the local backend's, every column, keyed by (scenario,
    controller, episode), even with a Ray worker process killed (SIGKILL, the stand-in for a
    lost node) mid-episode: its task is resubmitted and every row arrives exactly once.
    (The same comparison without a kill, and with two controllers: the slow
    test_ray_rows_equal_local_rows.)"""
    sets = load_scenarios([small])
    killed = []

    def killer():  # kill the first worker seen running an episode task
        t_end = time.monotonic() + 120
        while not killed and time.monotonic() < t_end:
            for p in _reaper.descendants(os.getpid()):
                try:
                    title = Path(f"/proc/{p}/cmdline").read_bytes().split(b"\0")[0]
                except OSError:
                    continue
                if title.startswith(b"ray::_episode"):
                    os.kill(p, signal.SIGKILL)
                    killed.append(p)
                    return
            time.sleep(0.02)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    res = evaluate(sets, ["open_loop"], tmp_path / "k", episodes=2, max_steps=30, progress=False,
                   plots=False, backend="ray")  # fmt: skip
    th.join(5)
    assert killed, "no episode task was seen running"
    got = _keyed(res.csv_path)
    ref = _local_rows(sets, ["open_loop"], 2, 30)
    assert set(got) == set(ref) and all(got[k] == ref[k] for k in ref)


# --- slow: a driver killed and restarted (CLI subprocesses) -------------------------------
def _alive(procs):
    return {p: st for p, st in procs.items() if _reaper.start_time(p) == st}


def _comm(pid):
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


def _wait_gone(procs, timeout=30.0):
    t_end = time.monotonic() + timeout
    while _alive(procs) and time.monotonic() < t_end:
        time.sleep(0.2)
    return _alive(procs)


@pytest.mark.slow
@needs_ray
@linux
def test_killed_driver_resumes_without_loss_and_leaves_no_ray_processes(small, tmp_path):
    out = tmp_path / "d"
    cmd = [sys.executable, "-m", "rover_slip_env.cli", "eval", "--scenarios", str(small), "--controllers",
           ",".join(CTRLS), "--episodes", "3", "--max-steps", "40", "--out", str(out), "--backend", "ray",
           "--workers", "2", "--no-progress", "--no-plots"]  # fmt: skip
    csv_path = out / "episodes.csv"

    def data_lines():
        return csv_path.read_text().count("\n") - 1 if csv_path.exists() else 0

    drv = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    seen: dict[int, str] = {}
    t_end = time.monotonic() + 240
    while data_lines() < 3 and drv.poll() is None and time.monotonic() < t_end:
        seen.update(_reaper.descendants(drv.pid))
        time.sleep(0.1)
    seen.update(_reaper.descendants(drv.pid))
    assert drv.poll() is None, "the driver finished before it could be killed"
    names = {_comm(p) for p in seen}
    os.kill(drv.pid, signal.SIGKILL)
    drv.wait()
    assert {"raylet", "gcs_server"} <= names, names  # what is killed is a Ray instance
    before = _keyed(csv_path)
    assert 3 <= len(before) < 12
    assert not _wait_gone(seen), "Ray processes outlived the killed driver"
    # restarted: runs only what is missing, loses nothing
    seen = {}
    drv = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    while drv.poll() is None:
        seen.update(_reaper.descendants(drv.pid))
        time.sleep(0.1)
    log = drv.stdout.read()
    assert drv.returncode == 0, log[-3000:]
    assert f"{12 - len(before)} episodes run, {len(before)} already done" in log
    assert seen and not _wait_gone(seen, 20), "Ray processes outlived the finished driver"
    got = _keyed(csv_path)
    ref = _local_rows(load_scenarios([small]), CTRLS, 3, 40)
    assert set(got) == set(ref) and all(got[k] == ref[k] for k in ref)
    assert all(got[k] == before[k] for k in before)


# --- train/sweep.py -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def sweep_mod():
    pytest.importorskip("yaml")
    import importlib.util

    spec = importlib.util.spec_from_file_location("rover_slip_sweep", ROOT / "train" / "sweep.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sweep_plan_and_its_errors(sweep_mod, tmp_path):
    sw = sweep_mod
    assert (
        sw.parse_seeds("0..3") == [0, 1, 2, 3]
        and sw.parse_seeds("5,1") == [5, 1]
        and sw.parse_seeds("7") == [7]
    )
    for bad in ("3..1", "a..b", "1,1", ""):
        with pytest.raises(UserError, match="--seeds"):
            sw.parse_seeds(bad)
    grid = tmp_path / "grid.yml"
    grid.write_text("learning_rate: [3.0e-4, lin_1e-4]\nn_epochs: [2, 4, 8]\n")
    args = sw.build_parser().parse_args(
        ["--env", "RoverSlip/FlatTraction-v0", "--seeds", "0..1", "--hyperparams-grid", str(grid), "-f", "L"]
        + ["--hyperparams", "n_envs=4"]
    )
    trials = sw.plan(args)
    assert len(trials) == 2 * 3 * 2 and len({t["name"] for t in trials}) == 12
    t = trials[3]  # grid point 1 (lr 3e-4, n_epochs 4), seed 1; every override reaches train.py
    assert t["point"] == {"learning_rate": 3.0e-4, "n_epochs": 4} and t["seed"] == 1
    hp = t["argv"][t["argv"].index("--hyperparams") + 1 :]
    assert hp == ["n_envs=4", "learning_rate=0.0003", "n_epochs=4"]
    assert t["argv"][t["argv"].index("--run-name") + 1] == "RoverSlip-FlatTraction-v0_g1_s1"
    grid.write_text("learning_rat: [3.0e-4]\n")  # train.py's own validation, before anything runs
    with pytest.raises(UserError, match="learning_rat"):
        sw.plan(args)
    grid.write_text("n_epochs: 4\n")
    with pytest.raises(UserError, match=r"grid.yml: 'n_epochs' must be a non-empty list"):
        sw.plan(args)
    args.hyperparams_grid, args.train_args = None, "--seed 3"
    with pytest.raises(UserError, match="--seed is set by the sweep"):
        sw.plan(args)


@pytest.mark.slow
@needs_ray
def test_two_trial_sweep_writes_two_complete_run_folders(tmp_path):
    pytest.importorskip("stable_baselines3")
    import yaml

    logs = tmp_path / "logs"
    cmd = [sys.executable, "train/sweep.py", "--algo", "ppo", "--env", "RoverSlip/FlatTraction-v0", "--seeds",
           "0..1", "-n", "2048", "-f", str(logs), "--workers", "2", "--no-progress", "--hyperparams",
           "n_envs=4", "n_steps=128", "batch_size=256", "n_epochs=2", "--train-args",
           "--eval-freq 1024 --eval-episodes 2 --n-eval-envs 2 --save-freq 1024 -v 0 "
           "--env-kwargs max_episode_steps=40"]  # fmt: skip
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    runs = sorted((logs / "ppo").iterdir())
    assert [p.name for p in runs] == ["RoverSlip-FlatTraction-v0_s0", "RoverSlip-FlatTraction-v0_s1"]
    for seed, run in enumerate(runs):  # what a local train.py run writes
        for f in ("model.zip", "vecnormalize.npz", "config.yml", "evaluations.npz", "monitor.csv"):
            assert (run / f).exists(), (run, f)
        for f in (
            "best/best_model.zip",
            "best/vecnormalize.npz",
            "checkpoints/rl_model_2048_steps.zip",
            "checkpoints/rl_model_vecnormalize_2048_steps.npz",
        ):
            assert (run / f).exists(), (run, f)
        cfg = yaml.safe_load((run / "config.yml").read_text())
        assert cfg["status"] == "finished" and cfg["num_timesteps"] == 2048 and cfg["seed"] == seed
        assert cfg["hyperparams"]["n_envs"] == 4 and cfg["env_kwargs"]["max_episode_steps"] == 40
    summary = (logs / "sweep" / "summary.md").read_text()
    assert summary.count("| finished | 2048 |") == 2 and "| 0 | - | 2/2 |" in summary
    assert (logs / "sweep" / "learning_curve.png").stat().st_size > 0
    # the same command again: both finished, nothing retrained, folders untouched
    stamp = {run / "model.zip": (run / "model.zip").stat().st_mtime_ns for run in runs}
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and r.stdout.count("skipped (finished)") == 2, r.stdout[-2000:]
    assert all(p.stat().st_mtime_ns == t for p, t in stamp.items())
