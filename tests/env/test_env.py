"""SoilDoze-v0 as a Gymnasium env: the checker, determinism, bad actions, rendering."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import soildoze

IDS = [*soildoze.ENV_IDS, *soildoze.LEVEL_ENV_IDS]


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker_passes_with_warnings_as_errors(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_reward_terms_sum_to_the_reward_and_the_ledger_holds() -> None:
    env = gym.make("SoilDoze-v0")
    _, info = env.reset(seed=3)
    total0 = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
    rng = np.random.default_rng(0)
    for _ in range(120):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        terms = info["reward_progress"] + info["reward_stall"] + info["reward_effort"]
        assert reward == pytest.approx(terms, abs=1e-12)
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        total = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
        # Solids are conserved to round-off of summing ~10^4 cells.
        assert total == pytest.approx(total0, rel=1e-9)
        if terminated or truncated:
            break


def test_grading_down_to_target_beats_riding_above_it() -> None:
    """Holding the edge at the target grade removes error; riding 0.2 m above does not."""

    def run(offset: float) -> float:
        env = gym.make("SoilDoze-v0")
        obs, _ = env.reset(seed=1)
        ret = 0.0
        for _ in range(1000):
            # The scripted grader (with its stall guard), aimed `offset` above the target.
            shifted = obs.copy()
            shifted[128 + 1] -= offset
            obs, r, term, trunc, _ = env.step(soildoze.grade_controller(shifted))
            ret += float(r)
            if term or trunc:
                break
        return ret

    assert run(0.0) > run(0.2) + 0.05


def test_bad_actions_raise_and_leave_the_state_unchanged() -> None:
    env = gym.make("SoilDoze-v0").unwrapped
    env.reset(seed=0)
    before = env.sim.heights.copy()
    for bad in ([np.nan, 0.0], [0.0, np.inf], [0.0, 0.0, 0.0]):
        with pytest.raises(ValueError, match="action"):
            env.step(np.asarray(bad, dtype=np.float32))
        with pytest.raises(soildoze.InvalidAction):
            env.step(np.asarray(bad, dtype=np.float32))
    np.testing.assert_array_equal(env.sim.heights, before)
    # Out-of-range values are clipped, not refused.
    env.step(np.asarray([5.0, -5.0], dtype=np.float32))


def test_overrides_and_bad_kwargs() -> None:
    env = gym.make("SoilDoze-v0", soil="sand", cell_size_m=0.2)
    _, info = env.reset(seed=0)
    assert info["soil_material"].lower() == "sand"
    assert env.unwrapped.sim.heights.shape == (20, 115)  # 4 m by 23 m at 0.2 m
    with pytest.raises(soildoze.SceneError, match="cell_size_m"):
        gym.make("SoilDoze-v0", cell_size_m=-1.0)
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("SoilDoze-v0", render_mode="bogus")


def test_a_missing_pygame_names_the_extra_that_installs_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame raises ImportError
    with pytest.raises(gym.error.DependencyNotInstalled, match=r"pip install 'soildoze\[render\]'"):
        gym.make("SoilDoze-v0", render_mode="human")
    # rgb_array needs no pygame.
    env = gym.make("SoilDoze-v0", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (480, 640, 3)


def test_the_sb3_adapter_without_sb3_names_the_extra_that_installs_it() -> None:
    code = (
        "import sys; sys.modules['stable_baselines3'] = None\n"
        "import gymnasium as gym\n"
        "try:\n"
        "    import soildoze.sb3\n"
        "except gym.error.DependencyNotInstalled as e:\n"
        "    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pip install 'soildoze[train]'" in out.stdout, out.stderr


def test_a_soil_that_is_no_preset_nor_file_names_both_forms(tmp_path: Path) -> None:
    presets = sorted(
        p.split("/")[1][: -len(".toml")] for p in soildoze.asset_paths() if p.startswith("soils/")
    )
    for make in (
        lambda soil: gym.make("SoilDoze-v0", soil=soil),
        lambda soil: gym.make_vec(
            "SoilDoze-v0", num_envs=2, vectorization_mode="vector_entry_point", soil=soil
        ),
    ):
        with pytest.raises(soildoze.MaterialError) as err:
            make("mud")
        message = str(err.value)
        assert message.startswith("mud: material: expected a soil preset (")
        assert ", ".join(presets) in message and "path of a material TOML file" in message
        assert isinstance(err.value, soildoze.SceneError)
    # Both forms work: a preset by name in any case, a material file by its path.
    (tmp_path / "mud.toml").write_text(soildoze.asset("soils/loam.toml"))
    for soil in ("LOAM", str(tmp_path / "mud.toml")):
        _, info = gym.make("SoilDoze-v0", soil=soil).reset(seed=0)
        assert info["soil_cohesion_pa"] > 0.0, soil


def _rollout(seed: int, env_id: str = "SoilDoze-v0") -> str:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape

    def raw(o: object) -> str:
        # A site's Dict observation: every part, in order.
        parts = o.values() if isinstance(o, dict) else [o]
        return "".join(np.asarray(p).tobytes().hex() for p in parts)

    digest = [raw(obs)]
    for _ in range(50):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, shape).astype(np.float32))
        # Every info value too (the machine's tracks, attitude, FEE terms, ...).
        digest.append(raw(obs) + repr(float(r)) + repr(sorted(info.items())))
    return json.dumps(digest)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_bytes_in_two_processes_and_seeds_differ(env_id: str) -> None:
    code = (
        "import sys; sys.path[:0] = [%r]; from test_env import _rollout; "
        f"print(_rollout(7, {env_id!r}))"
    )
    here = __file__.rsplit("/", 1)[0]
    outs = [
        subprocess.run(
            [sys.executable, "-c", code % here], capture_output=True, text=True, check=True
        ).stdout
        for _ in range(2)
    ]
    assert outs[0] == outs[1] == _rollout(7, env_id) + "\n"
    assert _rollout(8, env_id) != _rollout(7, env_id)


def test_rgb_frame_is_not_blank() -> None:
    env = gym.make("SoilDoze-v0", render_mode="rgb_array")
    env.reset(seed=2)
    for _ in range(30):
        env.step(np.asarray([-1.0, 0.0], dtype=np.float32))
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 100
    # The default frame is the camera view over the side profile, 2/3 and 1/3 of it; the
    # earlier default, the top view over the profile, is still there by name.
    sim = env.unwrapped.sim
    np.testing.assert_array_equal(frame[:320], sim.render(640, 320, "camera"))
    np.testing.assert_array_equal(frame[320:], sim.render(640, 160, "side"))
    both = sim.render(640, 256, "top+side")
    np.testing.assert_array_equal(both[:128], sim.render(640, 128, "top"))
    np.testing.assert_array_equal(both[128:], sim.render(640, 128, "side"))
    with pytest.raises(ValueError, match="render_view"):
        gym.make("SoilDoze-v0", render_view="front")
    with pytest.raises(soildoze.InvalidArgument, match="view"):
        sim.render(64, 64, "front")


def test_the_camera_follows_the_machine_and_renders_the_state_it_is_given() -> None:
    # Where the blade lands in the frame against its projection is the renderer's own test
    # (rust/soildoze-render/src/camera.rs); here: the env's camera view as a user gets it.
    env = gym.make("SoilDoze-v0", render_mode="rgb_array", render_view="camera")
    env.reset(seed=3)
    first = env.render()
    assert first.shape == (480, 640, 3) and first.dtype == np.uint8
    for _ in range(20):
        env.step(np.zeros(2, np.float32))
    before = env.render()

    # The chase camera moves with the machine: its lit yellow body stays in the same part
    # of the frame while the machine drives on.
    def body(f: np.ndarray) -> np.ndarray:
        return np.argwhere((f[..., 0] > 200) & (f[..., 1] > 140) & (f[..., 2] < 40))

    b0, b1 = body(first), body(before)
    assert len(b0) > 500 and np.all(np.abs(np.median(b0, 0) - np.median(b1, 0)) < 10)
    twin = copy.deepcopy(env)
    for _ in range(5):
        env.step(np.asarray([1.0, 0.0], np.float32))
        twin.step(np.asarray([1.0, 0.0], np.float32))
    after = env.render()
    assert not np.array_equal(before, after)
    # The same state renders the same bytes, in a copy too.
    np.testing.assert_array_equal(after, twin.render())
    np.testing.assert_array_equal(after, env.unwrapped.sim.render(640, 480, "camera"))


def test_the_side_profile_shows_the_ground_and_the_blade_where_they_are() -> None:
    width, height = 460, 200
    env = gym.make(
        "SoilDoze-v0",
        render_mode="rgb_array",
        render_view="side",
        render_width=width,
        render_height=height,
    )
    obs, _ = env.reset(seed=0)
    for _ in range(100):
        obs, _, _, _, info = env.step(soildoze.grade_controller(obs))
    frame = env.render().astype(int)
    assert frame.shape == (height, width, 3)
    # Columns span the grid along x, as the top view's do (origin -3 m, 23 m long).
    s0, s1 = -3.0, 20.0
    column = lambda x: int((x - s0) / (s1 - s0) * width)  # noqa: E731
    blade = np.all(frame == [25, 25, 25], axis=2)
    cols = np.flatnonzero(blade.any(axis=0))
    assert len(cols) and abs(np.median(cols) - column(info["edge_m"][0])) <= 4
    # The ground line rises and falls with the ground along the path (y = 0): the soil
    # (not sky) reaches higher in the frame over the highest ground than over the lowest.
    sky = np.array([40, 44, 52])
    ground = env.unwrapped.sim.heights[19:21, 10:220].mean(axis=0)  # away from the ends
    top_soil = lambda c: int(np.argmax(np.any(frame[:, c] != sky, axis=1)))  # noqa: E731
    hi = column(-3.0 + 0.1 * (10 + np.argmax(ground) + 0.5))
    lo = column(-3.0 + 0.1 * (10 + np.argmin(ground) + 0.5))
    assert ground.max() - ground.min() > 0.1
    assert top_soil(hi) < top_soil(lo) - 5


@pytest.mark.parametrize("scene", [s for s in soildoze.scenes()])
def test_every_scene_steps_finite_without_ledger_drift(scene: str) -> None:
    """Every scene in envs/: grading scenes through the env, the others through the rig."""
    if scene.startswith("soildoze"):
        site = scene in soildoze.LEVEL_ENV_IDS.values()
        env = gym.make("SoilDozeLevel-v0" if site else "SoilDoze-v0", scene=scene)
        _, info = env.reset(seed=5)
        total0 = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
        rng = np.random.default_rng(5)
        for _ in range(60):
            a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            obs, r, term, trunc, info = env.step(a)
            parts = obs.values() if isinstance(obs, dict) else [obs]
            assert all(np.all(np.isfinite(p)) for p in parts) and np.isfinite(r)
            assert np.all(np.isfinite(info["blade_force_n"]))
        total = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
        assert total == pytest.approx(total0, rel=1e-9)
    else:
        rig = soildoze.BladeRig(scene)
        before = rig.ledger()
        out = rig.run(depth=0.1, speed=0.5, duration=1.0)
        assert np.all(np.isfinite(out["fx"])) and np.all(np.isfinite(out["fz"]))
        after = rig.ledger()
        assert after["total"] == pytest.approx(before["total"], rel=1e-9)


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_checker_passes_with_warnings_as_errors(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(gym.make(env_id), warn=True)


def test_random_soils_draw_a_preset_per_episode_from_the_seed() -> None:
    env = gym.make("SoilDoze-v0", **{"task.random_soils": "sand,clay,gravel"})
    drawn = {env.reset(seed=s)[1]["soil_material"].lower() for s in range(12)}
    assert drawn <= {"sand", "clay", "gravel"} and len(drawn) >= 2
    again = [env.reset(seed=s)[1]["soil_material"] for s in (3, 3)]
    assert again[0] == again[1]
