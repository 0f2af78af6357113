"""soildoze.research.scene: scenes read as the core runs them, overrides applied."""

import pytest

import soildoze
from soildoze.research.scene import resolved_scene


def test_overrides_by_leaf_by_path_and_by_switch():
    doc = resolved_scene("blade_default", {"cell_size_m": 0.1, "blade.slices": 4})
    assert doc["grid"]["cell_size_m"] == 0.1 and doc["blade"]["slices"] == 4
    assert resolved_scene("blade_default")["grid"]["cell_size_m"] == 0.05
    assert "erosion" in resolved_scene("blade_fee", {"erosion": True})
    assert "erosion" not in resolved_scene("blade_default", {"erosion": False})
    doc = resolved_scene("soildoze_v0", {"task.random_soils": "sand, clay"})
    assert doc["task"]["random_soils"] == ["sand", "clay"]


def test_the_values_are_the_ones_the_core_runs():
    # Each value read here is one the core reports for the same scene and overrides.
    rig = soildoze.BladeRig("blade_default", cell_size_m=0.1, dt_s=1 / 120)
    doc = resolved_scene("blade_default", {"cell_size_m": 0.1, "dt_s": 1 / 120})
    assert doc["grid"]["cell_size_m"] == rig.cell_size
    assert doc["dt_s"] == pytest.approx(rig.dt)
    sim = soildoze.Sim("soildoze_v0", **{"task.frame_skip": 2})
    assert resolved_scene("soildoze_v0", {"task.frame_skip": 2})["task"]["frame_skip"] \
        == sim.frame_skip == 2
