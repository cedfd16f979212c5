"""Side-by-side table of two `rover-slip eval` runs of the same scenarios (e.g. -v0 and -v1):
per set (and group), controller and model: episodes, success, energy per metre, mean slip,
max sinkage, share of episodes outside the contact model, plus each run's paired differences
against open_loop (bootstrap CI).

    python benchmarks/eval_side_by_side.py v0=results/eval_v0 v1=results/eval_v1 [--groups]
"""

import argparse
import math
from pathlib import Path

from rover_slip_env.tools.evaluate import _agg, _ordered, paired_differences, read_rows


def _g(x, f):
    return "-" if not math.isfinite(x) else format(x, f)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="LABEL=FOLDER (a folder holding episodes.csv)")
    p.add_argument("--groups", action="store_true", help="also per group")
    a = p.parse_args(argv)
    runs = []
    for spec in a.runs:
        label, _, folder = spec.partition("=")
        runs.append((label, read_rows(Path(folder) / "episodes.csv", repair=False)))
    keys = ["set"] + (["group"] if a.groups else [])
    cols = "controller | model | episodes | success | energy/m (J/m) | mean slip | max sinkage (mm)"
    cols += " | outside model"
    print("| " + " | ".join(keys) + " | " + cols + " |")
    print("|---" * (len(keys) + 8) + "|")
    allrows = [r for _, rows in runs for r in rows]
    for kv in _ordered(tuple(r[k] for k in keys) for r in allrows):
        ordered = sorted(allrows, key=lambda r: r["controller"] != "open_loop")
        for c in _ordered(r["controller"] for r in ordered):
            for label, rows in runs:
                sub = [r for r in rows if tuple(r[k] for k in keys) == kv and r["controller"] == c]
                if not sub:
                    continue
                m = _agg(sub)
                print(
                    f"| {' | '.join(kv)} | {c} | {label} | {m['n']} | {_g(m['success'], '.0%')} "
                    f"| {_g(m['energy_per_m'], '.0f')} | {_g(m['mean_slip'], '.3f')} "
                    f"| {_g(m['max_sinkage_mm'], '.1f')} | {_g(m['outside'], '.0%')} |"
                )
    for label, rows in runs:
        print(f"\n### {label}\n")
        print("\n".join(paired_differences(rows)[4:]))


if __name__ == "__main__":
    main()
