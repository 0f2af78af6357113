"""soildoze.research.estimate: the least-squares estimator recovers D_FEE soils from true
geometry."""

import math

import numpy as np
import pytest

pytest.importorskip("pyarrow")
pytest.importorskip("scipy")

from soildoze.research import dataset, estimate  # noqa: E402


@pytest.fixture(scope="module")
def fee_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("fee")
    # 4 episodes of 2.5 s: one 120-step window each after the 15 start-up steps.
    dataset.collect("blade_fee", 4, out, seed=3, duration_s=2.5, progress=False)
    return out


def test_true_geometry_recovers_phi_and_c_on_d_fee(fee_data):
    manifest, tables = dataset.load(fee_data)
    ws = estimate.windows(manifest, tables)
    assert len(ws) == 4
    for w in ws:
        fit = estimate.fit_window(w, "true", manifest["config"]["blade_width_m"])
        phi, c = fit.theta[0], fit.theta[1]
        # Tolerances: D_FEE is the estimator's own model (the FEE, its surcharge, the
        # rig's velocity smoothing and force filter), so a 2 s window pins phi to a
        # fraction of a degree (measured over 50 episodes: mean error 0.1 deg, see
        # README); 1 deg and 0.5 kPa + 5 % leave room for the profile's start-up steps.
        assert abs(phi - w.truth["friction_angle"]) < math.radians(1.0)
        assert abs(c - w.truth["cohesion"]) < 500.0 + 0.05 * w.truth["cohesion"]
        assert np.isfinite(fit.sigma).all() and (fit.sigma >= 0).all()


def test_report_gives_parameter_and_force_errors(fee_data, capsys):
    report = estimate.evaluate(fee_data, holdout=0.5)
    assert report["test_episodes"] == 2 and report["test_windows"] == 2
    for geometry in ("true", "sensed"):
        r = report[geometry]
        assert set(r["mae"]) == set(estimate.PARAMS)
        assert np.isfinite(r["force_rms_in_window_n"])
        assert 0.0 <= r["force_rel_in_window"] < 0.1  # the FEE is D_FEE's own model
    assert report["true"]["mae"]["friction_angle"] < math.radians(1.0)
    assert estimate.main(["--data", str(fee_data), "--holdout", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "force, fitted window (kN RMS)" in out and "Seed, for comparison" in out


def test_sensed_geometry_on_flat_ground_equals_the_truth(fee_data):
    # blade_fee is flat: the seed's flat fit of the height map gives the rig's own d,
    # alpha and rho (the carved cells at the edge are left out of the fit).
    manifest, tables = dataset.load(fee_data)
    for w in estimate.windows(manifest, tables):
        np.testing.assert_allclose(w.sensed["depth"], w.true["depth"], atol=1e-9)
        np.testing.assert_allclose(w.sensed["alpha"], w.true["alpha"], atol=1e-9)
        np.testing.assert_allclose(w.sensed["rho"], w.true["rho"], atol=1e-9)
