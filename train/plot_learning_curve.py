"""Learning curve of a train/train.py run: EvalCallback returns and success rate, training
episode returns (monitor.csv and resume_*.monitor.csv), against environment steps.

    python train/plot_learning_curve.py logs/ppo/RoverSlip-SlopeClimb-v0_1 --out curve.png

Prints the evaluation table (steps, mean +- std return, success rate, episode length) as
markdown too (``--markdown FILE`` writes it).
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def load_evaluations(run_dir: Path) -> dict[str, np.ndarray] | None:
    p = Path(run_dir) / "evaluations.npz"
    if not p.exists():
        return None
    d = np.load(p)
    out = {k: d[k] for k in d.files}
    return out


def _read_monitor(p: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    with open(p, encoding="utf-8") as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    r = np.array([float(x["r"]) for x in rows])
    ln = np.array([float(x["l"]) for x in rows])
    succ = np.array([x.get("is_success", "") in ("True", "1", "1.0") for x in rows], dtype=float)
    return r, ln, succ


def load_monitor(run_dir: Path) -> dict[str, np.ndarray] | None:
    """Training episodes of every session of a run: ``monitor.csv`` (from step 0) then each
    ``resume_<step>.monitor.csv`` (from that step); ``steps`` is the env step at episode end
    (approximate: episode lengths summed over the parallel envs)."""
    run_dir = Path(run_dir)
    parts = []
    if (run_dir / "monitor.csv").exists():
        parts.append((0, run_dir / "monitor.csv"))
    for p in run_dir.glob("resume_*.monitor.csv"):
        m = re.fullmatch(r"resume_(\d+)\.monitor\.csv", p.name)
        if m:
            parts.append((int(m.group(1)), p))
    rs, ls, ss, ts = [], [], [], []
    for start, p in sorted(parts):
        r, ln, succ = _read_monitor(p)
        rs.append(r)
        ls.append(ln)
        ss.append(succ)
        ts.append(start + np.cumsum(ln))
    if not parts or not sum(len(r) for r in rs):
        return None
    return {
        "r": np.concatenate(rs),
        "l": np.concatenate(ls),
        "steps": np.concatenate(ts),
        "success": np.concatenate(ss),
    }


def resume_steps(run_dir: Path) -> list[int]:
    """Steps at which the run was resumed (from its config.yml history)."""
    p = Path(run_dir) / "config.yml"
    if not p.exists():
        return []
    import yaml

    cfg = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
    return [int(h["from_step"]) for h in cfg.get("history") or [] if int(h.get("from_step", 0)) > 0]


def eval_table(ev: dict[str, np.ndarray]) -> str:
    lines = [
        "| steps | mean return | std | success rate | mean episode length |",
        "|---|---|---|---|---|",
    ]
    succ = ev.get("successes")
    for i, t in enumerate(ev["timesteps"]):
        r = ev["results"][i]
        s = f"{np.mean(succ[i]):.0%}" if succ is not None and len(succ) > i else "-"
        lines.append(
            f"| {int(t)} | {np.mean(r):.2f} | {np.std(r):.2f} | {s} | {np.mean(ev['ep_lengths'][i]):.0f} |"
        )
    return "\n".join(lines) + "\n"


def plot(run_dir: Path, out: Path, title: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ev, mon = load_evaluations(run_dir), load_monitor(run_dir)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True, constrained_layout=True)
    if mon is not None and len(mon["r"]):
        w = max(1, min(100, len(mon["r"]) // 10))
        k = np.ones(w) / w
        if len(mon["r"]) >= w:
            ax.plot(mon["steps"][w - 1 :], np.convolve(mon["r"], k, "valid"), color="0.6", lw=1,
                    label=f"training episodes (running mean of {w})")  # fmt: skip
            ax2.plot(mon["steps"][w - 1 :], np.convolve(mon["success"], k, "valid"), color="0.6", lw=1,
                     label="training episodes")  # fmt: skip
    if ev is not None and len(ev["timesteps"]):
        t = ev["timesteps"]
        m, s = ev["results"].mean(1), ev["results"].std(1)
        ax.plot(
            t,
            m,
            "o-",
            color="C0",
            ms=3,
            label=f"evaluation ({ev['results'].shape[1]} episodes, deterministic)",
        )
        ax.fill_between(t, m - s, m + s, color="C0", alpha=0.2)
        if "successes" in ev and len(ev["successes"]):
            ax2.plot(t, ev["successes"].mean(1), "o-", color="C0", ms=3, label="evaluation")
    for k, step in enumerate(resume_steps(run_dir)):
        for a in (ax, ax2):
            a.axvline(step, color="C3", lw=0.8, ls="--", label="resumed (--resume)" if k == 0 else None)
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax2.set_ylabel("success rate")
    ax2.set_xlabel("environment steps")
    ax2.set_ylim(-0.05, 1.05)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8, loc="lower right")
    ax.set_title(title or str(run_dir), fontsize=9)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="train/plot_learning_curve.py", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--out", default=None, help="PNG (default: <run_dir>/learning_curve.png)")
    p.add_argument("--title", default=None)
    p.add_argument("--markdown", default=None, help="also write the evaluation table to this file")
    a = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    run = Path(a.run_dir)
    out = plot(run, Path(a.out) if a.out else run / "learning_curve.png", a.title)
    ev = load_evaluations(run)
    if ev is not None:
        table = eval_table(ev)
        print(table)
        if a.markdown:
            Path(a.markdown).write_text(table, encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
