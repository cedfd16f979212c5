import dataclasses

import numpy as np
import pytest

from rover_slip_env.physics import WR_PARAMS, Soil, SoilBatch, SoilError, available_soils, load_soil

PAPER = dict(c=1150.0, phi_deg=28.0, rho=1600.0, n=0.9, k_c=6940.0, k_phi=505800.0, K=0.012)


def test_default_soil_is_the_papers_table_1():
    s = load_soil()
    assert s.name == "dry_sand"
    assert s.params() == PAPER
    assert s.phi == pytest.approx(np.radians(28.0), rel=1e-15)


def test_every_shipped_soil_loads_with_source_and_assumptions():
    names = available_soils()
    assert len(names) >= 12
    for name in names:
        s = load_soil(name)
        assert s.name == name
        assert s.source, name
        assert set(s.assumed) <= set(PAPER) | set(WR_PARAMS) | {"side_wall"}
    # the Wong soils give no K or rho: both must be marked assumed
    for name in names:
        if name.startswith("wong_"):
            assert {"K", "rho"} <= set(load_soil(name).assumed), name


@pytest.mark.parametrize(
    "field,value,allowed",
    [
        ("n", 0.0, "[0.1, 2] -"),
        ("n", -1.0, "[0.1, 2] -"),
        ("n", 50.0, "[0.1, 2] -"),
        ("k_phi", -1.0, "[0, 1e+09] N/m^(n+2)"),
        ("phi_deg", 90.0, "(0, 60] deg"),
        ("phi_deg", 0.0, "(0, 60] deg"),
        ("phi_deg", 120.0, "(0, 60] deg"),
        ("K", 0.0, "[0.0001, 0.2] m"),
        ("rho", -5.0, "[100, 3000] kg/m^3"),
        ("c", -1.0, "[0, 200000] Pa"),
        ("k_c", -1.0, "[0, 1e+07] N/m^(n+1)"),
    ],
)
def test_out_of_range_fields_are_refused_with_field_value_and_range(field, value, allowed):
    kw = dict(PAPER, **{field: value})
    with pytest.raises(SoilError) as e:
        Soil(**kw)
    msg = str(e.value)
    assert repr(field) in msg and repr(float(value)) in msg and allowed in msg


def test_nan_and_non_number_refused():
    with pytest.raises(SoilError, match="'K'.*finite"):
        Soil(**dict(PAPER, K=float("nan")))
    with pytest.raises(SoilError, match="'c'.*real number"):
        Soil(**dict(PAPER, c="1150"))


def test_soil_is_frozen_and_replace_validates():
    s = load_soil()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.n = 1.0
    assert s.replace(n=1.1).n == 1.1
    with pytest.raises(SoilError, match="'phi_deg'"):
        s.replace(phi_deg=95.0)
    with pytest.raises(SoilError, match="unknown soil field"):
        s.replace(friction=3.0)


def test_file_with_unknown_key_is_refused(tmp_path):
    p = tmp_path / "bad.toml"
    text = "\n".join(f"{k} = {v}" for k, v in PAPER.items()) + "\nfriction_angle = 30.0\n"
    p.write_text(text)
    with pytest.raises(SoilError, match="unknown key.*friction_angle"):
        load_soil(p)
    p.write_text("\n".join(f"{k} = {v}" for k, v in PAPER.items() if k != "K"))
    with pytest.raises(SoilError, match="missing key.*'K'"):
        load_soil(p)
    p.write_text("\n".join(f"{k} = {v}" for k, v in dict(PAPER, k_phi=-3.0).items()))
    with pytest.raises(SoilError, match="'k_phi' = -3.0"):
        load_soil(p)


def test_unknown_soil_name_lists_the_available_ones():
    with pytest.raises(SoilError) as e:
        load_soil("moon_cheese")
    assert "moon_cheese" in str(e.value)
    for name in available_soils():
        assert name in str(e.value)


def test_soil_batch_gathers_per_label():
    soils = [load_soil(n) for n in ("dry_sand", "wong_lete_sand", "lunar_nominal")]
    batch = SoilBatch.stack(soils)
    labels = np.array([[0, 2, 1], [1, 1, 0]])
    got = batch.take(labels)
    assert got.shape == (2, 3)
    for idx in np.ndindex(labels.shape):
        s = soils[labels[idx]]
        assert got.k_phi[idx] == s.k_phi and got.phi[idx] == pytest.approx(s.phi, rel=1e-15)
        assert got.K_p[idx] == pytest.approx(s.K_p, rel=1e-14)
