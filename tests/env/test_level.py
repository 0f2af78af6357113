"""SoilDozeLevel-v0: the site task's spaces, vector env, state, bounds and baselines."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import soildoze
from soildoze.level import SoilDozeLevelEnv


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_the_spaces_are_a_dict_of_maps_and_four_actions() -> None:
    env = gym.make("SoilDozeLevel-v0")
    obs, info = env.reset(seed=0)
    assert isinstance(env.observation_space, gym.spaces.Dict)
    assert {k: v.shape for k, v in obs.items()} == {
        "ego": (256,),
        "site": (96,),
        "proprio": (len(soildoze.SITE_PROPRIO_NAMES),),
    }
    assert env.unwrapped.map_shapes == {"ego": (16, 16), "site": (12, 8)}
    assert env.action_space.shape == (4,)
    assert env.spec is not None and env.spec.max_episode_steps == 3000
    # The coarse map is the site's error: its blocks' mean is the (balanced) net, 0.
    assert abs(float(obs["site"].mean())) < 1e-3
    assert info["rms_error_m"] > 0.05 and not info["leveled"]


def test_the_proprioception_carries_the_chassis_attitude_on_a_cross_slope() -> None:
    # Parked across ground rising to the left at 0.2 (11.3 deg), the rigid machine rolls
    # with the ground (left side up, positive) and pitches little; the observation says
    # what the info does, to float32.
    env = gym.make(
        "SoilDozeLevel-v0", **{"vehicle.dynamics": "rigid", "terrain.slope_y": 0.2}
    )
    obs, _ = env.reset(seed=0)
    names = soildoze.SITE_PROPRIO_NAMES
    for _ in range(20):
        obs, *_, info = env.step(np.zeros(4, dtype=np.float32))
    _, pitch, roll = info["chassis_yaw_pitch_roll_rad"]
    p = obs["proprio"]
    assert p[names.index("chassis_roll_rad")] == pytest.approx(roll, abs=1e-6)
    assert p[names.index("chassis_pitch_rad")] == pytest.approx(pitch, abs=1e-6)
    assert roll == pytest.approx(np.arctan(0.2), abs=np.radians(1.5))
    assert abs(pitch) < np.radians(1.5)


def test_a_wrong_action_is_refused_naming_its_shape_and_changes_nothing() -> None:
    env = gym.make("SoilDozeLevel-v0")
    env.reset(seed=1)
    before = env.unwrapped.get_state()
    with pytest.raises(soildoze.InvalidAction, match=r"expected shape \(4,\)"):
        env.step(np.zeros(2, dtype=np.float32))
    with pytest.raises(soildoze.InvalidAction, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    assert env.unwrapped.get_state() == before


def test_a_lane_env_refuses_a_site_scene_and_names_the_id_to_use() -> None:
    with pytest.raises(ValueError, match="SoilDozeLevel-v0"):
        gym.make("SoilDoze-v0", scene="soildoze_level_v0")


def test_the_vector_env_equals_the_single_envs() -> None:
    n, steps = 3, 40
    venv = gym.make_vec("SoilDozeLevel-v0", num_envs=n, vectorization_mode="vector_entry_point")
    singles = [gym.make("SoilDozeLevel-v0") for _ in range(n)]
    obs, _ = venv.reset(seed=10)
    firsts = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    for i in range(n):
        assert _same({k: v[i] for k, v in obs.items()}, firsts[i])
    rng = np.random.default_rng(0)
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        obs, r, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            o, ri, ti, _, inf = e.step(a[i])
            assert _same({k: v[i] for k, v in obs.items()}, o)
            assert r[i] == ri and term[i] == ti
            assert info["rms_error_m"][i] == inf["rms_error_m"]
            assert info["out_of_bounds"][i] == inf["out_of_bounds"]


def test_a_copy_steps_on_as_the_original_would() -> None:
    env = SoilDozeLevelEnv()
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(20):
        env.step(rng.uniform(-1, 1, 4).astype(np.float32))
    copied = copy.deepcopy(env)
    a = rng.uniform(-1, 1, (10, 4)).astype(np.float32)
    for row in a:
        o1, r1, *_ = env.step(row)
        o2, r2, *_ = copied.step(row)
        assert _same(o1, o2) and r1 == r2


def test_backing_off_the_site_fails_the_episode() -> None:
    env = gym.make("SoilDozeLevel-v0")
    env.reset(seed=0)
    for _ in range(200):
        _, r, term, trunc, info = env.step(np.array([-1, -1, 0.3, 0], dtype=np.float32))
        if term:
            break
    assert term and info["out_of_bounds"] and info["reward_fail"] == -1.0
    terms = ("progress", "stall", "effort", "time", "fail")
    assert r == pytest.approx(sum(info[f"reward_{k}"] for k in terms), abs=1e-12)


@pytest.mark.parametrize("seed", [20000, 20001])
def test_the_planner_spreads_the_piles_inside_the_site_and_the_ledger_holds(seed: int) -> None:
    """A whole episode of the scripted planner: it stays on the site and cuts the error.

    On these held-out sites it ends at 0.31 and 0.43 of the initial RMS error (README,
    "SoilDozeLevel-v0"); under 0.55 leaves room for changes of the physics, not for a
    planner that no longer spreads (without erosion, so with towers of pushed soil, it
    ended at 0.53 and 0.39 and at 0.67 over 20 sites).
    """
    env = gym.make("SoilDozeLevel-v0")
    obs, info = env.reset(seed=seed)
    total = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
    rms0 = info["rms_error_m"]
    planner = soildoze.LevelPlanner()
    phases = set()
    while True:
        obs, r, term, trunc, info = env.step(planner(obs))
        phases.add(planner.phase)
        if term or trunc:
            break
    assert not info["out_of_bounds"], "the planner left the site"
    assert {"approach", "turn", "push"} <= phases
    assert info["rms_error_m"] < 0.55 * rms0, f"RMS {rms0:.3f} -> {info['rms_error_m']:.3f} m"
    now = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
    assert now == pytest.approx(total, rel=1e-9)


@pytest.mark.parametrize("seed", [30002, 30003])
def test_on_the_rigid_machine_the_planner_goes_over_pile_crests_without_rolling_over(
    seed: int,
) -> None:
    """Over a pile's crest onto its far face the planner lowers the blade.

    On these sites the rapier3d machine, its arms raised while it backed out over a crest,
    pitched nose down to 83 deg about its blade and rolled over (at steps 896 and 1522);
    its forward tipping limit with the arms raised is 34.7 deg (tests/rigid.rs), about a
    pile's repose. Each site must pitch it past the guard's angle, so the guard is what
    is tried here.
    """
    env = gym.make("SoilDozeLevel-v0", **{"vehicle.dynamics": "rigid"})
    obs, info = env.reset(seed=seed)
    planner = soildoze.LevelPlanner()
    pitch = soildoze.SITE_PROPRIO_NAMES.index("chassis_pitch_rad")
    nose_down, steps = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(planner(obs))
        nose_down, steps = min(nose_down, float(obs["proprio"][pitch])), steps + 1
        if term or trunc:
            break
    assert nose_down < -planner.nose_down_rad, f"never pitched past the guard ({nose_down:.2f})"
    assert not info["tipped"], f"rolled over at step {steps}"
    assert not info["out_of_bounds"]
