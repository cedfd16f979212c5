"""Per-metre figures of the evaluation summary are undefined ('-') when nothing moved, never a
large number from dividing by a vanishing distance."""

from rover_slip_env.tools.evaluate import MIN_MEAN_DISTANCE, _agg, _line


def _row(distance_m, energy_J=55.0):
    return {
        "energy_J": str(energy_J),
        "distance_m": str(distance_m),
        "cost_of_transport": "nan",
        "success": "0",
        "blocked": "1",
        "mean_slip": "1.0",
        "mean_slip_dist": "1.0",
        "max_sinkage_m": "0.05",
        "lateral_drift_m": "0",
        "drift_per_m": "nan",
        "time_s": "5",
        "mean_command": "1",
    }


def test_energy_per_metre_undefined_without_motion():
    still = _agg([_row(0.0004)] * 3)  # 1.2 mm in three episodes: 55 J / 0.0012 m would be 137,500 J/m
    assert still["energy_per_m"] != still["energy_per_m"]  # NaN
    assert "| - |" in _line("set", "ctrl", still)
    moved = _agg([_row(0.5)] * 3)
    assert moved["energy_per_m"] == 3 * 55.0 / 1.5
    edge = _agg([_row(MIN_MEAN_DISTANCE)] * 2)
    assert edge["energy_per_m"] == 55.0 / MIN_MEAN_DISTANCE
