"""The blade rig: accuracy against the analytic FEE, the soil ledger, maps and errors."""

import numpy as np
import pytest

import soildoze

PRESETS = ["clay", "gravel", "loam", "sand"]


def _first_half_metre(run):
    travelled = run["x"] - run["x"][0]
    return travelled <= 0.5


@pytest.mark.parametrize("soil", PRESETS)
@pytest.mark.parametrize("depth", [0.05, 0.1, 0.2])
def test_fee_scene_force_matches_the_analytic_fee(soil, depth):
    # s_Q = 0: the pile's surcharge is left out, so the rig must reproduce the FEE of the
    # flat ground exactly up to its sampling (profile fit, slicing, filter, smoothing).
    rig = soildoze.BladeRig("blade_fee", soil=soil, seed=0, surcharge_factor=0.0)
    speed = 0.5
    run = rig.run(depth=depth, speed=speed, duration=1.2)
    m = _first_half_metre(run)
    expected = float(soildoze.fee(**rig.fee_inputs(depth, speed=speed))["fx"]) * rig.blade_width
    # The carved pile beyond the wedge slides on the ground: that drag is not the FEE's.
    fee_fx = run["fx"] - run["pile_drag"]
    assert fee_fx[m].mean() == pytest.approx(expected, rel=0.02)
    assert np.all(run["pile_drag"] >= 0.0) and run["pile_drag"][m][-1] > 0.0
    np.testing.assert_allclose(run["depth"][m], depth, atol=1e-9)
    np.testing.assert_allclose(run["alpha"][m], 0.0, atol=1e-9)


@pytest.mark.parametrize("soil", PRESETS)
@pytest.mark.parametrize("depth", [0.05, 0.1, 0.2])
def test_fee_scene_with_its_pile_matches_the_fee_of_that_surcharge(soil, depth):
    # The seed's s_Q = 1: the carved soil's pile loads the wedge. The rig's force equals the
    # FEE with the surcharge the rig reports (filter off, so no lag while Q grows).
    rig = soildoze.BladeRig("blade_fee", soil=soil, seed=0, force_filter=0.0)
    speed = 0.5
    run = rig.run(depth=depth, speed=speed, duration=1.2)
    m = _first_half_metre(run)
    inputs = rig.fee_inputs(depth, speed=speed)
    inputs["surcharge"] = run["surcharge"][m] / rig.blade_width
    expected = soildoze.fee(**inputs)["fx"].mean() * rig.blade_width
    fee_fx = run["fx"] - run["pile_drag"]
    assert fee_fx[m].mean() == pytest.approx(expected, rel=0.02)
    assert run["surcharge"][m][-1] > 0.0


@pytest.mark.parametrize("scene", ["blade_fee", "blade_default"])
def test_soil_ledger_holds_over_a_run(scene):
    rig = soildoze.BladeRig(scene, seed=3)
    run = rig.run(depth=0.15, speed=0.8, duration=5.0)
    before, after = run["soil_solid_m3_before"], run["soil_solid_m3_after"]
    assert abs(after - before) <= 1e-9 * before
    ledger = rig.ledger()
    assert ledger["pile"] == 0.0  # left on the ground when the blade lifted
    assert ledger["total"] == pytest.approx(after, rel=1e-12)
    assert np.isfinite(rig.heights).all()
    assert (rig.heights >= rig.bedrock - 1e-12).all()


def test_heights_and_ground_truth_maps_have_the_grid_shape():
    rig = soildoze.BladeRig("blade_default", seed=0)
    ny, nx = rig.heights.shape
    assert (nx, ny) == (round(8.0 / rig.cell_size), round(3.0 / rig.cell_size))
    maps = rig.property_maps()
    for key in ("friction_angle", "cohesion", "unit_weight", "void_ratio", "relative_density",
                "material", "disturbed"):
        assert maps[key].shape == (ny, nx), key
    assert (maps["material"] == 0).all() and not maps["disturbed"].any()
    rig.run(depth=0.1, speed=1.0, duration=3.0)
    maps = rig.property_maps()
    assert maps["disturbed"].any()  # the windrows and the left pile are loose soil


def test_cut_lowers_the_lane_and_the_pile_is_left_ahead():
    rig = soildoze.BladeRig("blade_fee", seed=0)
    before = rig.heights.copy()
    rig.run(depth=0.1, speed=0.5, duration=4.0)
    after = rig.heights
    x0, _ = rig.origin
    cols = lambda x: int((x - x0) / rig.cell_size)  # noqa: E731
    row = after.shape[0] // 2
    # Behind the end position the lane is 0.1 m lower; ahead of it the pile stands.
    assert after[row, cols(1.5):cols(2.8)] == pytest.approx(before[row, cols(1.5):cols(2.8)] - 0.1)
    assert after[row, cols(3.05):cols(3.3)].max() > before[row, 0] + 0.05


def test_same_seed_same_run_other_seed_other_terrain():
    a = soildoze.BladeRig("blade_default", seed=11).run(depth=0.1, speed=0.7, duration=2.0)
    b = soildoze.BladeRig("blade_default", seed=11).run(depth=0.1, speed=0.7, duration=2.0)
    for key in ("fx", "fz", "depth", "surcharge"):
        assert np.array_equal(a[key], b[key]), key
    h11 = soildoze.BladeRig("blade_default", seed=11).heights
    h12 = soildoze.BladeRig("blade_default", seed=12).heights
    assert not np.array_equal(h11, h12)


def test_overrides_reach_scene_values():
    rig = soildoze.BladeRig("blade_fee", cell_size_m=0.1, dt_s=1 / 120, slices=4)
    assert rig.cell_size == 0.1 and rig.dt == pytest.approx(1 / 120)
    run = rig.run(depth=0.1, speed=0.5, duration=0.5)
    assert len(run["t"]) == 60


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"cell_size": 0.1}, "cell_size"),
        ({"slices": "many"}, "slices"),
        ({"dt_s": -1.0}, "dt_s"),
        ({"slices": [1, 2]}, "slices: expected a number, bool or string"),
    ],
)
def test_bad_overrides_name_the_key(kwargs, needle):
    with pytest.raises(soildoze.SoilDozeError, match=needle):
        soildoze.BladeRig("blade_fee", **kwargs)


def test_unknown_scene_and_soil_are_refused():
    with pytest.raises(soildoze.SceneError, match="blade_fee"):
        soildoze.BladeRig("no_such_scene")
    with pytest.raises(soildoze.SceneError, match="peat"):
        soildoze.BladeRig("blade_fee", soil="peat")


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"depth": 0.9, "speed": 0.5, "duration": 1.0}, "depth: expected a depth in"),
        ({"depth": float("nan"), "speed": 0.5, "duration": 1.0}, "depth"),
        ({"depth": 0.1, "speed": 0.5, "duration": 0.0}, "duration"),
        ({"depth": 0.1, "speed": 50.0, "duration": 1.0}, "speed"),
        ({"depth": 0.1, "speed": 0.5, "duration": 1.0, "blade_angle": 3.5}, "blade_angle"),
    ],
)
def test_bad_run_commands_are_refused_and_change_nothing(kwargs, needle):
    rig = soildoze.BladeRig("blade_fee", seed=0)
    heights = rig.heights.copy()
    with pytest.raises(ValueError, match=needle):
        rig.run(**kwargs, reset=False)
    assert np.array_equal(rig.heights, heights)


def test_scenes_are_listed():
    assert {"blade_fee", "blade_default"} <= set(soildoze.scenes())
