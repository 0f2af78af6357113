"""Seeded rollouts hashed to bytes: the record that a refactor must not move.

``python tests/golden/rollouts.py`` rewrites ``rollouts.json`` from the installed package;
do that only when a change is meant to move the physics (and say so in CHANGELOG.md).
``tests/env/test_golden.py`` recomputes every hash and compares.

A hash covers the observations, rewards, terminations and the info values of the keys
recorded with it (keys added later do not move it), as their exact float64/float32 bytes.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
RECORD = HERE / "rollouts.json"

#: (name, env id, seed, steps).
ENV_CASES = [
    ("SoilDoze-v0", "SoilDoze-v0", 7, 120),
    ("SoilDozeBlade-v0", "SoilDozeBlade-v0", 7, 120),
    ("SoilDozeParticles-v0", "SoilDozeParticles-v0", 7, 150),
    ("SoilDoze-v0 erosion+compaction clay", "SoilDoze-v0", 3, 60),
    ("SoilDozeLevel-v0", "SoilDozeLevel-v0", 7, 120),
]
#: Extra keyword arguments per case name.
ENV_KWARGS: dict[str, dict[str, Any]] = {
    "SoilDoze-v0 erosion+compaction clay": {"soil": "clay", "erosion": True, "compaction": True},
}
#: (name, env id, sub-envs, seed, steps) of the native vector env.
VECTOR_CASES = [
    ("vector SoilDoze-v0", "SoilDoze-v0", 3, 11, 320),
    ("vector SoilDozeBlade-v0", "SoilDozeBlade-v0", 3, 11, 320),
]
#: (scene, soil, depth, speed, duration) of the blade rig.
RIG_CASES = [
    ("blade_fee", "sand", 0.1, 0.5, 1.0),
    ("blade_default", "loam", 0.15, 0.8, 1.0),
    ("blade_particles", "sand", 0.1, 0.5, 0.5),
]


def _feed(h: Any, value: Any) -> None:
    if isinstance(value, (bool, np.bool_)):
        h.update(b"T" if value else b"F")
    elif isinstance(value, (int, float, np.floating, np.integer)):
        h.update(np.float64(value).tobytes())
    elif isinstance(value, str):
        h.update(value.encode())
    else:
        h.update(np.ascontiguousarray(np.asarray(value)).tobytes())


def _feed_obs(h: Any, obs: Any) -> None:
    # A site's Dict observation: every part, in order; a lane's flat vector as it is.
    for part in obs.values() if isinstance(obs, dict) else [obs]:
        h.update(np.ascontiguousarray(part).tobytes())


def env_rollout(env_id: str, seed: int, steps: int, keys: list[str] | None, **kwargs: Any) -> dict:
    """Hashes a rollout of pseudo-random actions drawn from ``seed``."""
    import gymnasium as gym

    import soildoze  # noqa: F401 (registers the ids)

    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    keys = sorted(info) if keys is None else keys
    h = hashlib.sha256()
    _feed_obs(h, obs)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        _feed_obs(h, obs)
        _feed(h, reward)
        _feed(h, terminated)
        for k in keys:
            _feed(h, info.get(k, "<missing>"))
        if terminated or truncated:
            obs, info = env.reset()
    env.close()
    return {"sha256": h.hexdigest(), "keys": keys}


def vector_rollout(
    env_id: str, num_envs: int, seed: int, steps: int, keys: list[str] | None
) -> dict:
    """Hashes a native vector env's rollout (through autoresets) on 2 threads."""
    import gymnasium as gym

    import soildoze  # noqa: F401 (registers the ids)

    env = gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", num_threads=2
    )
    obs, _ = env.reset(seed=seed)
    h = hashlib.sha256()
    h.update(obs.tobytes())
    rng = np.random.default_rng(seed)
    for i in range(steps):
        actions = rng.uniform(-1, 1, (num_envs, 2)).astype(np.float32)
        obs, rewards, terminated, truncated, info = env.step(actions)
        if keys is None and i == 0:
            keys = sorted(k for k in info if not k.startswith("_"))
        for v in (obs, rewards, terminated, truncated):
            h.update(np.ascontiguousarray(v).tobytes())
        for k in keys or []:
            _feed(h, info.get(k, "<missing>"))
    env.close()
    return {"sha256": h.hexdigest(), "keys": keys or []}


def rig_rollout(scene: str, soil: str, depth: float, speed: float, duration: float) -> dict:
    """Hashes a blade-rig run's series."""
    import soildoze

    rig = soildoze.BladeRig(scene, soil=soil, seed=0)
    run = rig.run(depth=depth, speed=speed, duration=duration)
    h = hashlib.sha256()
    for k in sorted(run):
        h.update(k.encode())
        _feed(h, run[k])
    _feed(h, rig.heights)
    return {"sha256": h.hexdigest()}


def compute(record: dict | None = None) -> dict:
    """Every case's hash (with the recorded info keys, when a record is given)."""
    out: dict[str, dict] = {}
    for name, env_id, seed, steps in ENV_CASES:
        keys = record[name]["keys"] if record else None
        out[name] = env_rollout(env_id, seed, steps, keys, **ENV_KWARGS.get(name, {}))
    for name, env_id, num_envs, seed, steps in VECTOR_CASES:
        keys = record[name]["keys"] if record else None
        out[name] = vector_rollout(env_id, num_envs, seed, steps, keys)
    for scene, soil, depth, speed, duration in RIG_CASES:
        out[f"rig {scene} {soil}"] = rig_rollout(scene, soil, depth, speed, duration)
    return out


if __name__ == "__main__":
    RECORD.write_text(json.dumps(compute(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {RECORD}", file=sys.stderr)
