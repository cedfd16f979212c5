"""Quadrature error of the stress law against adaptive quadrature, by Gauss-Legendre order.

Run from the repository root: ``python docs/stress_law_quadrature.py``. Uses the independent
reference of ``tests/test_wong_reece.py`` (the stresses re-implemented in Python, integrated
by ``scipy.integrate.quad`` at epsrel 1e-12) on its soils and cases, and prints the largest
error of (Fz, Ft, Fl, torque) over all of them, relative to the largest of the four
components of each case, for several orders per segment (the law uses ``ORDER``).
"""

import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_wong_reece import B10, CASES, R10, SOILS, _reference  # noqa: E402

from rover_slip_env.physics.wong_reece import ORDER, _run  # noqa: E402

warnings.simplefilter("ignore")
refs = {k: [_reference(s, R10, B10, *c)[0] for c in CASES] for k, s in SOILS.items()}
print(f"law ORDER = {ORDER}; {len(SOILS)} soils x {len(CASES)} cases")
print("| nodes per segment | max error / max component | worst soil |")
print("|---|---|---|")
for order in (6, 8, 10, 12, 16, 20):
    worst, where = 0.0, ""
    for k, soil in SOILS.items():
        for c, ex in zip(CASES, refs[k], strict=True):
            r = _run(soil, R10, B10, 0.0, c[0], c[1], c[2], c[3], 9.81, 1e-3, True, "displacement", order)
            got = np.array([float(r.Fn), float(r.Ft), float(r.Fl), float(r.torque)])
            e = float(np.max(np.abs(got - ex)) / np.max(np.abs(ex)))
            if e > worst:
                worst, where = e, k
    print(f"| {order} | {worst:.2e} | {where} |")
