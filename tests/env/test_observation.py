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


def test_the_env_docstring_table_names_every_observation_entry_in_order():
    env = soildoze.SoilDozeEnv()
    doc = soildoze.SoilDozeEnv.__doc__
    section = doc.split("## Observation Space")[1].split("## ")[0]
    rows = [
        [cell.strip() for cell in line.strip().strip("|").split("|")]
        for line in section.splitlines()
        if line.strip().startswith("|") and not line.strip().startswith("|--")
    ][1:]  # the header row
    (index, name, lo, hi, unit, _), *proprio = rows
    n_map = env.sim.map_shape[0] * env.sim.map_shape[1]
    assert (index, name) == (f"0-{n_map - 1}", "height map") and unit == "m"
    # The proprioception rows: exactly PROPRIO_NAMES, in order, at their indices.
    assert [r[1] for r in proprio] == list(PROPRIO_NAMES)
    assert [int(r[0]) for r in proprio] == [
        proprio_index(n, env.sim.observation_len) for n in PROPRIO_NAMES
    ]
    assert int(proprio[-1][0]) + 1 == env.observation_space.shape[0]
    # Bounds are the space's; units are the ones the names carry.
    space = env.observation_space
    for r in rows:
        assert (float(r[2]), float(r[3])) == (float(space.low.min()), float(space.high.max()))
    suffix_unit = {"_m": "m", "_rad": "rad", "_m_s": "m/s", "_rad_s": "rad/s"}
    for r in proprio:
        unit = next(
            (
                u
                for s, u in sorted(suffix_unit.items(), key=lambda kv: -len(kv[0]))
                if r[1].endswith(s)
            ),
            "1",
        )
        assert r[4] == unit, r
    assert "## Version History" in doc and "- v0:" in doc.split("## Version History")[1]
