"""Hand-set per-wheel rate distributions on the traction set's traps (issue 11): can an uneven
or a uniform cut beat open loop? Episode 0 of each named scenario; prints where each run ends.

    PYTHONPATH=. python benchmarks/traction_rate_distributions.py coupled \
        trap-iares-trap_dlr_mars_simulant,trap-iares-trap_sandy_loam_michigan

E/m here is energy over the x travelled (not the harness's path length).
"""

import sys

import numpy as np

from rover_slip_env.tools.evaluate import episode_seed, load_scenarios, make_env, with_model

DISTRIBUTIONS = {  # wheel order FL, FR, ML, MR, RL, RR
    "open": [1, 1, 1, 1, 1, 1],
    "front0.5": [0.5, 0.5, 1, 1, 1, 1],
    "front0.2": [0.2, 0.2, 1, 1, 1, 1],
    "rear0.5": [1, 1, 1, 1, 0.5, 0.5],
    "half": [0.5] * 6,
}


def main(model: str, names: list[str]) -> None:
    sets = with_model(load_scenarios(["traction"]), model)
    for sc in [s for st in sets for s in st.scenarios if s.name in names]:
        for label, rates in DISTRIBUTIONS.items():
            env = make_env(sc)
            _obs, info = env.reset(seed=episode_seed(sc.seed, 0))
            a = np.array(rates, np.float32)
            energy, x0 = 0.0, info["pose"][0]
            while True:
                _obs, _r, term, trunc, info = env.step(a)
                energy += info["energy"]
                if term or trunc:
                    break
            x = info["pose"][0]
            end = info["termination"] or "truncated"
            print(
                f"{sc.name:42s} {label:9s} x={x:6.2f} m t={info['sim_time']:6.1f} s "
                f"E/m={energy / max(x - x0, 1e-3):7.0f} J/m "
                f"max sinkage={info['max_sinkage'] * 1e3:5.1f} mm {end}",
                flush=True,
            )
            env.close()


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "coupled", sys.argv[2].split(","))
