"""Type stubs of the native module ``soildoze._core`` (built from rust/soildoze-py)."""

from collections.abc import Sequence
from os import PathLike
from typing import Any, Self, final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SoilDozeError",
    "SceneError",
    "MaterialError",
    "InvalidArgument",
    "InvalidAction",
    "fee_batch",
    "asset",
    "asset_paths",
    "SoilMaterial",
    "BladeRig",
    "Sim",
    "SimBatch",
    "scenes",
    "sim_slice_soil",
    "sim_soil_at",
    "__version__",
    "PROPRIO_NAMES",
    "SITE_PROPRIO_NAMES",
]

__version__: str
#: The proprioception's names, in their order at the end of every observation.
PROPRIO_NAMES: tuple[str, ...]
#: A site task's (``SoilDozeLevel-v0``) proprioception's names, in order.
SITE_PROPRIO_NAMES: tuple[str, ...]

class SoilDozeError(Exception):
    """Base class of every SoilDoze error."""

class SceneError(SoilDozeError):
    """A scene or soil file is wrong."""

class MaterialError(SceneError):
    """A soil material failed to parse or validate."""

class InvalidArgument(SoilDozeError, ValueError):
    """An argument is outside its domain (also a ValueError)."""

class InvalidAction(InvalidArgument):
    """An action is NaN, infinite or wrongly shaped."""

def fee_batch(
    depth: NDArray[np.float64],
    blade_angle: NDArray[np.float64],
    surface_angle: NDArray[np.float64],
    friction_angle: NDArray[np.float64],
    cohesion: NDArray[np.float64],
    unit_weight: NDArray[np.float64],
    tool_friction_angle: NDArray[np.float64],
    adhesion: NDArray[np.float64],
    surcharge: NDArray[np.float64],
    singular_force_per_depth: float,
    singular_depth_offset: float,
) -> dict[str, NDArray[Any]]: ...
def asset(path: str) -> str: ...
def asset_paths() -> list[str]: ...

@final
class SoilMaterial:
    """A soil material: a preset or a TOML file, validated."""

    @staticmethod
    def preset(name: str) -> SoilMaterial: ...
    @staticmethod
    def presets() -> list[str]: ...
    @staticmethod
    def from_file(path: str | PathLike[str]) -> SoilMaterial: ...
    @staticmethod
    def from_toml(text: str, source: str = "<string>") -> SoilMaterial: ...
    @property
    def name(self) -> str: ...
    @property
    def source(self) -> str: ...
    @property
    def void_ratio_range(self) -> tuple[float, float]: ...
    @property
    def relative_density(self) -> float: ...
    @property
    def angle_of_repose(self) -> float: ...
    def properties(
        self, relative_density: float | None = None, *, void_ratio: float | None = None
    ) -> dict[str, float]: ...

def scenes() -> list[str]: ...

@final
class BladeRig:
    """The seed's simplified blade environment: a kinematic blade cutting a scene's soil."""

    def __new__(
        cls,
        scene: str | PathLike[str] | None = None,
        soil: str | None = None,
        seed: int = 0,
        **overrides: float | int | bool | str,
    ) -> Self: ...
    def run(
        self,
        *,
        depth: float,
        speed: float,
        duration: float,
        blade_angle: float | None = None,
        reset: bool = True,
    ) -> dict[str, Any]: ...
    def run_profile(
        self,
        *,
        depth: NDArray[np.float64],
        speed: NDArray[np.float64],
        blade_angle: NDArray[np.float64],
        reset: bool = True,
    ) -> dict[str, Any]:
        """Per-step commands; the edge follows the ground ``depth[i]`` below it.

        Returns the keys of ``run``: ``t, x, z, fx, fz, depth, surcharge, alpha, rho, beta,
        singular, pile_solid_m3, carved_solid_m3, particles, angle, vx, vz, term_gamma,
        term_c, term_q, term_ca, friction_angle, cohesion, unit_weight, void_ratio,
        relative_density, delta, adhesion`` (per step), ``ahead_offsets`` (m),
        ``ahead_height`` and ``ahead_pile`` (steps x offsets, m) and the ledger figures.
        """
    @property
    def blade_width(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def cell_size(self) -> float: ...
    @property
    def origin(self) -> tuple[float, float]: ...
    @property
    def scene_name(self) -> str: ...
    @property
    def scene_config(self) -> dict[str, Any]:
        """The resolved scene (defaults filled in, overrides applied), as nested dicts."""
    @property
    def heights(self) -> NDArray[np.float64]: ...
    @property
    def bedrock(self) -> NDArray[np.float64]: ...
    def ledger(self) -> dict[str, float]: ...
    def property_maps(self) -> dict[str, NDArray[Any]]: ...
    def fee_inputs(self, depth: float, speed: float | None = None) -> dict[str, float]: ...

@final
class Sim:
    """One grading episode over a scene (``soildoze_core::task``)."""

    def __new__(
        cls,
        scene: str = "soildoze_v0",
        soil: str | None = None,
        seed: int = 0,
        **overrides: float | int | bool | str,
    ) -> Self: ...
    def reset(self, seed: int) -> tuple[NDArray[np.float32], dict[str, Any]]: ...
    def step(
        self, action: Sequence[float] | NDArray[Any]
    ) -> tuple[NDArray[np.float32], float, bool, dict[str, Any]]: ...
    def replay(self, seed: int, actions: NDArray[np.float64]) -> None:
        """Resets with terrain ``seed`` and steps ``actions`` (n, 2): that state, bit for bit."""
    def render(
        self, width: int = 640, height: int = 480, view: str = "camera+side"
    ) -> NDArray[np.uint8]:
        """A frame (height, width, 3) of ``view``.

        ``"camera"`` (a chase camera's perspective view), ``"top"``, ``"side"``, or one over
        the side profile: ``"camera+side"`` (two thirds and one third) or ``"top+side"``.
        """
    @property
    def episode_seed(self) -> int: ...
    @property
    def actions(self) -> NDArray[np.float64]:
        """The actions since the reset, clipped to [-1, 1], (n, 2)."""
    @property
    def observation_len(self) -> int: ...
    @property
    def action_len(self) -> int: ...
    @property
    def site_map_shape(self) -> tuple[int, int] | None: ...
    @property
    def map_shape(self) -> tuple[int, int]: ...
    @property
    def proprio_len(self) -> int: ...
    @property
    def obs_bound(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def frame_skip(self) -> int: ...
    @property
    def lane_steps(self) -> int: ...
    @property
    def scene_name(self) -> str: ...
    @property
    def scene_config(self) -> dict[str, Any]:
        """The resolved scene (defaults filled in, overrides applied), as nested dicts."""
    @property
    def heights(self) -> NDArray[np.float64]: ...

def sim_slice_soil(sim: Sim) -> dict[str, Any]:
    """Per blade slice: the soil the FEE cut in the last physics step, its inputs and terms."""

def sim_soil_at(sim: Sim, z: NDArray[np.float64]) -> dict[str, Any]:
    """Per grid cell: the soil of the layer at elevation ``z[iy, ix]`` (grid-shaped arrays)."""

@final
class SimBatch:
    """N grading episodes stepped in parallel by Rust worker threads."""

    def __new__(
        cls,
        scene: str = "soildoze_v0",
        num_envs: int = 1,
        num_threads: int = 1,
        soil: str | None = None,
        seed: int = 0,
        **overrides: float | int | bool | str,
    ) -> Self: ...
    def reset(self, seeds: Sequence[int]) -> NDArray[np.float32]: ...
    def reset_one(self, index: int, seed: int) -> None: ...
    def episode(self, index: int) -> tuple[int, NDArray[np.float64]]:
        """Sub-env ``index``'s terrain seed and its actions since that reset, (n, 2)."""
    def replay_one(self, index: int, seed: int, actions: NDArray[np.float64]) -> None:
        """Puts sub-env ``index`` in the state of a reset with ``seed`` stepped with ``actions``."""
    def reset_some(self, indices: Sequence[int], seeds: Sequence[int]) -> None: ...
    def step(
        self, actions: NDArray[np.float64], resets: Sequence[int | None] | None = None
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], dict[str, Any]]:
        """Steps every sub-env in parallel; returns observations, rewards, terminated, info.

        Sub-env ``i`` is reset with seed ``resets[i]`` instead when that is not None (its
        action ignored). The info holds every key of the single env's, a row per sub-env.
        Ctrl-C interrupts a long one (``KeyboardInterrupt``); the sub-envs are then at
        different steps and ``step`` raises ``SoilDozeError`` until ``reset``.
        """
    def infos(self) -> dict[str, Any]:
        """Every sub-env's info now, as ``step`` returns it."""
    def observations(self) -> NDArray[np.float32]: ...
    @property
    def needs_reset(self) -> bool:
        """True after a call was interrupted (or failed) part way, until ``reset``."""
    @property
    def action_len(self) -> int: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def num_threads(self) -> int: ...
