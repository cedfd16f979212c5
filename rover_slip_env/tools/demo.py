"""``rover-slip demo``: the paper's blocking scenario, no downloads, a few seconds.

:func:`run_demo` drives RoverSlip/ObstacleCrossing-v0 (IARES on the paper's dry sand, a
0.06 m step across its path at x = 4 m) with every wheel at its rate limit until the episode
ends (the front wheels stall at the step edge with slip 1, so the rover is reported blocked
after ``immobilised_time``), shows a tqdm progress bar, prints a summary and saves a figure:
the side profile with the trajectory and the final wheel positions, and slip and sinkage of
every wheel against time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["DEFAULT_OUT", "main", "policy_path", "run_demo"]

ENV_ID = "RoverSlip/ObstacleCrossing-v0"


def policy_path() -> Path:
    """The PPO traction policy shipped with the package (``assets/policy/model.zip``)."""
    return Path(__file__).resolve().parent.parent / "assets" / "policy" / "model.zip"


def _policy_setup(policy: str | Path) -> tuple[str, str, dict]:
    """(controller spec, env id, env kwargs) from a model zip and the config.yml beside it."""
    import yaml

    path = Path(policy)
    if not path.is_file():
        raise FileNotFoundError(f"policy {str(path)!r} does not exist (expected an SB3 model .zip)")
    cfg_file = path.with_name("config.yml")
    cfg = yaml.safe_load(cfg_file.read_text()) if cfg_file.is_file() else {}
    algo = str(cfg.get("algo", "ppo")).lower()
    return f"{algo}:{path}", cfg.get("env_id", ENV_ID), dict(cfg.get("env_kwargs") or {})


DEFAULT_OUT = "results/demo.png"


def run_demo(
    out: str | Path | None = DEFAULT_OUT,
    steps: int | None = None,
    seed: int = 0,
    progress: bool = True,
    policy: str | Path | None = None,
    trust_pickle: bool = False,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """Run the demo episode; returns the summary (and writes the figure to ``out`` unless None).

    ``steps``: at most this many steps (default: the env's max_episode_steps); the episode
    stops earlier when it terminates. ``env_kwargs`` go to ``gymnasium.make``. ``policy``: an
    SB3 model zip (e.g. :func:`policy_path`); it then drives its own task (the env id and
    kwargs of the ``config.yml`` beside it) instead of full forward on the blocking step.
    ``trust_pickle`` lets the policy load pickled files beside it (which runs code from them).
    """
    import gymnasium as gym
    from tqdm.auto import tqdm

    import rover_slip_env  # noqa: F401  (registers the ids)

    env_id, ctrl = ENV_ID, None
    if policy is not None:
        from ..controllers import make_controller

        spec, env_id, kw = _policy_setup(policy)
        env_kwargs = {**kw, **env_kwargs}
    env = gym.make(env_id, **env_kwargs)
    if policy is not None:
        ctrl = make_controller(spec, env, trust_pickle=trust_pickle)
    core = env.unwrapped.core
    limit = steps if steps is not None else env.spec.max_episode_steps
    obs, info = env.reset(seed=seed)
    if ctrl is not None:
        ctrl.reset(info, obs)
    x0 = info["pose"].copy()
    t, slip, sink, xs, zs = (
        [0.0],
        [core.slip[0].copy()],
        [core.sinkage[0].copy()],
        [x0[0]],
        [core.placement.origin[0, 2]],
    )
    action = np.ones(env.action_space.shape, dtype=np.float32)  # full forward on every wheel
    end = "time limit"
    with tqdm(
        total=limit,
        desc="demo: IARES on dry sand vs a 0.06 m step" if ctrl is None else f"demo: {env_id}, policy",
        unit="step",
        disable=not progress,
    ) as bar:
        for _ in range(limit):
            obs, r, term, trunc, info = env.step(action if ctrl is None else ctrl.act(obs))
            t.append(info["sim_time"])
            slip.append(core.slip[0].copy())
            sink.append(core.sinkage[0].copy())
            xs.append(info["pose"][0])
            zs.append(core.placement.origin[0, 2])
            bar.update(1)
            bar.set_postfix(x=f"{info['pose'][0]:.2f} m", slip=f"{info['mean_slip']:.2f}")
            if term or trunc:
                end = (
                    "blocked"
                    if info["blocked"]
                    else "goal reached"
                    if info["is_success"]
                    else "tipped"
                    if info["tipped"]
                    else "left the map"
                    if info["out_of_map"]
                    else "truncated"
                )
                break
        if bar.total != bar.n:  # ended before the step limit: the bar ends at the steps run
            bar.total = bar.n
            bar.refresh()
    slip_a, sink_a = np.array(slip), np.array(sink)
    summary = {
        "env_id": env_id,
        "controller": "full forward" if ctrl is None else ctrl.name,
        "rover": core.rover.name,
        "soil": info["soil"],
        "terrain": info["terrain"],
        "steps": len(t) - 1,
        "sim_time_s": float(t[-1]),
        "distance_m": float(np.hypot(*(info["pose"][:2] - x0[:2]))),
        "mean_slip": float(np.mean(np.abs(slip_a[1:]))) if len(t) > 1 else 0.0,
        "max_sinkage_m": float(sink_a.max()),
        "blocked": bool(info["blocked"]),
        "end": end,
        "figure": None,
    }
    print(
        f"demo summary: {summary['rover']} on {summary['soil']} ({summary['terrain']}): "
        f"distance {summary['distance_m']:.2f} m in {summary['sim_time_s']:.1f} s, mean slip "
        f"{summary['mean_slip']:.2f}, max sinkage {1e3 * summary['max_sinkage_m']:.1f} mm, "
        f"blocked: {'yes' if summary['blocked'] else 'no'} ({end})"
    )
    if out is not None:
        summary["figure"] = str(
            _figure(out, env, np.array(t), np.array(xs), np.array(zs), slip_a, sink_a, summary)
        )
        print(f"figure: {summary['figure']}")
    env.close()
    return summary


def _figure(out, env, t, xs, zs, slip, sink, summary):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..physics import WHEEL_NAMES

    core = env.unwrapped.core
    d = core.render_data(0)
    fig = Figure(figsize=(9, 7), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax1, ax2, ax3 = fig.subplots(3, 1, gridspec_kw={"height_ratios": (1.3, 1, 1)})
    ter = d.terrain
    px = np.linspace(max(ter.extent[0], xs.min() - 1.0), min(ter.extent[1], xs.max() + 2.5), 600)
    pz = ter.height(px, np.zeros_like(px))
    ax1.fill_between(px, pz, pz.min() - 0.15, color="burlywood", alpha=0.6, lw=0)
    ax1.plot(px, pz, color="saddlebrown", lw=1.5, label="terrain (y = 0)")
    ax1.plot(xs, zs, ".-", color="tab:red", ms=3, lw=1, label="body reference B")
    th = np.linspace(0, 2 * np.pi, 60)
    R = d.wheel_radius
    for i in (0, 2, 4):
        h = d.hubs[i]
        ax1.plot(h[0] + R * np.cos(th), h[2] + R * np.sin(th), color="0.2", lw=1.2)
    ax1.plot(d.hubs[[0, 2, 4], 0], d.hubs[[0, 2, 4], 2], color="k", lw=2)
    F = np.einsum("wk,wkj->wj", d.forces, d.frames)
    sc = 0.3 / (d.weight / 6.0)
    for i in (0, 2, 4):
        c = d.contacts[i]
        ax1.annotate(
            "",
            xy=(c[0] + F[i, 0] * sc, c[2] + F[i, 2] * sc),
            xytext=(c[0], c[2]),
            arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.5),
        )
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("z [m]")
    ax1.legend(loc="upper left", fontsize=8)
    # two short lines (a one-line title is wider than the canvas and gets clipped)
    ax1.set_title(
        f"{summary['rover']} on {summary['soil']}, {summary['terrain']}: {summary['distance_m']:.2f} m, "
        f"{'BLOCKED' if summary['blocked'] else summary['end']}\n"
        f"mean slip {summary['mean_slip']:.2f}, max sinkage {1e3 * summary['max_sinkage_m']:.0f} mm "
        "(arrows: ground forces, 0.3 m = M g / 6)",
        fontsize=9,
    )
    for i, name in enumerate(WHEEL_NAMES):
        ax2.plot(t, slip[:, i], label=name, lw=1.2)
        ax3.plot(t, 1e3 * sink[:, i], label=name, lw=1.2)
    ax2.set_ylabel("slip [-]")
    ax2.set_ylim(-0.05, 1.05)
    ax2.legend(ncol=6, fontsize=7, loc="lower right")
    ax3.set_ylabel("sinkage [mm]")
    ax3.set_xlabel("time [s]")
    for ax in (ax2, ax3):
        ax.grid(alpha=0.3)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def build_parser(prog: str = "rover-slip demo"):
    from ..cli import subcommand_parser

    p = subcommand_parser(
        prog,
        "Drive RoverSlip/ObstacleCrossing-v0 (the paper's rover on its dry sand against a 0.06 m step) "
        "with every wheel at full rate until the episode ends, print a summary and save a picture; "
        "or drive an SB3 policy on its own task (--policy). A few seconds (more on the first run, "
        "while numba compiles its cache).",
    )
    p.add_argument("--out", default=DEFAULT_OUT, help="picture to write (PNG; its folder is created)")
    p.add_argument("--seed", type=int, default=0, help="reset seed of the episode")
    p.add_argument(
        "--steps", type=int, default=None, help="at most this many steps (default: the env's limit)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figure", action="store_true", help="summary only, no picture (no matplotlib needed)")
    p.add_argument(
        "--policy",
        nargs="?",
        const="shipped",
        default=None,
        help="drive with an SB3 model .zip instead (no value: the shipped PPO slope-climbing policy; "
        "needs the train extra)",
    )
    p.add_argument(
        "--model",
        choices=["edres", "coupled"],
        default=None,
        help="rover model (default: the env id's; the demo's id is -v0, EDRES)",
    )
    from ..serialization import TRUST_PICKLE_HELP

    p.add_argument("--trust-pickle", action="store_true", help=TRUST_PICKLE_HELP + " (--policy files)")
    return p


def main(argv=None, prog: str = "rover-slip demo") -> int:
    from .._cli import UserError, run

    a = build_parser(prog).parse_args(argv)

    def go():
        if a.steps is not None and a.steps < 1:
            raise UserError(f"--steps {a.steps}: must be an integer >= 1")
        if not a.no_figure:
            import matplotlib  # noqa: F401  (a missing plots extra is reported before the episode runs)
        policy = policy_path() if a.policy == "shipped" else a.policy
        if policy is not None and not Path(policy).is_file():
            raise UserError(
                f"--policy {str(policy)!r}: no such file (expected an SB3 model .zip, or --policy alone "
                "for the shipped policy)"
            )
        run_demo(
            out=None if a.no_figure else a.out,
            steps=a.steps,
            seed=a.seed,
            progress=not a.no_progress,
            policy=policy,
            trust_pickle=a.trust_pickle,
            **({} if a.model is None else {"model": a.model}),
        )

    return run(prog, go)


if __name__ == "__main__":  # pragma: no cover
    import sys

    sys.exit(main(prog="python -m rover_slip_env.tools.demo"))
