"""soildoze.research.dataset: schema, finite values, determinism, resume and clear errors."""

import errno
import json
import os

import numpy as np
import pytest

pq = pytest.importorskip("pyarrow.parquet")

import soildoze  # noqa: E402
from soildoze.research import dataset, rig_source, soils  # noqa: E402

EPISODES = 3
DURATION = 1.0  # s: 60 steps each, a fraction of a second to collect

SENSED = ["t", "x", "z", "vx", "vz", "angle", "cmd_depth", "cmd_speed", "cmd_angle", "fx",
          "fz", "ahead_height", "ahead_pile"]
TRUTH = ["true_friction_angle", "true_cohesion", "true_unit_weight", "true_delta",
         "true_adhesion", "true_void_ratio", "true_relative_density", "true_beta",
         "true_depth", "true_surcharge", "true_term_gamma", "true_term_c", "true_term_q",
         "true_term_ca"]


def _collect(out, **kw):
    kw.setdefault("seed", 7)
    return dataset.collect("blade_fee", EPISODES, out, duration_s=DURATION, progress=False, **kw)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    _collect(out)
    return out


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_written_dataset_rereads_with_the_schema_and_finite_values(tiny):
    manifest, tables = dataset.load(tiny)
    assert len(tables) == EPISODES
    assert manifest["config"]["scene"] == "blade_fee"
    n_ahead = len(manifest["config"]["ahead_offsets_m"])
    for i, t in enumerate(tables):
        assert t.num_rows == manifest["config"]["steps_per_episode"] == 60
        for k in SENSED + TRUTH + ["episode", "step", "true_singular"]:
            assert k in t.column_names, k
        assert (t.column("episode").to_numpy() == i).all()
        for k in SENSED + TRUTH:
            a = np.stack(t.column(k).to_numpy(zero_copy_only=False)).astype(float)
            assert np.isfinite(a).all(), k
        ahead = np.stack(t.column("ahead_height").to_numpy(zero_copy_only=False))
        assert ahead.shape == (60, n_ahead)
        # The blade cuts: depth and force are positive, the pile grows.
        assert (t.column("true_depth").to_numpy() > 0).all()
        assert (t.column("fx").to_numpy() > 0).all()
        e = manifest["episodes"][str(i)]
        assert e["steps"] == 60 and len(e["sha256"]) == 64
    draws = {e["soil_draw"]["preset"] for e in manifest["episodes"].values()}
    assert draws <= set(soildoze.SoilMaterial.presets())


def test_truth_is_what_the_simulator_used(tiny):
    # The recorded soil is read back from the core: it equals the perturbed material's own
    # properties at the drawn relative density (FEE-only: no compaction), and delta is the
    # scene's 15 deg (blade_fee overrides the material's), up to the velocity smoothing.
    manifest, tables = dataset.load(tiny)
    for i, t in enumerate(tables):
        e = manifest["episodes"][str(i)]
        draw = soils.SoilDraw(**e["soil_draw"])
        mat = soildoze.SoilMaterial.from_toml(draw.material_toml())
        props = mat.properties(draw.relative_density)
        np.testing.assert_allclose(t.column("true_friction_angle").to_numpy(),
                                   props["friction_angle"], rtol=1e-12)
        np.testing.assert_allclose(t.column("true_cohesion").to_numpy(), props["cohesion"],
                                   rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(t.column("true_unit_weight").to_numpy(),
                                   props["unit_weight"], rtol=1e-12)
        assert e["true_material"]["tool_friction_angle"] == pytest.approx(np.radians(15.0))
        assert np.abs(t.column("true_delta").to_numpy()).max() <= np.radians(15.0) + 1e-12


def test_same_seed_same_bytes_other_seed_other_bytes(tiny, tmp_path):
    _collect(tmp_path / "again")
    assert _files(tmp_path / "again") == _files(tiny)
    _collect(tmp_path / "other", seed=8)
    assert _files(tmp_path / "other")["episode_00000.parquet"] != \
        _files(tiny)["episode_00000.parquet"]


def test_interrupted_run_resumes_and_ends_with_the_same_bytes(tiny, tmp_path):
    out = tmp_path / "resume"
    out.mkdir()
    for name, data in _files(tiny).items():
        (out / name).write_bytes(data)
    # Simulate a crash while episode 2 was being written: its temporary file is left, the
    # episode and its manifest entry are missing; episode 0's file is intact.
    (out / "episode_00002.parquet").unlink()
    (out / ".episode_00002.parquet.tmp-12345").write_bytes(b"half an episode")
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["episodes"]["2"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    before = os.stat(out / "episode_00000.parquet").st_mtime_ns
    calls = []
    real = rig_source.BladeRigSource.episode

    def counting(self, index, rng):
        calls.append(index)
        return real(self, index, rng)

    rig_source.BladeRigSource.episode = counting
    try:
        _collect(out)
    finally:
        rig_source.BladeRigSource.episode = real
    assert calls == [2]  # finished episodes are skipped
    assert os.stat(out / "episode_00000.parquet").st_mtime_ns == before
    assert not list(out.glob(".*tmp*"))
    assert _files(out)["episode_00002.parquet"] == _files(tiny)["episode_00002.parquet"]
    assert json.loads((out / "manifest.json").read_text()) == \
        json.loads((tiny / "manifest.json").read_text())


def test_resume_with_another_config_is_refused(tiny, tmp_path):
    out = tmp_path / "cfg"
    out.mkdir()
    (out / "manifest.json").write_bytes((tiny / "manifest.json").read_bytes())
    with pytest.raises(dataset.DatasetError, match="another config.*seed"):
        _collect(out, seed=99)


def test_unwritable_folder_is_a_clear_error_naming_it(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "data"
    with pytest.raises(dataset.DatasetError, match=str(out).replace("\\", "\\\\")):
        _collect(out)
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "read_only"
        ro.mkdir(mode=0o500)
        with pytest.raises(dataset.DatasetError, match="not writable"):
            _collect(ro)


def test_full_disk_is_a_clear_error_and_leaves_nothing_half_written(tmp_path, monkeypatch):
    out = tmp_path / "full"

    def no_space(table, path):
        path.write_bytes(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(dataset, "_write_parquet", no_space)
    with pytest.raises(dataset.DatasetError, match="disk is full"):
        _collect(out)
    assert [p.name for p in out.iterdir()] == []


def test_the_command_line_writes_a_dataset(tmp_path, capsys):
    out = tmp_path / "cli"
    rc = dataset.main(["--scene", "blade_default", "--episodes", "1", "--out", str(out),
                       "--duration", "0.5", "--no-progress"])
    assert rc == 0
    _, tables = dataset.load(out)
    assert tables[0].num_rows == 30
    rc = dataset.main(["--scene", "blade_default", "--episodes", "1", "--out", str(out),
                       "--duration", "0.6", "--no-progress"])
    assert rc == 2 and "another config" in capsys.readouterr().err
