"""Stiff and extreme cases of SoilDoze-v0: every case stays finite and loses no soil.

Soils from phi 5 to 60 deg, cohesion 0 to 200 kPa, unit weight about 12 to 24 kN/m^3 and
relative density 0 to 1; blade faces through the FEE's singular range; time steps from
1/240 to 1/20 s; the blade slammed into the ground at full rate, pitched to its stops and
pushed until the carrier stalls.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import soildoze

SAND = soildoze.asset("soils/sand.toml")
G = 9.81


def material(tmp: Path, phi_deg: float, cohesion_pa: float, unit_weight: float, rd: float) -> str:
    """A sand-like material file with constant strength and the given moist unit weight."""
    e_mid = 0.675
    # gamma = rho_s g (1 + w) / (1 + e): the particle density that gives `unit_weight`.
    rho_s = unit_weight * (1 + e_mid) / (G * 1.05)
    tan = math.tan(math.radians(phi_deg))
    text = (
        SAND.replace("particle_density_kg_m3 = 2650.0", f"particle_density_kg_m3 = {rho_s:.1f}")
        .replace("relative_density = 0.5", f"relative_density = {rd}")
        .replace(
            "friction_table = [[0.50, 0.8693], [0.675, 0.7265], [0.85, 0.6009]]",
            f"friction_table = [[0.50, {tan}], [0.85, {tan}]]",
        )
        .replace(
            "cohesion_table_pa = [[0.50, 2000.0], [0.85, 0.0]]",
            f"cohesion_table_pa = [[0.50, {cohesion_pa}], [0.85, {cohesion_pa}]]",
        )
        .replace("angle_of_repose_deg = 33.0", f"angle_of_repose_deg = {min(max(phi_deg, 10), 60)}")
    )
    path = tmp / f"soil_{phi_deg}_{cohesion_pa}_{unit_weight}_{rd}.toml"
    path.write_text(text)
    return str(path)


def run(env: gym.Env, actions: list[tuple[float, float]], steps: int) -> tuple[float, int]:
    """Steps through the action schedule; returns the largest ledger drift and stalls."""
    _, info = env.reset(seed=4)
    total0 = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
    drift, stalls = 0.0, 0
    for k in range(steps):
        a = np.asarray(actions[min(k * len(actions) // steps, len(actions) - 1)], np.float32)
        obs, r, term, trunc, info = env.step(a)
        assert np.all(np.isfinite(obs)) and np.isfinite(r)
        assert np.all(np.isfinite(info["blade_force_n"]))
        assert 0.0 <= info["speed_m_s"] <= 0.8 + 1e-12  # the carrier never gains speed
        total = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
        drift = max(drift, abs(total - total0) / total0)
        stalls += int(info["stalled"])
        if term or trunc:
            break
    return drift, stalls


# Slam the blade down at full rate, push, pitch to both stops, then lift out.
SLAM = [(-1.0, 0.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, 0.0)]


@pytest.mark.parametrize(
    ("phi", "c", "gamma", "rd"),
    [
        (5, 0, 12_000, 0.0),
        (60, 0, 24_000, 1.0),
        (30, 200_000, 20_000, 0.5),
        (45, 50_000, 16_000, 1.0),
    ],
)
def test_extreme_soils_stay_finite_and_keep_their_soil(
    tmp_path: Path, phi: float, c: float, gamma: float, rd: float
) -> None:
    env = gym.make("SoilDoze-v0", soil=material(tmp_path, phi, c, gamma, rd))
    drift, stalls = run(env, SLAM, 200)
    assert drift < 1e-9
    if c >= 200_000:
        # A 200 kPa clay cut at full depth is beyond a 30 kN drawbar pull: it stalls.
        assert stalls > 0


@pytest.mark.parametrize("dt", [1 / 240, 1 / 60, 1 / 20])
def test_time_steps_from_1_240_to_1_20_stay_finite(dt: float) -> None:
    env = gym.make("SoilDoze-v0", dt_s=dt)
    drift, _ = run(env, SLAM, 120)
    assert drift < 1e-9


@pytest.mark.parametrize("angle_deg", [40.0, 100.0, 140.0, 159.0])
def test_blade_faces_through_the_fee_singularity_stay_finite(angle_deg: float) -> None:
    # With delta = 20 deg and phi ~ 36 deg, delta + rho + phi >= 180 deg once the face
    # leans forward past about 124 deg: the singular fallback carries those.
    env = gym.make("SoilDoze-v0", **{"blade.angle_deg": angle_deg})
    drift, _ = run(env, SLAM, 120)
    assert drift < 1e-9
