"""Hostile inputs raise a named ``SoilDozeError`` quickly, in bounded memory, and leave a
working env behind: sizes past the state budget, values that would hang a step, NaN and
infinities, files that are not small regular files, a step after the episode ended, and a
long native call that Ctrl-C must stop."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import textwrap
import time

import gymnasium as gym
import numpy as np
import pytest

import soildoze

#: (env id, keyword arguments, the key the error must name).
HOSTILE = [
    ("SoilDoze-v0", {"cell_size_m": 0.0016}, "grid.cell_size_m"),
    ("SoilDoze-v0", {"grid.length_m": 2000.0, "grid.width_m": 200.0}, "grid.cell_size_m"),
    ("SoilDoze-v0", {"task.frame_skip": 10**12}, "task.frame_skip"),
    ("SoilDoze-v0", {"fee.cutoff_distance_m": 1e6}, "fee.cutoff_distance_m"),
    ("SoilDozeBlade-v0", {"blade.width_m": 1e12}, "blade.width_m"),
    ("SoilDozeBlade-v0", {"terrain.slope_y": 2**63 - 1}, "terrain.slope_y"),
    ("SoilDoze-v0", {"task.map_ahead": 2**63 - 1}, "task.map_ahead"),
    ("SoilDoze-v0", {"task.lane_start_x_m": -math.inf}, "task.lane_start_x_m"),
    ("SoilDoze-v0", {"task.lane_end_x_m": math.inf}, "task.lane_end_x_m"),
    ("SoilDoze-v0", {"task.pitch_limit_rad": -1.0}, "task.pitch_limit_rad"),
    ("SoilDoze-v0", {"scene": "/dev/zero"}, "/dev/zero"),
] + [
    ("SoilDoze-v0", {key: math.nan}, key)
    for key in [
        "task.target_height_m",
        "task.map_behind_m",
        "task.start_edge_height_m",
        "task.effort_penalty",
        "task.stall_penalty",
        "task.pitch_limit_rad",
        "task.stall_speed_fraction",
        "vehicle.start_x_m",
        "vehicle.start_y_m",
        "vehicle.yaw_deg",
    ]
]


@pytest.mark.parametrize(("env_id", "kwargs", "key"), HOSTILE, ids=[str(k) for _, k, _ in HOSTILE])
def test_hostile_values_raise_a_named_error_quickly(env_id: str, kwargs: dict, key: str) -> None:
    t0 = time.monotonic()
    with pytest.raises(soildoze.SoilDozeError, match=key.replace(".", r"\.")):
        gym.make(env_id, **kwargs)
    assert time.monotonic() - t0 < 2.0
    # The process is fine: a default env still builds and steps.
    env = gym.make(env_id)
    env.reset(seed=0)
    obs, reward, *_ = env.step(np.zeros(2, np.float32))
    assert np.all(np.isfinite(obs)) and math.isfinite(float(reward))


def test_sizes_past_the_budget_are_refused_before_they_allocate() -> None:
    # Under a 1.5 GB address-space limit: the refusal must come before any allocation
    # (the 3.6e7-cell grid took 7.9 GB when it was accepted).
    code = textwrap.dedent(
        """
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, 1_500_000_000))
        import soildoze
        try:
            soildoze.Sim("soildoze_v0", cell_size_m=0.0016)
        except soildoze.SceneError as e:
            print("refused:", e)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "refused:" in out.stdout and "GiB" in out.stdout, out.stdout


def test_the_vector_env_refuses_absurd_thread_counts() -> None:
    with pytest.raises(soildoze.InvalidArgument, match="num_threads"):
        soildoze.SoilDozeVectorEnv(num_envs=2, num_threads=100_000)


def test_stepping_after_termination_raises_until_reset() -> None:
    env = gym.make("SoilDozeBlade-v0").unwrapped
    env.reset(seed=0)
    for _ in range(1000):
        *_, terminated, _, _ = env.step(np.array([1.0, 0.0], np.float32))
        if terminated:
            break
    assert terminated
    with pytest.raises(soildoze.SoilDozeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))


def test_a_refused_rig_command_leaves_the_terrain_as_it_was() -> None:
    rig = soildoze.BladeRig("blade_fee")
    rig.run(depth=0.1, speed=0.5, duration=0.5, reset=False)
    before = rig.heights.copy()
    with pytest.raises(soildoze.InvalidArgument, match="depth"):
        rig.run(depth=math.nan, speed=0.5, duration=0.5)
    np.testing.assert_array_equal(rig.heights, before)


def test_ctrl_c_stops_a_long_rig_run_within_a_second() -> None:
    # An hour of blade motion at 1 ms steps (3.6e6 steps) would take many minutes: SIGINT
    # must end it.
    code = textwrap.dedent(
        """
        import soildoze
        rig = soildoze.BladeRig("blade_fee", dt_s=1e-3)
        try:
            soildoze.BladeRig("blade_fee", dt_s=1e-5).run(depth=0.1, speed=0.5, duration=3600.0)
        except soildoze.InvalidArgument as e:
            assert "duration" in str(e)
        print("ready", flush=True)
        try:
            rig.run(depth=0.1, speed=0.5, duration=3600.0)
            print("finished", flush=True)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
        """
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        line = p.stdout.readline().strip()
        elapsed = time.monotonic() - t0
    finally:
        p.kill()
        p.wait()
    assert line == "interrupted"
    assert elapsed < 1.0


@pytest.mark.parametrize(
    "action",
    [
        np.array([0.5 + 1j, 0.0]),
        np.array(["0.5", "0.0"]),
        np.array(["2026-01-01", "2026-01-02"], dtype="datetime64[D]"),
        np.array([object(), 0.0], dtype=object),
    ],
    ids=["complex", "str", "datetime", "object"],
)
def test_actions_that_are_not_real_numbers_are_refused(action: np.ndarray) -> None:
    env = gym.make("SoilDozeBlade-v0").unwrapped
    obs0, _ = env.reset(seed=0)
    with pytest.raises(soildoze.InvalidAction, match="real numbers"):
        env.step(action)
    venv = soildoze.SoilDozeVectorEnv(scene="soildoze_blade_v0", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(soildoze.InvalidAction, match="real numbers"):
        venv.step(np.stack([action, action]))
    # Integer and half-precision actions are real numbers and step as their float64 values.
    obs_int, *_ = env.step(np.array([0, 1], np.int64))
    env.reset(seed=0)
    obs_f64, *_ = env.step(np.array([0.0, 1.0]))
    np.testing.assert_array_equal(obs_int, obs_f64)
    assert env.observation_space.contains(obs0)


def test_native_calls_take_any_real_dtype_and_refuse_the_rest() -> None:
    rig = soildoze.BladeRig("blade_fee")
    n = 30
    profile = {"depth": np.full(n, 0.1), "speed": np.full(n, 0.5), "blade_angle": np.full(n, 1.4)}
    as64 = rig.run_profile(**profile)
    as32 = rig.run_profile(**{k: v.astype(np.float32) for k, v in profile.items()})
    # float32 rounds the commands; the runs agree to that rounding, not to the bit.
    np.testing.assert_allclose(as32["fx"], as64["fx"], rtol=1e-4)
    with pytest.raises(soildoze.InvalidArgument, match="depth"):
        rig.run_profile(**{**profile, "depth": np.array(["0.1"] * n)})
    batch = soildoze.SimBatch("soildoze_blade_v0", 2, 1, None, 0)
    obs32, *_ = batch.step(np.zeros((2, 2), np.float32))
    batch = soildoze.SimBatch("soildoze_blade_v0", 2, 1, None, 0)
    obs64, *_ = batch.step(np.zeros((2, 2)))
    np.testing.assert_array_equal(obs32, obs64)
    with pytest.raises(ValueError, match="actions"):
        batch.step(np.zeros((2, 2), complex))


def test_one_env_stepped_from_two_threads_says_so() -> None:
    import threading

    # A long step (1,000 physics steps with particles, about 0.1 s) holds the native
    # episode while another thread calls.
    env = gym.make("SoilDozeParticles-v0", **{"task.frame_skip": 1000}).unwrapped
    env.reset(seed=0)
    started = threading.Event()

    def long_step() -> None:
        started.set()
        env.step(np.array([-1.0, 0.0], np.float32))

    t = threading.Thread(target=long_step)
    t.start()
    started.wait()
    time.sleep(0.02)
    try:
        with pytest.raises(soildoze.SoilDozeError, match="another thread"):
            env.step(np.zeros(2, np.float32))
    finally:
        t.join()


def test_an_fee_outer_product_too_large_is_refused_before_it_is_copied() -> None:
    t0 = time.monotonic()
    with pytest.raises(soildoze.InvalidArgument, match="evaluations"):
        soildoze.fee(depth=np.full((20_000, 1), 0.1), blade_angle=1.4, surface_angle=0.0,
                     friction_angle=np.full((1, 20_000), 0.6), cohesion=0.0, unit_weight=17e3,
                     tool_friction_angle=0.2, adhesion=0.0, surcharge=0.0)
    assert time.monotonic() - t0 < 2.0


def test_a_random_soil_that_is_neither_preset_nor_file_names_the_key() -> None:
    with pytest.raises(soildoze.SceneError, match=r"task\.random_soils.*preset"):
        gym.make("SoilDoze-v0", **{"task.random_soils": "sand,x"})
    env = gym.make("SoilDoze-v0", **{"task.random_soils": "sand,clay"})
    env.reset(seed=0)
