"""Episode state: get_state/set_state, deepcopy and pickle continue byte for byte."""

from __future__ import annotations

import copy
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import soildoze
from soildoze.sb3 import NativeVecEnv
from soildoze.vector import SoilDozeVectorEnv


def _record(env: gym.Env, actions: np.ndarray) -> list[tuple[Any, ...]]:
    """Each step's observation bytes, reward, flags and info (repr: NaN equals NaN)."""
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.tobytes(), repr(float(r)), term, trunc, repr(sorted(info.items()))))
        if term or trunc:
            break
    return out


def _vector_record(venv: gym.vector.VectorEnv, actions: np.ndarray) -> list[tuple[Any, ...]]:
    out = []
    for a in actions:
        obs, r, term, trunc, info = venv.step(a)
        cols = sorted(
            (k, np.asarray(v).tobytes() if k != "soil_material" else repr(v))
            for k, v in info.items()
        )
        out.append((obs.tobytes(), r.tobytes(), term.tobytes(), trunc.tobytes(), repr(cols)))
    return out


@pytest.mark.parametrize("env_id", ["SoilDoze-v0", "SoilDozeBlade-v0"])
def test_deepcopy_and_pickle_mid_episode_continue_byte_for_byte(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    for a in rng.uniform(-1, 1, (80, 2)).astype(np.float32):
        env.step(a)
    copied = copy.deepcopy(env)
    pickled = pickle.loads(pickle.dumps(env))
    # 50 more identical random actions, out-of-range ones among them, then on to the
    # episode's end: the TimeLimit's count travels with the wrapped env.
    actions = rng.uniform(-1.5, 1.5, (600, 2)).astype(np.float32)
    original = _record(env, actions)
    assert len(original) >= 50
    assert _record(copied, actions) == original
    assert _record(pickled, actions) == original
    # The env's random stream for the next terrain was copied too.
    first = env.reset()[0].tobytes()
    assert copied.reset()[0].tobytes() == first and pickled.reset()[0].tobytes() == first


def test_a_state_restores_into_a_fresh_env_and_reads_back_the_same() -> None:
    env = gym.make("SoilDoze-v0")
    env.reset(seed=9)
    rng = np.random.default_rng(2)
    for a in rng.uniform(-1, 1, (120, 2)).astype(np.float32):
        env.step(a)
    state = env.unwrapped.get_state()
    assert isinstance(state, bytes) and state.startswith(soildoze.state.MAGIC)
    # The actions are 16 bytes a step; the header is small.
    assert 120 * 16 < len(state) < 120 * 16 + 2000
    other = gym.make("SoilDoze-v0")
    other.reset(seed=1234)  # another terrain: the restore replaces it
    other.unwrapped.set_state(state)
    assert other.unwrapped.get_state() == state
    np.testing.assert_array_equal(other.unwrapped.sim.heights, env.unwrapped.sim.heights)
    actions = rng.uniform(-1, 1, (50, 2)).astype(np.float32)
    assert _record(other, actions) == _record(env, actions)
    # A state saved right after a reset restores that reset.
    env.reset(seed=4)
    fresh = env.unwrapped.get_state()
    other.unwrapped.set_state(fresh)
    np.testing.assert_array_equal(other.unwrapped.sim.heights, env.unwrapped.sim.heights)


def test_a_state_of_another_scene_soil_overrides_or_version_is_refused() -> None:
    env = gym.make("SoilDoze-v0")
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))
    state = env.unwrapped.get_state()
    cases = [
        (gym.make("SoilDozeBlade-v0"), "of scene 'soildoze_blade_v0' .* got one of 'soildoze_v0'"),
        (gym.make("SoilDoze-v0", soil="sand"), r"soil='sand' .* got soil=None"),
        (
            gym.make("SoilDoze-v0", **{"task.speed_m_s": 1.0}),
            r"overrides \{'task.speed_m_s': 1.0\} .* got \{\}",
        ),
    ]
    for other, message in cases:
        other.reset(seed=3)
        before = other.unwrapped.get_state()
        with pytest.raises(soildoze.InvalidArgument, match=message):
            other.unwrapped.set_state(state)
        assert other.unwrapped.get_state() == before  # unchanged by the refusal
    target = gym.make("SoilDoze-v0").unwrapped
    magic = len(soildoze.state.MAGIC)
    newer = state[:magic] + (soildoze.state.STATE_VERSION + 1).to_bytes(4, "little")
    with pytest.raises(ValueError, match="expected layout version 1, got version 2"):
        target.set_state(newer + state[magic + 4 :])
    with pytest.raises(ValueError, match="no SoilDoze state"):
        target.set_state(b"\x80\x04not a state")
    prefix = soildoze.state.MAGIC + (1).to_bytes(4, "little")
    with pytest.raises(ValueError, match="expected a JSON object header, got list"):
        target.set_state(prefix + (2).to_bytes(4, "little") + b"[]")
    with pytest.raises(ValueError, match="bytes of actions"):
        target.set_state(state[:-8])
    with pytest.raises(ValueError, match="expected bytes"):
        target.set_state("state")  # type: ignore[arg-type]
    old = state.replace(f'"soildoze": "{soildoze.__version__}"'.encode(), b'"soildoze": "0.0.1"')
    with pytest.raises(ValueError, match=f"soildoze {soildoze.__version__} .* got 0.0.1"):
        target.set_state(old)


def test_vector_sub_env_states_and_deepcopy_continue_through_autoresets() -> None:
    # Episodes of 30 steps, so the copies cross a truncation and an autoreset.
    venv = SoilDozeVectorEnv("soildoze_v0", num_envs=3, num_threads=2, max_episode_steps=30)
    venv.reset(seed=0)
    rng = np.random.default_rng(3)
    for a in rng.uniform(-1, 1, (40, 3, 2)):
        venv.step(a)
    copied = copy.deepcopy(venv)
    pickled = pickle.loads(pickle.dumps(venv))
    states = [venv.get_state(i) for i in range(3)]
    # Sub-env states into another vector env, in another order.
    other = SoilDozeVectorEnv("soildoze_v0", num_envs=3, num_threads=1, max_episode_steps=30)
    other.reset(seed=77)
    for i in range(3):
        other.set_state(i, states[i])
    actions = rng.uniform(-1, 1, (50, 3, 2))
    original = _vector_record(venv, actions)
    assert _vector_record(copied, actions) == original
    assert _vector_record(pickled, actions) == original
    assert _vector_record(other, actions) == original
    with pytest.raises(soildoze.InvalidArgument, match="index: expected an index below 3"):
        venv.get_state(3)


def test_a_sub_env_state_restores_into_a_single_env_and_back() -> None:
    venv = SoilDozeVectorEnv("soildoze_v0", num_envs=2, num_threads=1)
    venv.reset(seed=10)
    rng = np.random.default_rng(4)
    for a in rng.uniform(-1, 1, (25, 2, 2)):
        venv.step(a)
    single = gym.make("SoilDoze-v0")
    single.reset(seed=0)
    single.unwrapped.set_state(venv.get_state(1))
    # float32 actions, as the single env takes them (the vector env widens them exactly).
    actions = rng.uniform(-1, 1, (40, 2, 2)).astype(np.float32)
    for a in actions:
        obs, rewards, *_ = venv.step(a)
        o, r, *_ = single.step(a[1])
        assert o.tobytes() == obs[1].tobytes() and float(r) == rewards[1]
    # And back: the single env's state into sub-env 0, which now steps as it does.
    venv.set_state(0, single.unwrapped.get_state())
    assert venv.batch.observations()[0].tobytes() == o.tobytes()
    for a in rng.uniform(-1, 1, (10, 2, 2)).astype(np.float32):
        obs, *_ = venv.step(a)
        o, *_ = single.step(a[0])
        assert obs[0].tobytes() == o.tobytes()


def test_the_episode_is_recorded_in_the_core_whoever_steps_the_batch() -> None:
    # NativeVecEnv steps and resets the batch itself (SB3's same-step autoreset).
    venv = gym.make_vec("SoilDoze-v0", num_envs=2, vectorization_mode="vector_entry_point")
    sb3 = NativeVecEnv(venv, seed=0)
    sb3.reset()
    rng = np.random.default_rng(5)
    for a in rng.uniform(-1, 1, (30, 2, 2)):
        sb3.step(a)
    native = venv.unwrapped
    seed, actions = native.batch.episode(1)
    assert actions.shape == (30, 2) and np.all(np.abs(actions) <= 1)  # clipped by the adapter
    sim = soildoze.Sim("soildoze_v0")
    sim.replay(seed, actions)
    assert sim.episode_seed == seed and sim.actions.tobytes() == actions.tobytes()
    native.batch.step(np.zeros((2, 2)))
    assert sim.step([0.0, 0.0])[0].tobytes() == native.batch.observations()[1].tobytes()
    with pytest.raises(soildoze.InvalidArgument, match="actions"):
        sim.replay(seed, np.zeros((3, 3)))
    with pytest.raises(soildoze.InvalidArgument, match="finite"):
        sim.replay(seed, np.full((1, 2), np.nan))
