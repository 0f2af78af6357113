"""Soil materials from Python: presets, derived properties, validation errors."""

import math

import pytest

import soildoze


def test_presets_are_listed_and_load():
    assert soildoze.SoilMaterial.presets() == ["clay", "gravel", "loam", "sand"]
    for name in soildoze.SoilMaterial.presets():
        soil = soildoze.SoilMaterial.preset(name)
        assert soil.name.lower() == name
        assert soil.source == f"preset:{name}"


def test_derived_properties_follow_the_seeds_formulas():
    sand = soildoze.SoilMaterial.preset("sand")
    e_min, e_max = sand.void_ratio_range
    p = sand.properties(0.25)
    e = e_max - 0.25 * (e_max - e_min)
    assert p["void_ratio"] == pytest.approx(e)
    assert p["relative_density"] == pytest.approx(0.25)
    # gamma = rho_p / rho_w * gamma_w * (1 + w) / (1 + e) with the file's rho_p and w.
    assert p["unit_weight"] == pytest.approx(2650 / 1000 * 9810 * 1.05 / (1 + e))
    # tan(phi) interpolated in the table [[0.50, tan 41], [0.675, tan 36], [0.85, tan 31]].
    assert math.tan(p["friction_angle"]) == pytest.approx(
        0.7265 + (e - 0.675) / (0.85 - 0.675) * (0.6009 - 0.7265))
    assert sand.properties(void_ratio=e) == p


def test_tables_clamp_beyond_their_ends():
    clay = soildoze.SoilMaterial.preset("clay")
    loosest = clay.properties(void_ratio=5.0)
    assert loosest["cohesion"] == pytest.approx(12_000.0)
    assert math.degrees(loosest["friction_angle"]) == pytest.approx(18.0, abs=0.01)


def test_bad_relative_density_is_refused():
    sand = soildoze.SoilMaterial.preset("sand")
    with pytest.raises(soildoze.InvalidArgument, match=r"relative_density.*\[0, 1\].*got 50"):
        sand.properties(50.0)


def test_unknown_preset_names_the_choices():
    with pytest.raises(soildoze.SceneError, match=r'"peat".*clay, gravel, loam, sand'):
        soildoze.SoilMaterial.preset("peat")


def test_material_file_errors_name_file_and_field(tmp_path):
    text = soildoze.asset("soils/loam.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("void_ratio_min = 0.50", "void_ratio_min = 1.50"))
    with pytest.raises(soildoze.MaterialError, match=r"bad\.toml: density\.void_ratio_max"):
        soildoze.SoilMaterial.from_file(bad)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text(text.replace("[erosion]", "[erosion]\nwind_m_s = 3.0"))
    with pytest.raises(soildoze.MaterialError, match=r"unknown\.toml.*wind_m_s"):
        soildoze.SoilMaterial.from_file(unknown)
    with pytest.raises(soildoze.SceneError, match="missing.toml"):
        soildoze.SoilMaterial.from_file(tmp_path / "missing.toml")


def test_a_valid_copy_of_a_preset_loads_from_a_file(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(soildoze.asset("soils/gravel.toml").replace('name = "Gravel"', 'name = "Mine"'))
    mine = soildoze.SoilMaterial.from_file(path)
    assert mine.name == "Mine"
    assert mine.properties() == soildoze.SoilMaterial.preset("gravel").properties()
