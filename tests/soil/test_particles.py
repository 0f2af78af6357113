"""Soil particles in the blade rig: the ledger, determinism and finite forces."""

import numpy as np
import pytest

import soildoze


@pytest.fixture(scope="module")
def run():
    rig = soildoze.BladeRig("blade_particles", seed=3)
    return rig, rig.run(depth=0.12, speed=0.8, duration=2.0)


def test_particles_scene_is_listed():
    assert "blade_particles" in soildoze.scenes()


def test_carved_soil_becomes_particles_and_the_ledger_holds(run):
    rig, r = run
    before, after = r["soil_solid_m3_before"], r["soil_solid_m3_after"]
    assert abs(after - before) <= 1e-9 * before
    assert r["particles"][-1] > 0
    assert (r["pile_solid_m3"] == 0.0).all()  # nothing joins the pile with particles on
    ledger = rig.ledger()
    assert ledger["particles"] > 0.0
    assert ledger["total"] == pytest.approx(after, rel=1e-12)


def test_forces_and_surcharge_are_finite(run):
    _, r = run
    for key in ("fx", "fz", "surcharge", "depth"):
        assert np.isfinite(r[key]).all(), key
    assert r["surcharge"][-1] > 0.0  # the particles in front load the wedge


def test_same_seed_same_run():
    a = soildoze.BladeRig("blade_particles", seed=5).run(depth=0.1, speed=0.7, duration=1.0)
    b = soildoze.BladeRig("blade_particles", seed=5).run(depth=0.1, speed=0.7, duration=1.0)
    for key in ("fx", "fz", "surcharge", "particles"):
        assert np.array_equal(a[key], b[key]), key


def test_particles_off_is_the_default_scene():
    r = soildoze.BladeRig("blade_default", seed=0).run(depth=0.1, speed=0.5, duration=0.5)
    assert (r["particles"] == 0).all()
    r = soildoze.BladeRig("blade_particles", seed=0, particles=False).run(
        depth=0.1, speed=0.5, duration=0.5
    )
    assert (r["particles"] == 0).all()
    assert r["pile_solid_m3"][-1] > 0.0
