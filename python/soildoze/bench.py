"""Throughput of the SoilDoze envs beside Gymnasium's MuJoCo peers, measured in one run.

``python -m soildoze.bench [--seconds S] [--envs N]`` prints, for every registered
SoilDoze id and for ``Ant-v5`` and ``HalfCheetah-v5`` (when ``mujoco`` is installed: the
``bench`` extra), the steps per second of one env with random actions
(``gymnasium.utils.performance.benchmark_step``), then the native vector env's
throughput at 1 and 2 worker threads with N sub-envs.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from gymnasium.utils.performance import benchmark_step

import soildoze

PEERS = ("Ant-v5", "HalfCheetah-v5")


def single_env_rates(seconds: float) -> dict[str, float | None]:
    """Steps per second of one env with random actions, per id (None: not installed)."""
    rates: dict[str, float | None] = {}
    for env_id in (*soildoze.ENV_IDS, *PEERS):
        try:
            env = gym.make(env_id)
        except (ImportError, gym.error.DependencyNotInstalled):
            rates[env_id] = None
            continue
        env.reset(seed=0)
        rates[env_id] = float(benchmark_step(env, target_duration=seconds, seed=0))
        env.close()
    return rates


def vector_rate(env_id: str, num_envs: int, threads: int, seconds: float) -> float:
    """Env steps per second of the native vector env (random actions)."""
    venv = soildoze.SoilDozeVectorEnv(
        soildoze.ENV_IDS[env_id], num_envs=num_envs, num_threads=threads
    )
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (64, num_envs, 2)).astype(np.float32)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        venv.step(actions[steps % 64])
        steps += 1
    return steps * num_envs / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    """Runs the benchmark and prints the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="time per measurement, s")
    parser.add_argument("--envs", type=int, default=8, help="sub-envs of the vector env")
    args = parser.parse_args(argv)
    print("| env | steps/s, one env, random actions |")
    print("|---|---|")
    for env_id, rate in single_env_rates(args.seconds).items():
        shown = f"{rate:,.0f}" if rate is not None else "not installed (pip install '.[bench]')"
        print(f"| {env_id} | {shown} |")
    print()
    print(f"| vector env ({args.envs} sub-envs) | 1 thread | 2 threads | speed-up |")
    print("|---|---|---|---|")
    for env_id in soildoze.ENV_IDS:
        one = vector_rate(env_id, args.envs, 1, args.seconds)
        two = vector_rate(env_id, args.envs, 2, args.seconds)
        print(f"| {env_id} | {one:,.0f} | {two:,.0f} | {two / one:.2f}x |")


if __name__ == "__main__":
    main()
