"""The evaluation's success plot is laid out for reading: no row left to the legend alone."""

import json

import pytest

pytest.importorskip("matplotlib")


def _rows(rovers):
    rows = []
    for rover in rovers:
        for h in (0.25, 0.5, 0.75):
            for soil in ("dry_sand", "marssim_sand"):
                for c in ("open_loop", "slip_control"):
                    rows.append(
                        dict(
                            controller=c,
                            rover=rover,
                            env_id="RoverSlip/ObstacleCrossing-v0",
                            soil=soil,
                            params=json.dumps({"step_height_R": h, "soil": soil}),
                            success="1" if h < 0.5 else "0",
                        )
                    )
    return rows


@pytest.mark.parametrize("n_panels, n_rows", [(1, 1), (3, 1), (4, 2), (6, 2)])
def test_success_plot_has_one_row_per_three_panels(tmp_path, n_panels, n_rows):
    from matplotlib.image import imread

    from rover_slip_env.tools.evaluate import write_plots

    (p,) = write_plots(_rows([f"rover{i}" for i in range(n_panels)]), tmp_path)
    h, w = imread(p).shape[:2]
    # each panel row is 2.9 in high; a legend-only row (the old layout for 3 panels) would
    # add one more
    ncol = min(3, n_panels)
    spare = n_rows * ncol > n_panels  # the legend then sits in a spare cell, else in a margin
    dpi = w / (4.0 * ncol + (0.0 if spare else 2.4))
    assert h / dpi == pytest.approx(2.9 * n_rows, rel=0.02)
