"""SIGKILL train/train.py at random times during frequent checkpoint saves; then --resume must work.

    python benchmarks/kill_train.py 5               # 5 kills, a save every 128 steps
    SAVE_FREQ=4 python benchmarks/kill_train.py 6   # a save every env step

Prints, per kill, the number of checkpoint zips, the newest, and any empty or temporary file
left behind (there must be none); then a final --resume must exit 0. Writes under /tmp/i15kill.
"""

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # the checkout
env = {**os.environ, "PYTHONPATH": str(ROOT)}
rng = random.Random(0)
log = Path("/tmp/i15kill/logs")
shutil.rmtree(log, ignore_errors=True)
args = [
    sys.executable,
    str(ROOT / "train/train.py"),
    "-f",
    str(log),
    "--run-name",
    "k",
    "--no-progress-bar",
    "-v",
    "0",
    "--eval-freq",
    "-1",
    "--no-tensorboard",
    "--env-kwargs",
    "max_episode_steps=40",
    "--hyperparams",
    "n_envs=4",
    "n_steps=32",
    "batch_size=64",
    "n_epochs=1",
    "--save-freq",
    os.environ.get("SAVE_FREQ", "128"),
    "-n",
    "100000",
]
run = log / "ppo" / "k"
results = []
for i in range(int(sys.argv[1]) if len(sys.argv) > 1 else 5):
    cmd = (
        args
        if i == 0
        else [
            sys.executable,
            str(ROOT / "train/train.py"),
            "--resume",
            str(run),
            "--no-progress-bar",
            "-v",
            "0",
        ]
    )
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(rng.uniform(25, 45))
    p.send_signal(signal.SIGKILL)
    p.wait()
    ck = run / "checkpoints"
    zips = sorted(ck.glob("rl_model_*_steps.zip"), key=lambda q: int(q.name.split("_")[2]))
    empty = [z.name for z in ck.iterdir() if z.stat().st_size == 0]
    tmps = [z.name for z in ck.iterdir() if z.name.endswith(".tmp")]
    results.append((i, len(zips), zips[-1].name if zips else None, empty, tmps))
    print(results[-1], p.stderr.read()[-300:], flush=True)
# final: resume to a small total beyond the newest checkpoint must succeed
r = subprocess.run(
    [
        sys.executable,
        str(ROOT / "train/train.py"),
        "--resume",
        str(run),
        "--no-progress-bar",
        "-v",
        "1",
        "-n",
        "100000",
        "--max-minutes",
        "0.2",
    ],
    env=env,
    capture_output=True,
    text=True,
)
print("final resume rc", r.returncode, r.stdout[-400:], r.stderr[-400:])
