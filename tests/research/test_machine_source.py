"""The machine dataset's sensed blade pose agrees with the core's, and overrides reach it."""

import numpy as np
import pytest

import soildoze
from soildoze.research import machine_source
from soildoze.research.machine_source import MachineSource


def _run(scene: str) -> tuple[MachineSource, dict]:
    # The scripted grader keeps the blade in the ground; the pitch swings across its travel.
    src = MachineSource(scene, duration_s=10.0)
    step = iter(range(10**6))

    def policy(obs):
        a = soildoze.grade_controller(obs)
        a[0] = min(a[0], -0.2)
        a[1] = np.sin(next(step) / 6.0)
        return a

    return src, src.run(src.make_env(None), policy, seed=4)


@pytest.mark.parametrize("scene", ["soildoze_blade_v0", "soildoze_v0"])
def test_angle_is_the_cores_blade_pose(scene):
    # The core cuts every slice with rho = pose.angle + alpha, so rho - alpha over the
    # slices in contact is the angle the core posed the blade at in the last physics step.
    # The observation is read after that step, so the two differ by at most one physics
    # step's pitch and lift travel (0.8 rad/s and 0.4 rad/s for 1/60 s).
    src, cols = _run(scene)
    pose = cols["true_rho"] - cols["true_alpha"]
    ok = np.isfinite(pose) & (cols["true_rho"] > 0.01) & (cols["true_rho"] < np.pi - 0.01)
    assert ok.sum() > 50
    assert np.max(np.abs(cols["angle"][ok] - pose[ok])) < 0.025
    # The policy pitched the blade far enough that the pitch's opposite sign is far off.
    opposite = src.info()["blade_angle_rad"] - cols["pitch"]
    assert np.max(np.abs(opposite[ok] - pose[ok])) > 0.2


def test_overrides_reach_the_scene_the_source_reads():
    plain = MachineSource("soildoze_v0", duration_s=1.0)
    moved = MachineSource("soildoze_v0", duration_s=1.0,
                          overrides={"task.map_spacing_m": 0.2, "map_behind_m": 1.0})
    assert plain.info()["map_offsets_m"][:2] == pytest.approx([-0.5, -0.25])
    assert moved.info()["map_offsets_m"][:2] == pytest.approx([-1.0, -0.8])
    assert moved.scene_doc()["task"]["map_spacing_m"] == 0.2
    # Without its vehicle the scene's own blade carries the cut (the point-mass carrier).
    carrier = MachineSource("soildoze_v0", duration_s=1.0, overrides={"vehicle": False})
    assert "vehicle" not in carrier.scene_doc()
    assert "vehicle" in plain.scene_doc()


def test_a_vehicle_blade_is_the_vehicle_files():
    blade = machine_source.vehicle_blade("ctl")
    assert blade["angle_deg"] == 80.0 and blade["width_m"] == 2.13
