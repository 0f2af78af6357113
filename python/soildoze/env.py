"""The Gymnasium environment ``SoilDoze-v0``: grade a lane of deformable soil with a blade."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from soildoze._actions import real_actions
from soildoze._core import Sim

#: Keyword arguments of ``gym.make`` that are not scene overrides.
_ENV_KWARGS = ("scene", "soil", "render_mode", "render_width", "render_height")


class SoilDozeEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Grade a lane of procedurally generated, deformable ground to a level target.

    The 4-tonne compact track loader of ``envs/vehicles/ctl.toml`` drives its 2.13 m
    dozer blade along a lane of mounds, ruts and noise (all drawn from the seed): its
    tracks run at the commanded belt speed with Janosi-Hanamoto slip and Bekker sinkage
    and stall in a cut their traction cannot push, and the blade hangs on the loader
    arms, following the chassis over the ground. The agent raises, lowers and pitches the
    blade so that the lane ends at the target grade. The lift command is grade hold, as on
    a dozer's machine-control system: it moves a target elevation for the edge, which the
    arms servo the edge onto at up to their full rate whatever the chassis does. The soil
    is a layered heightfield cut by the Fundamental Equation of Earthmoving, the carved
    soil a surcharge pile (or particles, in ``SoilDozeParticles-v0``).

    In ``SoilDozeBlade-v0`` (or with ``vehicle=False``) a 2 m blade is carried instead by
    a point mass at the commanded speed, slowed and stalled only when the soil's
    resistance passes its drawbar pull, and the lift command moves the edge directly:
    the same task, faster to step (README, "Speed").

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: the blade's lift rate (positive raises; 1 is
    ``task.max_lift_rate_m_s``, 0.5 m/s at the edge (on the CTL: of its grade-hold
    target), up to ``task.max_edge_height_m``, 1 m, above the ground) and pitch rate
    (positive tips the top forward; 1 is 0.8 rad/s). Values outside [-1, 1] are
    clipped; NaN, infinite or wrongly shaped actions raise ``ValueError``
    (``soildoze.InvalidAction``) and leave the state unchanged.

    ## Observation Space
    A flat ``float32`` vector (so MLP policies take it as it is; a CNN would want an
    image) of length ``16 * 8 + 10``, every entry clipped to [-2, 2]:

    - ``obs[:128]``: the height map, row-major (16 along travel, 8 across), of the
      surface elevation relative to the target grade, m: from 0.5 m behind the cutting
      edge to 3.25 m ahead every 0.25 m, and evenly across the blade's 2.13 m.
    - ``obs[128:]``: the edge's height above the ground just ahead (m), above the target
      (m), the pitch (rad), the lift rate (m/s), the pitch rate (rad/s), the speed over
      the commanded speed, the soil's resistance over the drawbar pull, the soil's
      force along travel and up over the drawbar pull, and the tracks' mean slip (0 on
      the point-mass carrier).

    ## Rewards
    ``reward_progress`` (the reduction of the volume error ``sum |h - target| dA`` over
    the lane in this step, as a share of the episode's initial error, so a perfectly
    graded lane totals about 1), ``reward_stall`` (-0.01 per stalled step) and
    ``reward_effort`` (-0.001 times the squared action). Each term is in ``info``; they
    sum to the reward.

    ## Starting State
    The blade 0.1 m above the ground at the lane's start, level, the machine at speed (the
    CTL at rest behind it); the terrain and the soil strata from the scene, randomised by
    the seed.

    ## Episode End
    Terminated when the blade reaches the lane's end or after 30 steps (2 s) stalled in
    a row; truncated by the ``TimeLimit`` that registration sets (twice the steps the
    lane takes at speed).

    ## Arguments
    ``gym.make("SoilDoze-v0", scene="soildoze_v0", soil=None, render_mode=None, **kw)``:
    ``scene`` a name in ``envs/`` or a path to a scene TOML; ``soil`` a preset (``sand``,
    ``loam``, ``clay``, ``gravel``) or material file for every stratum; any other keyword
    overrides a scene value by key or dotted path (``cell_size_m=0.05``,
    ``particles=True``, ``erosion=True``, ``vehicle=False``, ``task.speed_m_s=1.0``);
    ``**{"task.random_soils": "sand,loam,clay"}`` draws each episode's soil from the
    presets by its seed.

    ## Info
    ``reward_*``; ``blade_force_n`` (tool on soil, world, N); ``soil_solid_volume_m3``
    (solids in the domain) and ``spilled_solid_volume_m3`` (solids that left it; their sum
    is constant); ``fee_term_*_n``, ``fee_depth_m``, ``fee_beta_rad``,
    ``fee_surcharge_n_m`` of the last step; the ground truth under the blade
    (``soil_material``, ``soil_friction_angle_rad``, ``soil_cohesion_pa``,
    ``soil_unit_weight_n_m3``, ``soil_void_ratio``, ``soil_relative_density``);
    ``volume_error_m3``, ``rms_error_m``, ``speed_m_s``, ``stalled``, ``edge_m``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 15}

    def __init__(
        self,
        scene: str = "soildoze_v0",
        soil: str | None = None,
        render_mode: str | None = None,
        render_width: int = 640,
        render_height: int = 128,
        **overrides: float | int | bool | str,
    ) -> None:
        """Builds the env; see the class docstring for the arguments."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: expected one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self._sim = Sim(scene, soil, 0, **overrides)
        self.render_mode = render_mode
        self._render_size = (render_width, render_height)
        n = self._sim.observation_len
        bound = np.float32(self._sim.obs_bound)
        self.observation_space = spaces.Box(-bound, bound, (n,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        fps = round(1.0 / (self._sim.dt * self._sim.frame_skip))
        self.metadata = {**self.metadata, "render_fps": fps}
        self._window: Any = None

    @property
    def lane_steps(self) -> int:
        """Env steps a blade at the commanded speed needs to cross the lane."""
        return int(self._sim.lane_steps)

    @property
    def sim(self) -> Sim:
        """The native episode (heights, scene name, time step)."""
        return self._sim

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Starts an episode; its terrain comes from ``seed`` (or the env's RNG)."""
        super().reset(seed=seed, options=options)
        episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs, info = self._sim.reset(episode_seed)
        return obs, info

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Advances one control step (``frame_skip`` physics steps)."""
        a = real_actions(action, (2,))
        obs, reward, terminated, info = self._sim.step(a.tolist())
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), False, info

    def render(self) -> NDArray[np.uint8] | None:
        """An RGB frame (``rgb_array``) or a window (``human``, needs pygame-ce)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to gym.make")
            return None
        frame = self._sim.render(*self._render_size)
        if self.render_mode == "rgb_array":
            return frame
        import pygame  # noqa: PLC0415 (optional dependency, only for human rendering)

        if self._window is None:
            pygame.init()
            self._window = pygame.display.set_mode(self._render_size)
        surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._window.blit(surface, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        return None

    def close(self) -> None:
        """Closes the window, if any."""
        if self._window is not None:
            import pygame  # noqa: PLC0415

            pygame.display.quit()
            self._window = None
