"""``SoilDozeLevel-v0``: spread dumped piles over a site to a target grade, driving and steering.

The env (:class:`SoilDozeLevelEnv`) and the scripted pass planner that is its baseline
(:class:`LevelPlanner`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from soildoze._core import SITE_PROPRIO_NAMES
from soildoze.env import SoilDozeEnv

#: The observation's parts, in the order the core writes them.
OBS_KEYS = ("ego", "site", "proprio")


def observation_parts(
    ego_shape: tuple[int, int], site_shape: tuple[int, int], proprio_len: int
) -> list[tuple[str, tuple[int, ...]]]:
    """The Dict observation's keys and shapes, in the core's order.

    The maps are flat, row-major (``obs["ego"].reshape(ego_shape)`` is the image): SB3
    takes a ``Dict`` of flat float vectors in ``MultiInputPolicy`` as it is, while a 2-D
    float box is neither an image nor a vector to it; at 16 x 16 the map is also smaller
    than its ``NatureCNN`` takes.
    """
    return [
        ("ego", (ego_shape[0] * ego_shape[1],)),
        ("site", (site_shape[0] * site_shape[1],)),
        ("proprio", (proprio_len,)),
    ]


def split_observation(
    flat: NDArray[np.float32], parts: list[tuple[str, tuple[int, ...]]]
) -> dict[str, NDArray[np.float32]]:
    """The Dict observation of the core's flat vector(s) (``(..., L)``): views, no copies."""
    out: dict[str, NDArray[np.float32]] = {}
    start = 0
    lead = flat.shape[:-1]
    for key, shape in parts:
        n = math.prod(shape)
        out[key] = flat[..., start : start + n].reshape(*lead, *shape)
        start += n
    if start != flat.shape[-1]:
        raise ValueError(f"obs: expected {start} values, got {flat.shape[-1]}")
    return out


class SoilDozeLevelEnv(SoilDozeEnv):
    """Spread the piles dumped on a 12 x 8 m site to a target grade, in passes.

    The compact track loader of SoilDoze-v0 (``envs/vehicles/ctl.toml``: tracks with slip
    and sinkage, the blade on its arms, grade hold) starts at rest at the site's west edge,
    heading +x. Two to four conical piles of loose loam (0.5-2.5 m^3 each, at its angle of
    repose) lie on gently noisy ground, placed by the seed. The target grade is a plane
    through the site's mean surface after dumping, so cut and fill balance, with a slope
    along x of up to 1 %. The agent drives the belts (forward, reverse, skid steer) and
    lifts and pitches the blade: where to push, how deep to cut, when to back up and where
    to turn. A blade advancing with its edge above the ground spreads the soil it carries
    to the edge's height (``pile.spread_under_edge``). Soil pushed off the grid is spilled
    (``spilled_solid_volume_m3``; the ledger's sum stays constant).

    ## Action Space
    ``Box(-1, 1, (4,), float32)``: the left and right belt speed commands (1 is
    ``task.speed_m_s`` = 1 m/s forward, -1 as fast in reverse; unequal values skid-steer,
    the right faster turning left), then lift and pitch rates as in SoilDoze-v0 (grade
    hold: 1 raises the edge's target at 0.5 m/s; pitch 1 is 0.8 rad/s). Clipped; NaN,
    infinite or wrongly shaped actions raise ``soildoze.InvalidAction``, state unchanged.

    ## Observation Space
    ``Dict`` of float32 boxes, every value clipped to [-2, 2] (for SB3's
    ``MultiInputPolicy``):

    | key     | shape    | what                                                        |
    |---------|----------|-------------------------------------------------------------|
    | ego     | (256,)   | surface minus target, m, around the edge in its frame, a    |
    |         |          | 16 x 16 map row-major (``ego.reshape(env.map_shapes["ego"])``): |
    |         |          | row i at ``0.25 i - 1`` m ahead, column j at                |
    |         |          | ``0.25 (j - 7.5)`` m to the left                             |
    | site    | (96,)    | mean surface minus target, m, over 1 m blocks of the site,  |
    |         |          | 12 x 8 row-major: ``site[8 i + j]`` over x in               |
    |         |          | ``[i, i + 1]``, y in ``[j - 4, j - 3]``                      |
    | proprio | (16,)    | ``soildoze.SITE_PROPRIO_NAMES``: SoilDoze-v0's ten (speed   |
    |         |          | over 1 m/s, forces along the heading), the heading's cosine |
    |         |          | and sine, the edge's place on the site (-1 to 1 along x and |
    |         |          | y), the belt commands                                       |

    ## Rewards
    ``reward_progress`` (the reduction of the site's volume error ``sum |h - target| dA``
    as a share of the episode's initial error: leveling the site totals about 1),
    ``reward_stall`` (-0.002 per stalled step: travel commanded, none made),
    ``reward_effort`` (-0.0002 times the squared action), ``reward_time`` (-0.0002 per
    step) and ``reward_fail`` (-1 on tipping over or leaving the site). Each is in
    ``info``; they sum to the reward.

    ## Episode End
    Terminated when the site is level (RMS error within ``task.site.tolerance_rms_m``,
    3 cm; ``info["leveled"]``), when the edge leaves the site by more than 4 m
    (``info["out_of_bounds"]``) or the machine tips over (the rigid machine,
    ``vehicle.dynamics="rigid"``: ``info["tipped"]``); truncated after 1,800 steps (3
    minutes at 10 Hz) by the registered ``TimeLimit``. A stall is not an end: the machine
    can back out of it.

    ## Info
    SoilDoze-v0's keys (of the site: ``volume_error_m3``, ``rms_error_m``), and
    ``reward_time``, ``reward_fail``, ``leveled``, ``out_of_bounds`` and
    ``target_grade`` (the target's height at the site's centre, m, its slope along x,
    and that centre's x).

    ## Arguments
    As SoilDoze-v0's (``gym.make("SoilDozeLevel-v0", soil="sand",
    **{"task.site.tolerance_rms_m": 0.05})``); the site's values are ``task.site.*``.

    ## Version History
    - v0: the first version.
    """

    _ACTION_NAMES = ("left_belt", "right_belt", "lift", "pitch")

    def __init__(self, scene: str = "soildoze_level_v0", **kwargs: Any) -> None:
        """Builds the env; see the class docstring for the arguments."""
        super().__init__(scene, **kwargs)
        sim = self._sim
        site = sim.site_map_shape
        assert site is not None  # a scene of four actions has a site
        self._parts = observation_parts(sim.map_shape, site, sim.proprio_len)
        self.map_shapes = {"ego": tuple(sim.map_shape), "site": tuple(site)}
        bound = np.float32(sim.obs_bound)
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {k: spaces.Box(-bound, bound, shape, np.float32) for k, shape in self._parts}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self._action_shape = (4,)

    @property
    def parts(self) -> list[tuple[str, tuple[int, ...]]]:
        """The observation's keys and shapes, in the core's order."""
        return list(self._parts)

    def _observation(self, flat: NDArray[np.float32]) -> Any:
        """The Dict observation of the core's flat vector."""
        return split_observation(flat, self._parts)


_P = {name: i for i, name in enumerate(SITE_PROPRIO_NAMES)}


class LevelPlanner:
    """A scripted pass planner for ``SoilDozeLevel-v0``: the baseline a policy must beat.

    It levels the site in passes along +x, as an operator spreads dumped piles. Each pass
    takes the lane (a blade's width across) with the most soil above the target in the
    observation's coarse site map, backs up to the lane's start with the blade raised,
    turns square to +x, and pushes along the lane to the site's far edge, steering onto
    its centreline. While pushing, the edge takes a bite of at most ``bite_m`` below the
    surface just ahead and never goes below the target grade, so a pile is cut down in
    layers over several passes, and the soil carried over low ground is spread to the
    target (the blade strikes it off at the edge's height); SoilDoze-v0's stall guard
    lifts the edge when the soil resists more than the tracks can push. It reads only the
    observation (the edge's place and heading on the site, the maps, its height over the
    target, the forces): one planner per env, reset with it.

    Args:
        site_x_m: the site's x extent, m (the scene's).
        site_y_m: the site's y extent, m.
        lane_width_m: width of a lane across, m (under the blade's 2.13 m, for overlap).
        bite_m: deepest cut below the surface ahead, m.
        push_speed: belt command while pushing (1 is 1 m/s).
        back_speed: belt command while backing up.
        ego_shape: the observation's ego map's shape (the env's ``map_shapes``).
        site_shape: its site map's shape.
    """

    def __init__(
        self,
        site_x_m: tuple[float, float] = (0.0, 12.0),
        site_y_m: tuple[float, float] = (-4.0, 4.0),
        lane_width_m: float = 2.0,
        bite_m: float = 0.15,
        push_speed: float = 0.8,
        back_speed: float = 1.0,
        ego_shape: tuple[int, int] = (16, 16),
        site_shape: tuple[int, int] = (12, 8),
    ) -> None:
        """Builds the planner; see the class docstring."""
        self.ego_shape, self.site_shape = ego_shape, site_shape
        self.site_x_m, self.site_y_m = site_x_m, site_y_m
        self.lane_width_m, self.bite_m = lane_width_m, bite_m
        self.push_speed, self.back_speed = push_speed, back_speed
        self.reset()

    def reset(self) -> None:
        """Forgets the pass under way (call at each episode's reset)."""
        self.lane_y: float | None = None
        self.phase = "plan"

    def _place(self, p: NDArray[np.float64]) -> tuple[float, float, float]:
        """The edge's world (x, y) and heading from the proprioception."""
        (x0, x1), (y0, y1) = self.site_x_m, self.site_y_m
        x = 0.5 * (x0 + x1) + 0.5 * (x1 - x0) * p[_P["site_x"]]
        y = 0.5 * (y0 + y1) + 0.5 * (y1 - y0) * p[_P["site_y"]]
        return x, y, math.atan2(p[_P["heading_sin"]], p[_P["heading_cos"]])

    def _plan(self, site: NDArray[np.float64]) -> float:
        """The centreline y of the lane with the most soil above the target."""
        (y0, y1) = self.site_y_m
        across = site.shape[1]
        block = (y1 - y0) / across
        excess = np.clip(site, 0.0, None).sum(axis=0)
        # Lanes a blade wide, centred every half block, inside the site.
        half = 0.5 * self.lane_width_m
        centres = np.arange(y0 + half, y1 - half + 1e-9, 0.5 * block)
        mids = y0 + (np.arange(across) + 0.5) * block
        scores = [excess[np.abs(mids - c) < half].sum() for c in centres]
        return float(centres[int(np.argmax(scores))])

    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """The action for one observation of ``SoilDozeLevel-v0``."""
        p = np.asarray(obs["proprio"], dtype=np.float64)
        x, y, yaw = self._place(p)
        pitch = float(np.clip(-p[_P["pitch_rad"]] / 0.2, -1.0, 1.0))
        carry = float(np.clip((0.3 - p[_P["edge_above_ground_m"]]) / 0.1, -1.0, 1.0))
        start_x = self.site_x_m[0] - 1.5
        if self.phase == "plan" or self.lane_y is None:
            site = np.asarray(obs["site"], dtype=np.float64).reshape(self.site_shape)
            self.lane_y = self._plan(site)
            self.phase = "back"
        if self.phase == "back":
            # Reverse towards the lane's start: the travel direction is -heading.
            dx, dy = start_x - x, self.lane_y - y
            if dx > -0.2:
                self.phase = "turn"
            else:
                err = _wrap(math.atan2(dy, dx) - (yaw + math.pi))
                left, right = _drive(-self.back_speed, err)
                return np.array([left, right, carry, pitch], dtype=np.float32)
        if self.phase == "turn":
            err = _wrap(math.atan2(self.lane_y - y, 2.0) - yaw)
            if abs(err) < math.radians(3.0):
                self.phase = "push"
            else:
                turn = float(np.clip(err / 0.3, -0.5, 0.5))
                return np.array([-turn, turn, carry, pitch], dtype=np.float32)
        # Push: a bite below the highest ground ahead of the blade (the ego map's rows
        # from the edge forward, across the blade), never below the target: a pile is
        # met at its top and shaved in layers, the ground beyond graded to the target.
        ego = np.asarray(obs["ego"], dtype=np.float64).reshape(self.ego_shape)
        mid, first = ego.shape[1] // 2, 4  # row 4 lies at the edge (0.25 * 4 - 1 m)
        ahead = float(ego[first:, mid - 4 : mid + 4].max())
        want = max(0.0, ahead - self.bite_m)
        lift = -(p[_P["edge_above_target_m"]] - want) / 0.1
        guard = max(
            (p[_P["resistance_ratio"]] - 0.6) / 0.15,
            (0.5 * self.push_speed - p[_P["speed_ratio"]]) / 0.3 if x > start_x + 1.0 else 0.0,
        )
        if guard > 0.0:
            lift = max(lift, guard)
        err = _wrap(math.atan2(self.lane_y - y, 1.5) - yaw)
        left, right = _drive(self.push_speed, err)
        if x >= self.site_x_m[1]:
            self.phase = "plan"
        return np.array([left, right, float(np.clip(lift, -1.0, 1.0)), pitch], dtype=np.float32)


def _wrap(a: float) -> float:
    """An angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def _drive(speed: float, err: float, gain: float = 1.2) -> tuple[float, float]:
    """Belt commands at ``speed`` turning by ``err`` rad (positive left)."""
    turn = float(np.clip(gain * err, -0.6, 0.6)) * max(abs(speed), 0.3)
    left = float(np.clip(speed - turn, -1.0, 1.0))
    right = float(np.clip(speed + turn, -1.0, 1.0))
    return left, right
