"""The compiled step's packed records after per-row changes (issue 13: an env's partial reset
re-packs its rows only, O(rows) instead of O(N)), and the soil table's shape factor.

* ``set_soils`` / ``set_gravity`` / ``set_terrain_index`` on some rows update the packed
  rover and soil records of those rows in place: the result equals a full pack of the changed
  sim field for field, the sim's soil batch equals a full stack, and a step after the changes
  equals the step of a sim built with them from the start (bit for bit);
* ``SoilBatch.replaced`` widens the ``law`` strings rather than truncating them;
* an env's reset calls those setters only for what its new episode changes;
* the ``shape_factor`` field equals the Bekker shape factor computed with scipy's Gamma, and
  the sinkage that reads it equals the sinkage that computes it, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import gamma

from rover_slip_env.physics import RoverSim, load_rover, load_soil
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.kernel.layout import pack_rovers, pack_soils
from rover_slip_env.physics.soil import _BATCH_FIELDS, SoilBatch

IARES = load_rover("iares")
SOILS = ("dry_sand", "wong_snow_us", "dlr_mars_simulant", "wong_lete_sand")


def _assert_records_equal(a, b, what):
    assert a.dtype == b.dtype and a.shape == b.shape, what
    for f in a.dtype.names:
        np.testing.assert_array_equal(a[f], b[f], err_msg=f"{what}: field {f}")


def _assert_batches_equal(a, b):
    for p in _BATCH_FIELDS:
        np.testing.assert_array_equal(getattr(a, p), getattr(b, p), err_msg=p)


@pytest.mark.parametrize("model", ["edres", "coupled"])
def test_row_changes_repack_in_place_as_a_full_pack(model):
    terrains = [T.flat(size=(20.0, 8.0)), T.slope(5.0, size=(20.0, 8.0))]
    N = 6
    sim = RoverSim([IARES] * N, terrains, model=model, backend="numba")
    st = sim.initial_state(np.linspace(4, 8, N), 0.0, 0.0)
    om = np.full((N, 6), 0.7 * IARES.max_wheel_rate)
    sim.step(st, om, 0.5)  # packs the records
    packed = sim._compiled.params()
    soils = [load_soil(s) for s in SOILS]
    sim.set_soils([soils[1], soils[2]], rovers=[4, 1])
    sim.set_gravity([3.711, 1.62], rovers=[2, 4])
    sim.set_terrain_index([1, 3], 1)
    sim.set_soils([None], rovers=[1])  # back to the map: the slot keeps its last soil, unused
    assert sim._compiled.params() is packed  # updated in place, not re-packed
    rovers, _, table = packed[:3]
    _assert_records_equal(rovers, pack_rovers(sim), "rovers")
    _assert_records_equal(table, pack_soils(sim.soils), "soil table")
    _assert_batches_equal(sim._soil_batch, SoilBatch.stack(sim.soils))
    assert list(rovers["soil_override"]) == [-1, -1, -1, -1, len(sim.world.soils) + 4, -1]
    # the step after the changes: as a sim built with them
    fresh = RoverSim(
        [IARES] * N, terrains, terrain_index=[0, 1, 0, 1, 0, 0], model=model, backend="numba",
        soils=[None, None, None, None, soils[1], None],
    )  # fmt: skip
    fresh.set_gravity([3.711, 1.62], rovers=[2, 4])
    sim.forget(np.arange(N))  # (the first step's warm start and edge memory)
    sa, ia = sim.step(st, om, 0.5)
    sb, ib = fresh.step(st, om, 0.5)
    np.testing.assert_array_equal(sa.pose, sb.pose)
    np.testing.assert_array_equal(ia.sinkage, ib.sinkage)
    assert ia.sinkage[4].mean() > 1.5 * ia.sinkage[0].mean()  # the snow (and 1.62 m/s^2) counted


def test_every_row_changed_and_the_numpy_backend_give_the_full_pack():
    sim = RoverSim([IARES] * 3, T.flat(), backend="numba")
    st = sim.initial_state([3.0, 5.0, 7.0])
    sim.step(st, np.full((3, 6), 2.0), 0.5)
    sim.set_soils(load_soil("wong_snow_us"))  # every row
    sim.set_gravity(1.62)
    rovers, _, table = sim._compiled.params()[:3]
    _assert_records_equal(rovers, pack_rovers(sim), "rovers")
    _assert_records_equal(table, pack_soils(sim.soils), "soil table")
    sim._compiled.invalidate()  # (None: everything re-packed at the next step)
    _assert_records_equal(sim._compiled.params()[2], table, "soil table after a full re-pack")
    npy = RoverSim([IARES] * 3, T.flat())
    npy.set_soils([load_soil("dlr_mars_simulant")], rovers=[1])
    _assert_batches_equal(npy._soil_batch, SoilBatch.stack(npy.soils))


def test_soil_batch_replaced_keeps_long_law_names_and_checks_shapes():
    wr = SoilBatch.stack([load_soil("k10_sand_wong_reece")] * 3)
    assert wr.law.dtype.itemsize < np.array("bekker_janosi").dtype.itemsize
    out = wr.replaced([1], SoilBatch.stack([load_soil("dry_sand")]))
    assert list(out.law) == ["wong_reece", "bekker_janosi", "wong_reece"]
    assert out.phi_deg[1] == load_soil("dry_sand").phi_deg and out.phi_deg[0] == wr.phi_deg[0]
    assert wr.law[1] == "wong_reece"  # the original is untouched
    with pytest.raises(ValueError, match="SoilBatch.replaced"):
        wr.replaced([0, 1], SoilBatch.stack([load_soil("dry_sand")]))


def test_packed_shape_factor_is_the_bekker_shape_factor_and_gives_the_same_sinkage():
    import numba as nb

    from rover_slip_env.physics.kernel.soil_law import sinkage_bekker, sinkage_soil

    soils = [load_soil(s) for s in SOILS]
    table = pack_soils(soils)
    n = np.array([s.n for s in soils])
    expect = math.sqrt(math.pi) * gamma(n + 1) / (math.sqrt(2) * gamma(n + 1.5))
    np.testing.assert_allclose(table["shape_factor"], expect, rtol=1e-14)

    @nb.njit
    def both(table, F, R, b):
        out = np.empty((2, table.shape[0], F.shape[0]))
        for i in range(table.shape[0]):
            s = table[i]
            for j in range(F.shape[0]):
                out[0, i, j] = sinkage_soil(F[j], s, R, b)
                out[1, i, j] = sinkage_bekker(F[j], R, b, s.n, s.k_c, s.k_phi)
        return out

    F = np.concatenate([[0.0, -1.0], np.geomspace(1e-3, 5e3, 60)])
    for R, b in ((0.1, 0.1), (0.25, 0.02)):  # both branches (l_c below and above the width)
        z = both(table, F, R, b)
        np.testing.assert_array_equal(z[0], z[1])
        assert (z[0][:, 2:] > 0).all() and (np.diff(z[0][:, 2:], axis=1) > 0).all()


def test_a_reset_sets_soil_terrain_and_gravity_only_where_they_change(monkeypatch):
    """An env's reset leaves the sim's soils, terrain index and gravity alone where the new
    episode keeps them (each change re-packs the rows' compiled records): none on a fixed-soil
    task, the soil on a randomised one; the episode then runs as from a fresh env."""
    import gymnasium as gym

    import rover_slip_env  # noqa: F401  (registers the ids)
    from rover_slip_env.physics import RoverSim

    calls = []

    def counted(name):
        orig = getattr(RoverSim, name)

        def call(self, *a, **k):
            calls.append(name)
            return orig(self, *a, **k)

        return call

    for name in ("set_soils", "set_terrain_index", "set_gravity"):
        monkeypatch.setattr(RoverSim, name, counted(name))

    env = gym.make("RoverSlip/FlatTraction-v0")
    env.reset(seed=0)
    calls.clear()
    obs, _ = env.reset(seed=1)
    assert calls == []
    fresh = gym.make("RoverSlip/FlatTraction-v0")
    obs1, _ = fresh.reset(seed=1)
    a = np.full(env.action_space.shape, 0.7, dtype=np.float32)
    for _ in range(3):
        o, *_ = env.step(a)
        o1, *_ = fresh.step(a)
        assert np.array_equal(o, o1)
    assert np.array_equal(obs, obs1)

    rnd = gym.make("RoverSlip/SoilRandomized-v0")
    rnd.reset(seed=0)
    calls.clear()
    rnd.reset(seed=1)
    assert "set_soils" in calls
