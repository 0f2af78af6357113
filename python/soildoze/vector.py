"""The native vector env of SoilDoze: N episodes stepped in parallel in Rust."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from numpy.typing import NDArray

from soildoze import state as _state
from soildoze._actions import one_thread, real_actions
from soildoze._core import InvalidArgument, SimBatch
from soildoze.env import SoilDozeEnv
from soildoze.level import SoilDozeLevelEnv, split_observation

_VectorStep = tuple[
    NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
]


class SoilDozeVectorEnv(VectorEnv):
    """``num_envs`` SoilDoze episodes stepped together by a pool of Rust threads.

    Made by ``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``.
    Sub-env ``i`` behaves exactly as ``gymnasium.make(id)`` reset with ``seed + i``: the
    same per-env random stream draws each episode's terrain, and the same core code steps
    it. Autoreset is ``NEXT_STEP`` (Gymnasium's default): the step after an episode ends
    resets that sub-env, ignoring its action, and returns its first observation with
    reward 0. Truncation after ``max_episode_steps`` (the registration's: 600, or 3,000 on
    ``SoilDozeLevel-v0``) is counted here, as the single env's ``TimeLimit`` does. A
    site's observations are a ``Dict`` of batched arrays, as the single env's.

    ``get_state(i)`` and ``set_state(i, state)`` save and restore sub-env ``i``'s episode
    as the single env's ``get_state`` does (bytes of ``soildoze.state``: the terrain seed
    and the actions since the reset, replayed in Rust on restore, plus the sub-env's
    random stream and step count); ``copy.deepcopy`` and ``pickle`` of the vector env go
    through them. The episodes are recorded in the core, so this holds however the batch
    was stepped (``soildoze.sb3.NativeVecEnv`` included).

    Args:
        scene: scene name or path (as for the single env).
        num_envs: number of sub-envs.
        num_threads: Rust worker threads (default: one per CPU, at most ``num_envs``).
        max_episode_steps: steps after which an episode is truncated (default: the
            registered id's of the scene, 600 for a lane and 3,000 for a site).
        soil: a preset or material file for every stratum.
        render_mode: only ``None`` (render a single env instead).
        **overrides: scene values, as for the single env.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        scene: str = "soildoze_v0",
        num_envs: int = 1,
        num_threads: int | None = None,
        max_episode_steps: int | None = None,
        soil: str | None = None,
        render_mode: str | None = None,
        **overrides: float | int | bool | str,
    ) -> None:
        """Builds the batch; see the class docstring."""
        if render_mode is not None:
            raise ValueError(f"render_mode: expected None for the vector env, got {render_mode!r}")
        threads = num_threads if num_threads is not None else min(num_envs, os.cpu_count() or 1)
        self._init_kwargs: dict[str, Any] = {
            "scene": scene,
            "num_envs": num_envs,
            "num_threads": num_threads,
            "max_episode_steps": max_episode_steps,
            "soil": soil,
            **overrides,
        }
        self._batch = SimBatch(scene, num_envs, threads, soil, 0, **overrides)
        self.num_envs = num_envs
        # A single env of the scene for its spaces: the site's env for a site's scene.
        site = self._batch.action_len == len(SoilDozeLevelEnv._ACTION_NAMES)
        single = (SoilDozeLevelEnv if site else SoilDozeEnv)(scene, soil=soil, **overrides)
        self.single_observation_space = single.observation_space
        self.single_action_space = single.action_space
        # A site's Dict observation: the parts of the core's flat rows.
        self._parts = single.parts if isinstance(single, SoilDozeLevelEnv) else None
        # The scene's identity as a single env of it states it: the states are alike.
        self._scene_header = _state.scene_header(single.sim, soil, overrides)
        single.close()
        batch_space = gym.vector.utils.batch_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._action_shape = (num_envs, *self.single_action_space.shape)  # type: ignore[misc]
        self.render_mode = None
        self._max_steps = (
            max_episode_steps if max_episode_steps is not None else _registered_steps(scene)
        )
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]

    @property
    def num_threads(self) -> int:
        """Rust worker threads."""
        return int(self._batch.num_threads)

    @property
    def batch(self) -> SimBatch:
        """The native batch (for adapters such as ``soildoze.sb3.NativeVecEnv``)."""
        return self._batch

    @property
    def max_episode_steps(self) -> int:
        """Steps after which an episode is truncated."""
        return self._max_steps

    def episode_seed(self, i: int) -> int:
        """Draws sub-env ``i``'s next terrain seed from its random stream."""
        return int(self._rngs[i].integers(0, 2**63 - 1))

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Resets every sub-env; ``seed`` is an int (sub-env i gets ``seed + i``) or a list."""
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else seed
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        seeds = [self.episode_seed(i) for i in range(self.num_envs)]
        with one_thread("reset"):
            obs = self._batch.reset(seeds)
        self._elapsed[:] = 0
        self._needs_reset[:] = False
        return self.observation(obs), self._batch.infos()

    def step(self, actions: NDArray[np.float32]) -> _VectorStep:
        """Steps every sub-env (or resets those whose episode ended in the last step)."""
        a = real_actions(actions, self._action_shape, "actions")
        # NEXT_STEP autoreset: sub-envs that ended last step start again now, in the same
        # parallel call as the others' steps; their actions are ignored and their info is
        # the reset's. Most steps reset none: the list is built only when one does.
        ended = self._needs_reset
        any_ended = bool(ended.any())
        resets = (
            [self.episode_seed(i) if e else None for i, e in enumerate(ended.tolist())]
            if any_ended
            else None
        )
        try:
            obs, rewards, terminated, info = self._batch.step(a, resets)
        except RuntimeError:
            with one_thread("step"):  # says so when another thread holds the batch
                raise
        elapsed = self._elapsed
        elapsed += 1
        if any_ended:
            elapsed[ended] = 0
        truncated = elapsed >= self._max_steps
        if any_ended:
            truncated[ended] = False
        self._needs_reset = terminated | truncated
        return self.observation(obs), rewards, terminated, truncated, info

    def observation(self, flat: NDArray[np.float32]) -> Any:
        """The batch's observations of the core's (N, L) rows: the rows, or a site's Dict."""
        return flat if self._parts is None else split_observation(flat, self._parts)

    def get_state(self, index: int) -> bytes:
        """Sub-env ``index``'s episode state, as versioned bytes for :meth:`set_state`.

        The layout of the single env's ``get_state`` (``soildoze.state``), with the
        sub-env's step count and whether it ended (so it resets at the next step).
        """
        i = self._index(index)
        seed, actions = self._batch.episode(i)
        header = {
            **self._scene_header,
            "episode_seed": seed,
            "rng": _state.rng_state(self._rngs[i]),
            "rng_seed": None,
            "elapsed": int(self._elapsed[i]),
            "ended": bool(self._needs_reset[i]),
        }
        return _state.encode(header, actions)

    def set_state(self, index: int, state: bytes) -> None:
        """Restores sub-env ``index`` from :meth:`get_state` of a vector env of the scene.

        Replays the state's actions from its terrain seed in Rust (the cost of the steps
        it had taken); the other sub-envs are untouched.

        Raises:
            soildoze.InvalidArgument: (a ``ValueError``) ``index`` is out of range, or the
                bytes are no state or of another version, scene, soil or overrides.
        """
        i = self._index(index)
        header, actions = _state.decode(state, self._scene_header)
        self._batch.replay_one(i, int(header["episode_seed"]), actions)
        self._rngs[i] = _state.rng_from(header["rng"]) or seeding.np_random(None)[0]
        self._elapsed[i] = int(header.get("elapsed", len(actions)))
        self._needs_reset[i] = bool(header.get("ended", False))

    def _index(self, index: int) -> int:
        if not 0 <= index < self.num_envs:
            raise InvalidArgument(f"index: expected an index below {self.num_envs}, got {index}")
        return int(index)

    def __getstate__(self) -> dict[str, Any]:
        """Pickles the env's attributes, each sub-env as :meth:`get_state`'s bytes."""
        attrs = {k: v for k, v in self.__dict__.items() if k != "_batch"}
        attrs["_sub_env_states"] = [self.get_state(i) for i in range(self.num_envs)]
        return attrs

    def __setstate__(self, attrs: dict[str, Any]) -> None:
        """Rebuilds the batch from its arguments, then restores every sub-env."""
        attrs = dict(attrs)
        states = attrs.pop("_sub_env_states")
        self.__dict__.update(attrs)
        kw = dict(self._init_kwargs)
        n, threads = kw.pop("num_envs"), kw.pop("num_threads")
        threads = threads if threads is not None else min(n, os.cpu_count() or 1)
        kw.pop("max_episode_steps")
        self._batch = SimBatch(kw.pop("scene"), n, threads, kw.pop("soil"), 0, **kw)
        for i, saved in enumerate(states):
            self.set_state(i, saved)


def _registered_steps(scene: str) -> int:
    """The TimeLimit of the id registered with ``scene`` (600 for a scene of none)."""
    for spec in gym.registry.values():
        entry = spec.entry_point if isinstance(spec.entry_point, str) else ""
        if spec.kwargs.get("scene") == scene and entry.startswith("soildoze."):
            return int(spec.max_episode_steps or 600)
    return 600
