"""The Gymnasium environment ``SoilDoze-v0``: grade a lane of deformable soil with a blade."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from soildoze import state as _state
from soildoze._actions import one_thread, real_actions
from soildoze._core import Sim

#: Keyword arguments of ``gym.make`` that are not scene overrides.
_ENV_KWARGS = ("scene", "soil", "render_mode", "render_width", "render_height", "render_view")
#: What a frame shows (``render_view``): the chase camera's 3-D view over the side profile
#: (the default), the camera alone, the top view over the profile, the top view, the profile.
RENDER_VIEWS = ("camera+side", "camera", "top+side", "top", "side")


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
    ``Box(-2, 2, (138,), float32)``: a flat vector (so MLP policies take it as it is; a
    CNN would want an image), every entry clipped to [-2, 2]. First the height map, 16
    rows along travel by 8 columns across, row-major; then the proprioception, named by
    ``soildoze.PROPRIO_NAMES`` (``soildoze.proprio_index(name)`` finds one from the end,
    whatever the map's size). On the default scenes (``task.map_ahead = 16``,
    ``task.map_across = 8``, ``task.map_spacing_m = 0.25``, ``task.map_behind_m = 0.5``):

    | index | name                | min | max | unit  | what                                 |
    |-------|---------------------|-----|-----|-------|--------------------------------------|
    | 0-127 | height map          | -2  | 2   | m     | the surface minus the target grade   |
    | 128   | edge_above_ground_m | -2  | 2   | m     | edge over the ground 0.1 m ahead     |
    | 129   | edge_above_target_m | -2  | 2   | m     | edge over the target grade           |
    | 130   | pitch_rad           | -2  | 2   | rad   | blade pitch (+: top tipped forward)  |
    | 131   | lift_rate_m_s       | -2  | 2   | m/s   | the edge's lift rate                 |
    | 132   | pitch_rate_rad_s    | -2  | 2   | rad/s | the blade's pitch rate               |
    | 133   | speed_ratio         | -2  | 2   | 1     | speed / commanded speed              |
    | 134   | resistance_ratio    | -2  | 2   | 1     | resistance along travel / pull       |
    | 135   | force_x_ratio       | -2  | 2   | 1     | soil force along travel / pull       |
    | 136   | force_z_ratio       | -2  | 2   | 1     | soil force upwards / pull            |
    | 137   | track_slip          | -2  | 2   | 1     | the tracks' mean slip (0: no tracks) |

    Height map entry ``obs[8 * i + j]`` is the surface elevation minus the target grade at
    ``0.25 * i - 0.5`` m ahead of the cutting edge (row i = 0-15) and at ``y = -w / 2 + w
    * j / 7`` across it (column j = 0-7; w the blade's width, 2.13 m on the loader, 2 m on
    the point-mass carrier). "pull" is the drawbar pull, ``task.max_drawbar_pull_n`` (30
    kN); resistance is the soil's force against travel, 0 when it pushes the blade on.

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
    ``gym.make("SoilDoze-v0", scene="soildoze_v0", soil=None, render_mode=None,
    render_width=640, render_height=480, render_view="camera+side", **kw)``:
    ``scene`` a name in ``envs/`` or a path to a scene TOML; ``soil`` a preset (``sand``,
    ``loam``, ``clay``, ``gravel``) or material file for every stratum; any other keyword
    overrides a scene value by key or dotted path (``cell_size_m=0.05``,
    ``particles=True``, ``erosion=True``, ``vehicle=False``, ``task.speed_m_s=1.0``);
    ``**{"task.random_soils": "sand,loam,clay"}`` draws each episode's soil from the
    presets by its seed. ``render_width``, ``render_height`` (640 x 480) and
    ``render_view`` (``"camera+side"``, ``"camera"``, ``"top+side"``, ``"top"``,
    ``"side"``) set the frame (``render``). A
    ``soil`` that is neither a preset nor a file raises ``soildoze.MaterialError`` naming
    both forms; ``render_mode="human"`` needs pygame-ce (``pip install
    'soildoze[render]'``; without it ``gymnasium.error.DependencyNotInstalled`` says so).

    ## Info
    ``reward_*``; ``blade_force_n`` (tool on soil, world, N); ``soil_solid_volume_m3``
    (solids in the domain) and ``spilled_solid_volume_m3`` (solids that left it; their sum
    is constant); ``fee_term_*_n``, ``fee_depth_m``, ``fee_beta_rad``,
    ``fee_surcharge_n_m`` of the last step; the ground truth under the blade
    (``soil_material``, ``soil_friction_angle_rad``, ``soil_cohesion_pa``,
    ``soil_unit_weight_n_m3``, ``soil_void_ratio``, ``soil_relative_density``);
    ``volume_error_m3``, ``rms_error_m``, ``speed_m_s``, ``stalled``, ``edge_m``.

    ## Episode State
    ``get_state()`` returns the episode's state as versioned bytes and ``set_state``
    restores it; ``copy.deepcopy(env)`` and ``pickle`` go through them, so a copy steps
    on byte for byte as the original would. The core is deterministic, so the state is
    what determines the episode (the scene, its soil and overrides, the terrain seed, the
    actions since the reset, the env's random stream for later resets) and restoring
    replays the actions in Rust: it costs a reset and the steps taken so far (21 ms after
    250 steps of SoilDoze-v0, 8 ms on SoilDozeBlade-v0; a particle step costs some 10 ms),
    in exchange for a state of 16 bytes per step and no snapshot format to keep in step
    with the core (``soildoze.state``).

    ## Version History
    - v0: the first version: the compact track loader of ``envs/vehicles/ctl.toml`` on
      a 16 m lane, the 138-value observation above, the progress, stall and effort
      rewards, the 600-step ``TimeLimit``. Episode state (``get_state``, ``set_state``,
      ``deepcopy``, ``pickle``) and the side profile in ``rgb_array`` frames (640 x 256,
      the top view 640 x 128 above it) came later without a version change: they change
      no trajectory. So did the chase camera's 3-D view, now the default frame
      (``render_view="camera+side"``, 640 x 480: the camera over the profile); the
      earlier default is ``render_view="top+side", render_height=256``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 15}
    #: The action's values, in order.
    _ACTION_NAMES: tuple[str, ...] = ("lift", "pitch")

    def __init__(
        self,
        scene: str = "soildoze_v0",
        soil: str | None = None,
        render_mode: str | None = None,
        render_width: int = 640,
        render_height: int = 480,
        render_view: str = "camera+side",
        **overrides: float | int | bool | str,
    ) -> None:
        """Builds the env; see the class docstring for the arguments."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: expected one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        if render_view not in RENDER_VIEWS:
            raise ValueError(f"render_view: expected one of {RENDER_VIEWS}, got {render_view!r}")
        if render_mode == "human":
            _import_pygame()  # fail here, with the install command, not at the first frame
        self._init_kwargs: dict[str, Any] = {
            "scene": scene,
            "soil": soil,
            "render_mode": render_mode,
            "render_width": render_width,
            "render_height": render_height,
            "render_view": render_view,
            **overrides,
        }
        self._soil = soil
        self._overrides = dict(overrides)
        self._sim = Sim(scene, soil, 0, **overrides)
        if self._sim.action_len != len(self._ACTION_NAMES):
            raise ValueError(
                f"scene: expected a scene of {type(self).__name__} "
                f"({len(self._ACTION_NAMES)} actions), got {scene!r}, a scene of "
                f"{self._sim.action_len} actions (a site: use SoilDozeLevel-v0)"
            )
        self.render_mode = render_mode
        self._render_size = (render_width, render_height)
        self._render_view = render_view
        n = self._sim.observation_len
        bound = np.float32(self._sim.obs_bound)
        self.observation_space = spaces.Box(-bound, bound, (n,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._action_shape: tuple[int, ...] = (2,)
        fps = round(1.0 / (self._sim.dt * self._sim.frame_skip))
        self.metadata = {**self.metadata, "render_fps": fps}
        self._window: Any = None

    def _observation(self, flat: NDArray[np.float32]) -> Any:
        """The observation of the core's flat vector (here the vector itself)."""
        return flat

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
        with one_thread("reset"):
            obs, info = self._sim.reset(episode_seed)
        return self._observation(obs), info

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Advances one control step (``frame_skip`` physics steps)."""
        a = real_actions(action, self._action_shape)
        with one_thread("step"):
            obs, reward, terminated, info = self._sim.step(a.tolist())
        if self.render_mode == "human":
            self.render()
        return self._observation(obs), float(reward), bool(terminated), False, info

    def render(self) -> NDArray[np.uint8] | None:
        """An RGB frame (``rgb_array``) or a window (``human``, needs pygame-ce).

        The frame is ``(render_height, render_width, 3)`` uint8 of ``render_view``: by
        default (``"camera+side"``) a perspective view from a camera that follows the
        machine (behind, left of and above the blade, at a fixed offset in its heading's
        frame: the shaded terrain coloured by cut and fill against the target, the target
        grade as a translucent blue sheet over the ground below it, the tracks, body and
        blade as solids, particles) over the side profile along the blade's path (the
        ground, the dashed target grade, the blade and its pile; heights exaggerated), two
        thirds and one third of the height; ``"top+side"`` the top view (the terrain from
        above, the machine's outlines, the blade) over the profile, half each;
        ``"camera"``, ``"top"`` or ``"side"`` alone fill the frame.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to gym.make")
            return None
        frame = self._sim.render(*self._render_size, self._render_view)
        if self.render_mode == "rgb_array":
            return frame
        pygame = _import_pygame()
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
            _import_pygame().display.quit()
            self._window = None

    def get_state(self) -> bytes:
        """The episode's state, as versioned bytes for :meth:`set_state`.

        Holds the scene's identity (name, soil, overrides, a digest of the resolved
        scene), the terrain seed of the last reset, the actions since then and the env's
        random stream for later resets; 8 bytes per action value a step (16 on a lane, 32
        on a site) plus a small header (``soildoze.state``).

        Returns:
            The state. The ``TimeLimit`` wrapper of ``gym.make`` counts its own steps:
            copy the wrapped env (``copy.deepcopy``, ``pickle``) to keep its count too.
        """
        header = _state.scene_header(self._sim, self._soil, self._overrides)
        header["episode_seed"] = self._sim.episode_seed
        header["rng"] = _state.rng_state(self._np_random)
        header["rng_seed"] = self._np_random_seed
        return _state.encode(header, self._sim.actions)

    def set_state(self, state: bytes) -> None:
        """Restores a state from :meth:`get_state` of an env of the same scene.

        Resets with the state's terrain seed and replays its actions in Rust: the result
        is the saved episode bit for bit, and the restore costs a reset and the steps it
        had taken (about 0.08 ms each on SoilDoze-v0). Restoring into an env that ``gym.make`` has
        wrapped but not reset needs a ``reset()`` first, as any step does.

        Args:
            state: bytes from :meth:`get_state`.

        Raises:
            soildoze.InvalidArgument: (a ``ValueError``) the bytes are no state, of
                another layout or soildoze version, or of another scene, soil or
                overrides; the message names what differs. The env is unchanged then.
        """
        header, actions = _state.decode(
            state, _state.scene_header(self._sim, self._soil, self._overrides)
        )
        self._sim.replay(int(header["episode_seed"]), actions)
        self._np_random = _state.rng_from(header["rng"])
        self._np_random_seed = header["rng_seed"]

    def __getstate__(self) -> dict[str, Any]:
        """Pickles the env's attributes, the native episode as :meth:`get_state`'s bytes."""
        attrs = {k: v for k, v in self.__dict__.items() if k not in ("_sim", "_window")}
        attrs["_sim_state"] = self.get_state()
        return attrs

    def __setstate__(self, attrs: dict[str, Any]) -> None:
        """Rebuilds the env from its arguments, then restores the episode."""
        attrs = dict(attrs)
        saved = attrs.pop("_sim_state")
        kwargs = dict(attrs["_init_kwargs"])
        self.__dict__.update(attrs)
        self._sim = Sim(kwargs.pop("scene"), kwargs.pop("soil"), 0, **self._overrides)
        self._window = None
        self.set_state(saved)


def _import_pygame() -> Any:
    """The pygame module (pygame-ce), or ``DependencyNotInstalled`` saying how to get it."""
    try:
        import pygame  # noqa: PLC0415 (optional dependency, only for human rendering)
    except ImportError as e:
        raise gym.error.DependencyNotInstalled(
            'render_mode="human" needs pygame-ce, which is not installed: run '
            "pip install 'soildoze[render]' (or pip install pygame-ce)"
        ) from e
    return pygame
