"""soildoze.research.soilmap and the machine dataset: Bayesian map updates, a two-soil site mapped
closer to the truth with coverage, and SoilDoze-v0 episodes that round-trip by seed."""

import numpy as np
import pytest

pytest.importorskip("pyarrow.parquet")
pytest.importorskip("scipy")

from soildoze import _core  # noqa: E402
from soildoze.research import dataset, soilmap  # noqa: E402
from soildoze.research.estimate import calibration  # noqa: E402


def _map() -> soilmap.SoilMap:
    prior = {"friction_angle": (0.6, 0.2), "cohesion": (20e3, 20e3)}
    return soilmap.SoilMap((4, 6), (0.0, -0.2), 0.1, prior)


def test_an_update_reduces_std_and_moves_the_mean_toward_the_estimate():
    m = _map()
    cells = m.footprint(0.12, 0.38, 0.0, 0.2)  # centres x 0.15-0.35, y +-0.05
    assert cells.sum() == 6 and (~cells).sum() == 18
    before_std = m.std("cohesion").copy()
    est = {"friction_angle": 0.5, "cohesion": 8e3}
    sig = {"friction_angle": 0.05, "cohesion": 5e3}
    m.update(cells, est, sig)
    for p in ("friction_angle", "cohesion"):
        prior_mu, prior_s = m.prior[p]
        # Precision-weighted: 1/s'^2 = 1/s^2 + 1/sigma^2, mu' between prior and estimate.
        post = 1.0 / (1.0 / prior_s**2 + 1.0 / sig[p] ** 2)
        assert np.allclose(m.var[p][cells], post)
        assert np.allclose(m.mean[p][cells], post * (prior_mu / prior_s**2 + est[p] / sig[p] ** 2))
        assert np.all(np.abs(m.mean[p][cells] - est[p]) < abs(prior_mu - est[p]))
        assert np.all(m.mean[p][~cells] == prior_mu)
    assert np.all(m.std("cohesion")[cells] < before_std[cells])
    # A second consistent estimate: tighter still, and closer again.
    mu1, s1 = m.mean["cohesion"][cells].copy(), m.std("cohesion")[cells].copy()
    m.update(cells, est, sig)
    assert np.all(m.std("cohesion")[cells] < s1)
    assert np.all(np.abs(m.mean["cohesion"][cells] - 8e3) < np.abs(mu1 - 8e3))
    assert m.updates[cells].tolist() == [2] * 6


def test_prior_spans_the_presets():
    prior = soilmap.preset_prior()
    for name in _core.SoilMaterial.presets():
        props = _core.SoilMaterial.preset(name).properties(0.5)
        for p in ("friction_angle", "cohesion"):
            mu, s = prior[p]
            # Uniform range: every preset within mean +- sqrt(3) std.
            assert abs(props[p] - mu) <= np.sqrt(3) * s + 1e-9


def test_calibration_counts_coverage_and_the_inflation_restores_it():
    rng = np.random.default_rng(0)
    sigma = np.full((4000, 1), 2.0)
    err = rng.normal(0.0, 6.0, (4000, 1))  # reported sigma three times too small
    c = calibration(err, sigma)
    assert c["within_1_sigma"][0] < 0.35
    assert c["inflation"][0] == pytest.approx(3.0, rel=0.1)
    c2 = calibration(err, sigma * c["inflation"][0])
    assert c2["within_1_sigma"][0] == pytest.approx(0.683, abs=0.01)
    assert c2["within_2_sigma"][0] == pytest.approx(0.954, abs=0.02)


@pytest.fixture(scope="module")
def site():
    prior = soilmap.preset_prior()
    inter, truth, geo = soilmap.site_interactions(soilmap.SCENE, 0, 24, prior)
    return inter, truth, geo, prior


def test_the_two_soil_site_has_two_soils_in_its_lane(site):
    _, truth, geo, _ = site
    mats = set(np.unique(truth["material"][geo["lane"]]).tolist())
    assert mats == {0, 1}, mats  # loam on the flats, sand in the bank


def test_the_map_of_a_two_soil_site_nears_the_truth_with_coverage(site):
    inter, truth, geo, prior = site
    assert len(inter) >= 8
    # Inflation measured on the site's own windows here (the command uses other seeds).
    m, rows = soilmap.build_map(inter, truth, geo, prior, soilmap.measure_inflation(inter))
    first, last = rows[0], rows[-1]
    assert first["covered"] == 0.0 and last["covered"] > 0.8
    # Cohesion: the prior (the presets' middle) is far from both soils; the map nears them.
    assert last["rms_cohesion"] < 0.6 * first["rms_cohesion"]
    assert last["std_cohesion"] < first["std_cohesion"]
    assert last["std_friction_angle"] < first["std_friction_angle"]
    # Cells of the two soils end up told apart in the cohesion layer.
    lane = geo["lane"] & (m.updates > 0)
    loam = m.mean["cohesion"][lane & (truth["material"] == 0)].mean()
    sand = m.mean["cohesion"][lane & (truth["material"] == 1)].mean()
    assert loam > sand + 2e3
    table = soilmap.coverage_table(rows)
    assert [r["covered"] for r in table] == sorted(r["covered"] for r in table)


def test_the_command_writes_table_layers_and_png(tmp_path, monkeypatch, site):
    monkeypatch.setattr(soilmap, "site_interactions", lambda *a, **k: site[:3])
    assert soilmap.main(["--out", str(tmp_path), "--calib-seeds", "1"]) == 0
    assert (tmp_path / "map.png").read_bytes()[:4] == b"\x89PNG"
    text = (tmp_path / "table.md").read_text()
    assert "| covered |" in text and "+-1 sigma" in text
    layers = np.load(tmp_path / "layers.npz")
    for k in ("friction_angle_mean", "friction_angle_std", "cohesion_mean", "cohesion_std",
              "truth_friction_angle", "truth_cohesion"):
        assert layers[k].shape == site[2]["shape"]


SENSED = ["t", "x", "y", "z", "vx", "vz", "angle", "cmd_lift", "cmd_pitch", "fx", "fz",
          "height_map"]
TRUTH = ["true_friction_angle", "true_cohesion", "true_unit_weight", "true_delta",
         "true_adhesion", "true_void_ratio", "true_relative_density", "true_beta",
         "true_depth", "true_surcharge", "true_term_gamma", "true_term_c", "true_term_q",
         "true_term_ca", "true_alpha", "true_rho"]


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize("policy", ["scripted", "random"])
def test_machine_dataset_round_trips_and_is_deterministic_by_seed(tmp_path, policy):
    kw = dict(policy=policy, duration_s=2.0, progress=False)
    m = dataset.collect("soildoze_blade_v0", 2, tmp_path / "a", seed=3, **kw)
    dataset.collect("soildoze_blade_v0", 2, tmp_path / "b", seed=3, **kw)
    dataset.collect("soildoze_blade_v0", 2, tmp_path / "c", seed=4, **kw)
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    assert _files(tmp_path / "a") != _files(tmp_path / "c")
    manifest, tables = dataset.load(tmp_path / "a")
    assert manifest == m and len(tables) == 2
    cfg = manifest["config"]
    for t in tables:
        assert set(SENSED + TRUTH) <= set(t.column_names)
        hm = np.stack(t.column("height_map").to_numpy(zero_copy_only=False))
        assert hm.shape[1] == cfg["map_shape"][0] * cfg["map_shape"][1]
        for k in ("fx", "fz", "x", "z"):
            assert np.all(np.isfinite(t.column(k).to_numpy()))
        # The point-mass carrier has no tracks.
        assert np.all(np.isnan(t.column("track_slip_left").to_numpy()))
    if policy == "scripted":
        # The grade controller cuts: the truth of the soil cut is there and is the draw's.
        t = tables[0]
        cut = np.isfinite(t.column("true_friction_angle").to_numpy())
        assert cut.sum() > 5
        assert np.all(t.column("true_term_gamma").to_numpy()[cut] >= 0)
        assert np.all(t.column("true_depth").to_numpy()[cut] > 0)


def test_the_track_loaders_dataset_records_its_tracks(tmp_path):
    dataset.collect("soildoze_v0", 1, tmp_path, seed=0, policy="scripted", duration_s=2.0,
                    progress=False)
    _, (t,) = dataset.load(tmp_path)
    for k in ("track_slip_left", "track_slip_right", "track_load", "chassis_pitch", "arm_lift"):
        assert np.all(np.isfinite(t.column(k).to_numpy())), k
    # Its weight (40 kN) rests on the tracks, less what the blade takes.
    assert np.mean(t.column("track_load").to_numpy()) > 20_000.0


def test_unknown_machine_policy_is_a_clear_error(tmp_path):
    with pytest.raises(dataset.DatasetError, match="policy"):
        dataset.collect("soildoze_v0", 1, tmp_path, policy="nope.zip", progress=False)


def test_the_estimator_fits_a_soildoze_v0_dataset(tmp_path):
    from soildoze.research import estimate

    dataset.collect("soildoze_v0", 4, tmp_path, seed=0, policy="scripted", duration_s=20.0,
                    progress=False)
    r = estimate.evaluate(tmp_path, holdout=0.5, length=12)
    assert r["test_windows"] >= 1 and set(r) >= {"true"} and "sensed" not in r
    assert np.isfinite(r["true"]["mae"]["friction_angle"])
    assert r["true"]["mae"]["adhesion"] >= 0.0  # held at 0, its error is the truth's c_a
    assert "nan" in estimate.markdown([r])  # the sensed columns: not fitted on a machine
    with pytest.raises(dataset.DatasetError, match="no held-out window"):
        estimate.evaluate(tmp_path, holdout=0.5, length=10_000)
