"""soildoze.observation: the names and indices of the proprioception match what the env
reports."""

import numpy as np
import pytest

import soildoze
from soildoze.observation import PROPRIO_LEN, PROPRIO_NAMES, proprio_index


@pytest.mark.parametrize("scene", ["soildoze_v0", "soildoze_blade_v0"])
def test_proprioception_ends_the_observation_in_the_named_order(scene):
    sim = soildoze.Sim(scene)
    assert sim.proprio_len == PROPRIO_LEN == len(set(PROPRIO_NAMES))
    assert sim.observation_len == sim.map_shape[0] * sim.map_shape[1] + PROPRIO_LEN
    obs, info = sim.reset(3)
    for _ in range(20):
        obs, _, _, info = sim.step([-0.3, 0.5])
    at = {name: float(obs[proprio_index(name)]) for name in PROPRIO_NAMES}
    # Both scenes grade to a target at z = 0; the observation is float32.
    assert at["edge_above_target_m"] == pytest.approx(info["edge_m"][2], abs=1e-6)
    assert at["speed_ratio"] == pytest.approx(info["speed_m_s"] / 0.8, abs=1e-6)
    assert at["pitch_rad"] > 0.0
    slip = float(np.mean(info["track_slip"])) if "track_slip" in info else 0.0
    assert at["track_slip"] == pytest.approx(slip, abs=1e-6)


def test_indices_count_from_the_end_or_from_the_start():
    assert proprio_index("edge_above_ground_m") == -PROPRIO_LEN
    assert proprio_index("track_slip") == -1
    assert proprio_index("edge_above_target_m", obs_len=138) == 129
    obs = np.arange(2 * 138, dtype=np.float32).reshape(2, 138)
    assert np.array_equal(obs[..., proprio_index("pitch_rad")], obs[:, 130])


def test_bad_names_and_lengths_are_refused():
    with pytest.raises(KeyError, match="edge_above_ground_m"):
        proprio_index("edge_height")
    with pytest.raises(ValueError, match="obs_len"):
        proprio_index("pitch_rad", obs_len=4)
