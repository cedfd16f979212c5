"""The validation report (``rover-slip validate``): files, contents and the K10 fit."""

import csv
import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from rover_slip_env.physics import available_soils, load_soil, single_wheel  # noqa: E402
from rover_slip_env.tools.validate import default_data_path, write_report  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report")
    path = write_report(out, quick=True)
    assert path == out / "report.md"
    return path


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def _k10_rows() -> dict[str, np.ndarray]:
    with open(default_data_path(), newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_report_and_plots_exist(report):
    out = report.parent
    text = report.read_text()
    assert len(text) > 2000
    images = [line.split("](")[1].rstrip(")") for line in text.splitlines() if line.startswith("![")]
    assert len(images) >= 5
    for name in images:
        png = out / name
        assert png.is_file(), f"the report links {name}, which was not written"
        w, h = _png_size(png)
        assert w >= 400 and h >= 300
        assert png.stat().st_size > 20_000, f"{name} looks empty"
    assert set(images) <= {p.name for p in out.glob("*.png")}


def test_report_mentions_every_soil_and_the_design_check(report):
    text = report.read_text()
    for name in available_soils():
        assert name in text, f"soil {name} missing from the report"
    assert "published check values" in text
    assert "-0.119 | -0.017 | 0.107 | 0.175 | 0.240" in text
    assert "What the model gets wrong" in text
    summary = json.loads((report.parent / "validation.json").read_text())
    assert summary["soils"]["check_max_abs_diff"] < 5e-4
    assert {row["soil"] for row in summary["soils"]["table"]} == set(available_soils())


def test_closed_forms_agree_with_quadrature(report):
    summary = json.loads((report.parent / "validation.json").read_text())
    errs = summary["closed_forms"]["max_rel_err"]
    assert set(errs) == {"normal_force", "compaction_resistance", "shear_force"}
    for name, e in errs.items():
        assert e is not None and 0 <= e < 1e-6, (name, e)
    assert len(set(summary["closed_forms"]["n"])) >= 3  # several sinkage exponents
    for per_soil in summary["closed_forms"]["max_rel_err_by_soil"].values():
        for key in ("normal_force", "compaction_resistance", "shear_force"):
            assert per_soil[key] < 1e-6


def test_k10_fit_json_and_fit_beats_default(report):
    fit = json.loads((report.parent / "k10_fit.json").read_text())
    for key in ("rmse_driving_N", "rmse_braking_N", "rmse_all_N", "weighted_rmse"):
        assert fit[key] is not None and math.isfinite(fit[key]) and fit[key] > 0, key
    d = _k10_rows()
    assert fit["n_points"] == d["slip"].size
    assert fit["n_driving"] + fit["n_braking"] == fit["n_points"]
    assert set(fit["fitted_parameters"]) >= {"k_phi", "c", "phi_deg", "K"}

    # recompute both models independently from the CSV: the fitted soil must do better than
    # the unfitted default on the std-weighted RMSE it minimises, and on the plain RMSE
    base = load_soil("dry_sand")
    fitted = base.replace(**fit["soil"])
    sigma = np.maximum(d["longitudinal_force_std_N"], 0.01)

    def errors(soil):
        dp = single_wheel(soil, 0.058, 0.05, d["normal_load_N"], d["slip"], 0.0, 9.81).drawbar_pull
        e = dp - d["longitudinal_force_N"]
        return float(np.sqrt(np.mean(e**2))), float(np.sqrt(np.mean((e / sigma) ** 2))), e

    rmse_fit, wrmse_fit, e_fit = errors(fitted)
    rmse_def, wrmse_def, _ = errors(base)
    assert wrmse_fit < wrmse_def
    assert rmse_fit < rmse_def
    np.testing.assert_allclose(fit["rmse_all_N"], rmse_fit, rtol=1e-9)
    np.testing.assert_allclose(fit["weighted_rmse"], wrmse_fit, rtol=1e-9)
    np.testing.assert_allclose(fit["rmse_driving_N"], np.sqrt(np.mean(e_fit[d["slip"] > 0] ** 2)), rtol=1e-9)
    np.testing.assert_allclose(fit["rmse_braking_N"], np.sqrt(np.mean(e_fit[d["slip"] < 0] ** 2)), rtol=1e-9)
    np.testing.assert_allclose(fit["default_soil"]["weighted_rmse"], wrmse_def, rtol=1e-9)
    # the report quotes the same numbers
    text = (report.parent / "report.md").read_text()
    assert f"{fit['rmse_driving_N']:.2f}" in text and f"{fit['rmse_braking_N']:.2f}" in text


def test_missing_data_file_is_a_clear_error(tmp_path):
    missing = tmp_path / "no_such_dir" / "wheel.csv"
    out = tmp_path / "out"
    with pytest.raises(FileNotFoundError, match="wheel.csv") as exc:
        write_report(out, data=missing, quick=True)
    assert str(missing) in str(exc.value)
    assert not out.exists()  # nothing half-written


def test_bad_data_file_names_the_column(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("slip,longitudinal_force_N\n0.1,1.0\n")
    with pytest.raises(ValueError, match="longitudinal_force_std_N"):
        write_report(tmp_path / "out", data=bad, quick=True)


def test_missing_matplotlib_says_how_to_install(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes `import matplotlib` fail
    with pytest.raises(ImportError, match=r"pip install rover-slip-env\[plots\]"):
        write_report(tmp_path / "out", quick=True)


def test_section_4_fits_both_laws_and_writes_loadable_soils(report):
    from rover_slip_env.physics import load_soil as _load

    out = report.parent
    text = report.read_text()
    assert "## 4. Both wheel-soil laws" in text
    summary = json.loads((out / "validation.json").read_text())
    laws = summary["laws"]
    assert set(laws) == {"bekker_janosi", "wong_reece"}
    wr = laws["wong_reece"]["rmse"]
    assert wr["longitudinal_driving_N"] < 5.69 and wr["longitudinal_braking_N"] < 11.07
    assert f"{wr['longitudinal_driving_N']:.2f}" in text and f"{wr['sinkage_mm']:.2f}" in text
    for law, entry in laws.items():
        soil = _load(out / entry["soil_file"])  # the written soil file is a valid soil of that law
        assert soil.law == law
        lp = entry["lateral_plausibility"]
        assert abs(lp["lateral_force_N"]) <= lp["limit_N"]
    assert (out / "laws_force_depth.png").is_file()


def test_unknown_law_is_refused_before_writing(tmp_path):
    with pytest.raises(ValueError, match="wong"):
        write_report(tmp_path / "out", quick=True, laws=("wong",))
    assert not (tmp_path / "out").exists()
