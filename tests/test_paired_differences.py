"""The paired-difference table of the evaluation summary (controller - open_loop, same seeds)."""

import numpy as np

from rover_slip_env.tools.evaluate import paired_differences, summary_tables


def _row(scn, ctrl, ep, success, e_per_m, slip, dist=1.0):
    return {
        "set": "s", "scenario": scn, "group": "g", "controller": ctrl, "episode": str(ep),
        "success": "1" if success else "0", "blocked": "0", "energy_per_m": f"{e_per_m}",
        "energy_J": f"{e_per_m * dist}", "distance_m": f"{dist}", "mean_slip": f"{slip}",
        "cost_of_transport": "1", "termination": "goal",
    }


def test_paired_differences_mean_and_ci():
    rng = np.random.default_rng(3)
    rows, de = [], []
    for k in range(40):
        e0, e1 = 400 + 50 * rng.random(), 380 + 50 * rng.random()
        rows += [_row(f"a{k}", "open_loop", 0, k % 2, e0, 0.3), _row(f"a{k}", "ctl", 0, 1, e1, 0.25)]
        de.append(e1 - e0)
    # an unpaired episode (no open-loop twin) is ignored
    rows.append(_row("lonely", "ctl", 0, 0, 1e6, 0.9))
    line = [x for x in paired_differences(rows) if x.startswith("| s | ctl")][0]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2].startswith("+0.5 [") and cells[2].endswith("(n 40)")  # 20 of 40 pairs gained
    mean = float(cells[3].split()[0])
    lo, hi = (float(v) for v in cells[3].split("[")[1].split("]")[0].split(","))
    assert mean == float(f"{np.mean(de):.3g}")
    sem = np.std(de, ddof=1) / np.sqrt(len(de))
    assert lo < mean < hi and abs((hi - lo) / (2 * 1.96 * sem) - 1) < 0.25  # ~ normal CI width
    assert cells[4].startswith("-0.05 (n 40)")  # constant slip difference: no interval
    assert "Paired differences against open_loop" in summary_tables(rows)
