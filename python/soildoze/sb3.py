"""stable-baselines3's ``VecEnv`` over the native vector env (needs the ``train`` extra)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as e:
    raise gym.error.DependencyNotInstalled(
        "soildoze.sb3 needs stable-baselines3, which is not installed: run "
        "pip install 'soildoze[train]'"
    ) from e

from soildoze.vector import SoilDozeVectorEnv


class NativeVecEnv(VecEnv):
    """SB3's ``VecEnv`` API (same-step autoreset) over a :class:`SoilDozeVectorEnv`.

    SB3 expects an ended sub-env to be reset within the step that ended it, its last
    observation in ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]``
    set on truncation; this adapter does that on the native batch, drawing each new
    terrain from the sub-env's own random stream as the Gymnasium vector env does.

    Args:
        venv: the native vector env (``gymnasium.make_vec(..., "vector_entry_point")``).
        seed: seed of the first reset (sub-env ``i`` gets ``seed + i``).
    """

    def __init__(self, venv: Any, seed: int | None = None) -> None:
        """Wraps ``venv`` (a SoilDozeVectorEnv, or a wrapper of one)."""
        native = venv.unwrapped if hasattr(venv, "unwrapped") else venv
        if not isinstance(native, SoilDozeVectorEnv):
            raise TypeError(f"venv: expected a SoilDozeVectorEnv, got {type(native).__name__}")
        self.venv = native
        super().__init__(
            native.num_envs, native.single_observation_space, native.single_action_space
        )
        self._seed = seed
        self._width = int(np.prod(native.single_action_space.shape))
        self._actions: NDArray[np.float64] = np.zeros((native.num_envs, self._width))
        self._elapsed = np.zeros(native.num_envs, dtype=np.int64)

    def reset(self) -> NDArray[np.float32]:
        """Resets every sub-env (with the seed given once, then from their streams)."""
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None
        self._elapsed[:] = 0
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        """Stores the actions, clipped to the action space as SB3's policies expect."""
        self._actions = np.clip(
            np.asarray(actions, dtype=np.float64).reshape(self.num_envs, self._width), -1, 1
        )

    def step_wait(
        self,
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        """Steps the batch; ended sub-envs restart within the step."""
        batch = self.venv.batch
        obs, rewards, terminated, info = batch.step(self._actions)
        self._elapsed += 1
        truncated = self._elapsed >= self.venv.max_episode_steps
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [
            {k: v[i] for k, v in info.items()} for i in range(self.num_envs)
        ]
        ended = np.flatnonzero(dones)
        for i in ended:
            infos[i]["terminal_observation"] = _row(self.venv.observation(obs), int(i))
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            self._elapsed[i] = 0
        if len(ended):
            seeds = [self.venv.episode_seed(int(i)) for i in ended]
            batch.reset_some(ended.tolist(), seeds)
            obs = batch.observations()
        return self.venv.observation(obs), rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Nothing to release (the batch frees with the env)."""

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """Attributes of the (identical) sub-envs, e.g. ``render_mode``."""
        return [getattr(self.venv, attr_name, None) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Sets an attribute on the vector env (shared by every sub-env)."""
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
    ) -> list[Any]:
        """Calls a method of the vector env once per requested index."""
        return [getattr(self.venv, method_name)(*args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        """Sub-envs are never Gymnasium-wrapped here."""
        return [False for _ in self._indices(indices)]

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seeds the next reset (sub-env ``i`` gets ``seed + i``)."""
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)


def _row(obs: Any, i: int) -> Any:
    """Sub-env ``i``'s observation (a copy), of a flat batch or a site's Dict of them."""
    if isinstance(obs, dict):
        return {k: v[i].copy() for k, v in obs.items()}
    return obs[i].copy()
