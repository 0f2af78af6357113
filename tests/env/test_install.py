"""The package works from a non-editable install: the tests import the installed wheel,
and the scene and soil files of envs/ are reachable from it."""

import pathlib
import subprocess
import sys

import soildoze

REPO = pathlib.Path(__file__).resolve().parents[2]


def test_package_is_imported_from_site_packages_not_the_checkout():
    path = pathlib.Path(soildoze.__file__).resolve()
    assert "site-packages" in path.parts, path
    assert REPO / "python" not in path.parents


def test_every_envs_file_is_embedded_byte_for_byte():
    on_disk = sorted(p.relative_to(REPO / "envs").as_posix()
                     for p in (REPO / "envs").rglob("*.toml"))
    assert soildoze.asset_paths() == on_disk
    for rel in on_disk:
        assert soildoze.asset(rel) == (REPO / "envs" / rel).read_text()


def test_presets_load_in_a_fresh_interpreter_outside_the_checkout(tmp_path):
    code = ("import soildoze; print(sorted(soildoze.SoilMaterial.presets())); "
            "print(soildoze.SoilMaterial.preset('clay').properties()['cohesion'])")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, check=True).stdout.split("\n")
    assert out[0] == "['clay', 'gravel', 'loam', 'sand']"
    assert float(out[1]) > 0


def test_typing_files_ship():
    pkg = pathlib.Path(soildoze.__file__).parent
    assert (pkg / "py.typed").exists() and (pkg / "_core.pyi").exists()


def test_demo_runs():
    out = subprocess.run([sys.executable, "-m", "soildoze.research.demo"], capture_output=True,
                         text=True, check=True).stdout
    assert "Rankine" in out and "Sand" in out
