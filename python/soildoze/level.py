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
    to the edge's height (``pile.spread_under_edge``), and loose soil runs to its angle of
    repose (erosion, as the piles stand). Soil pushed off the grid is spilled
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
    | proprio | (18,)    | ``soildoze.SITE_PROPRIO_NAMES``: SoilDoze-v0's ten (speed   |
    |         |          | over 1 m/s, forces along the heading), the heading's cosine |
    |         |          | and sine, the edge's place on the site (-1 to 1 along x and |
    |         |          | y), the belt commands, the chassis' pitch and roll (rad)    |

    ## Rewards
    ``reward_progress`` (the reduction of the site's volume error ``sum |h - target| dA``
    as a share of the episode's initial error: leveling the site totals about 1),
    ``reward_stall`` (-0.0005 per stalled step: travel commanded, none made),
    ``reward_effort`` (-2e-5 times the squared action), ``reward_time`` (-5e-5 per step:
    0.15 over a whole episode) and ``reward_fail`` (-1 on tipping over or leaving the
    site). Each is in ``info``; they sum to the reward. The costs are small beside the
    progress, so that standing still (-0.15) scores below leveling.

    ## Episode End
    Terminated when the site is level (RMS error within ``task.site.tolerance_rms_m``,
    3 cm; ``info["leveled"]``), when the edge leaves the site by more than 4 m
    (``info["out_of_bounds"]``) or the machine tips over (the rigid machine,
    ``vehicle.dynamics="rigid"``: ``info["tipped"]``); truncated after 3,000 steps (5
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
#: The loader's edge ahead of its middle (between the tracks), m (envs/vehicles/ctl.toml).
_REACH_M = 2.1


class LevelPlanner:
    """A scripted pass planner for ``SoilDozeLevel-v0``: the baseline a policy must beat.

    It levels the site pile by pile, in short passes, as an operator spreads dumped piles.
    Each pass picks the block of the observation's coarse site map with the most soil above
    the target and pushes through it along x, towards the side of its row that lacks more
    soil. It drives (backing up when the start lies behind) to a point ``run_up_m`` short
    of the block on its centreline with the blade raised, turns square to the push, then
    pushes with the edge at most ``bite_m`` below the highest ground just ahead and never
    below the target grade, steering onto the centreline; the blade spreads what it
    carries over the low ground beyond. The pass ends once the blade is ``run_out_m`` past
    the block and carries nothing (the soil's force along travel under ``spent_ratio`` of
    the pull), or at the site's edge ahead. Starts lie inside the site (``run_up_m`` is
    shortened near an edge), so turning there keeps the machine on the grid.
    SoilDoze-v0's stall guard lifts the edge when the soil resists more than the tracks can
    push, and a pass (or a drive to its start) that makes no headway for ``stuck_steps``
    is given up: the machine backs straight out as long, then plans again. Pitched nose
    down past ``nose_down_rad`` (over a pile's crest) it lowers the blade onto the ground
    ahead whatever the plan. It reads only
    the observation (the edge's place and heading on the site, the maps, its height over
    the target, the forces): one planner per env, reset with it.

    Args:
        site_x_m: the site's x extent, m (the scene's).
        site_y_m: the site's y extent, m.
        bite_m: deepest cut below the highest ground ahead, m.
        run_up_m: where a push starts, short of the block's centre, m.
        run_out_m: how far past the block's centre a push goes at least, m.
        spent_ratio: the soil's force along travel over the pull below which the blade
            carries nothing.
        look_rows: rows of the ego map ahead of the edge (0.25 m each) whose highest
            ground the bite is taken below.
        stuck_steps: steps in a row with no travel (under a tenth of the commanded speed)
            after which a push or a drive is given up, and the machine backs out.
        push_speed: belt command while pushing (1 is 1 m/s).
        travel_speed: belt command while driving to a push's start.
        nose_down_rad: the chassis' nose-down pitch beyond which the blade is lowered
            onto the ground ahead whatever the plan (rad; the rigid machine rolled over
            pile crests with its arms raised without it).
        ego_shape: the observation's ego map's shape (the env's ``map_shapes``).
        site_shape: its site map's shape.
    """

    def __init__(
        self,
        site_x_m: tuple[float, float] = (0.0, 12.0),
        site_y_m: tuple[float, float] = (-4.0, 4.0),
        bite_m: float = 0.7,
        run_up_m: float = 2.5,
        run_out_m: float = 1.5,
        spent_ratio: float = 0.02,
        look_rows: int = 3,
        stuck_steps: int = 20,
        push_speed: float = 0.8,
        travel_speed: float = 1.0,
        nose_down_rad: float = 0.35,
        ego_shape: tuple[int, int] = (16, 16),
        site_shape: tuple[int, int] = (12, 8),
    ) -> None:
        """Builds the planner; see the class docstring."""
        self.ego_shape, self.site_shape = ego_shape, site_shape
        self.site_x_m, self.site_y_m = site_x_m, site_y_m
        self.bite_m, self.run_up_m, self.run_out_m = bite_m, run_up_m, run_out_m
        self.spent_ratio = spent_ratio
        self.look_rows = look_rows
        self.stuck_steps = stuck_steps
        self.push_speed, self.travel_speed = push_speed, travel_speed
        self.nose_down_rad = nose_down_rad
        self.reset()

    def reset(self) -> None:
        """Forgets the pass under way (call at each episode's reset)."""
        self.phase = "plan"
        self.stuck = 0  # steps in a row without travel (or of backing out)
        self.block = (0.0, 0.0)  # the pass's block centre, world (x, y), m
        self.direction = 1.0  # +1 pushes along +x, -1 along -x

    def _place(self, p: NDArray[np.float64]) -> tuple[float, float, float]:
        """The edge's world (x, y) and heading from the proprioception."""
        (x0, x1), (y0, y1) = self.site_x_m, self.site_y_m
        x = 0.5 * (x0 + x1) + 0.5 * (x1 - x0) * p[_P["site_x"]]
        y = 0.5 * (y0 + y1) + 0.5 * (y1 - y0) * p[_P["site_y"]]
        return x, y, math.atan2(p[_P["heading_sin"]], p[_P["heading_cos"]])

    def _plan(self, site: NDArray[np.float64]) -> None:
        """The next pass: the block with the most soil above the target, pushed to the middle."""
        (x0, x1), (y0, y1) = self.site_x_m, self.site_y_m
        i, j = np.unravel_index(int(np.argmax(site)), site.shape)
        bx, by = (x1 - x0) / site.shape[0], (y1 - y0) / site.shape[1]
        # The blade's centreline no nearer a side than half its width.
        y = float(np.clip(y0 + (j + 0.5) * by, y0 + 1.0, y1 - 1.0))
        x = x0 + (i + 0.5) * bx
        self.block = (x, y)
        # Towards the side of the block's row that lacks more soil (the fill it needs).
        row = site[:, j]
        lack_ahead, lack_behind = -row[i + 1 :].clip(None, 0).sum(), -row[:i].clip(None, 0).sum()
        self.direction = 1.0 if lack_ahead >= lack_behind else -1.0

    def _stuck(self, p: NDArray[np.float64], speed: float) -> bool:
        """Counts the steps in a row without travel under ``speed``; true past the limit."""
        moving = p[_P["speed_ratio"]] * math.copysign(1.0, speed) >= 0.1 * abs(speed)
        self.stuck = 0 if moving else self.stuck + 1
        return self.stuck > self.stuck_steps

    def _back_out(self, carry: float, pitch: float) -> NDArray[np.float32]:
        """Backs straight out for ``stuck_steps`` steps, blade raised, then plans anew."""
        if self.phase != "back out":
            self.phase, self.stuck = "back out", 0
        self.stuck += 1
        if self.stuck > self.stuck_steps:
            self.phase, self.stuck = "plan", 0
        b = -self.travel_speed
        return np.array([b, b, carry, pitch], dtype=np.float32)

    def __call__(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """The action for one observation of ``SoilDozeLevel-v0``."""
        a = self._action(obs)
        # Nose down past `nose_down_rad` (over a pile's crest onto its far face, at about
        # its repose) the machine is near its forward tipping limit (34.7 deg with the arms
        # raised, tests/rigid.rs): the blade goes down onto the ground ahead, the arms'
        # mass low, as an operator's would, and does not rise (backing out raises it).
        if obs["proprio"][_P["chassis_pitch_rad"]] < -self.nose_down_rad:
            a[2] = -1.0
        return a

    def _action(self, obs: dict[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """The plan's action, before the nose-down guard."""
        p = np.asarray(obs["proprio"], dtype=np.float64)
        x, y, yaw = self._place(p)
        pitch = float(np.clip(-p[_P["pitch_rad"]] / 0.2, -1.0, 1.0))
        carry = float(np.clip((0.3 - p[_P["edge_above_ground_m"]]) / 0.1, -1.0, 1.0))
        d = self.direction
        heading = 0.0 if d > 0 else math.pi
        if self.phase == "back out":
            return self._back_out(carry, pitch)
        if self.phase == "plan":
            self._plan(np.asarray(obs["site"], dtype=np.float64).reshape(self.site_shape))
            self.phase = "approach"
            d = self.direction
            heading = 0.0 if d > 0 else math.pi
        bx, by = self.block
        if self.phase == "approach":
            # Steer the machine's middle (the edge's reach behind it), not the edge: backing
            # up with the edge as the guide point would steer it like a trailer. Its start
            # puts the edge run_up_m short of the block once turned to the push.
            cx, cy = x - _REACH_M * math.cos(yaw), y - _REACH_M * math.sin(yaw)
            # The edge's start inside the site, so that turning there keeps the machine
            # on the grid.
            (x0, x1) = self.site_x_m
            sx = float(np.clip(bx - d * self.run_up_m, x0 + 0.5, x1 - 0.5))
            dx, dy = sx - d * _REACH_M - cx, by - cy
            if math.hypot(dx, dy) < 0.3:
                self.phase = "turn"
            else:
                # Forward to a start ahead of the machine, backing up to one behind it.
                ahead = dx * math.cos(yaw) + dy * math.sin(yaw) >= 0.0
                travel = yaw if ahead else yaw + math.pi
                err = _wrap(math.atan2(dy, dx) - travel)
                speed = self.travel_speed if ahead else -self.travel_speed
                if abs(err) > math.radians(60.0):
                    # Far off the way: turn on the spot first.
                    turn = float(np.clip(err / 0.3, -0.5, 0.5))
                    return np.array([-turn, turn, carry, pitch], dtype=np.float32)
                if self._stuck(p, speed):
                    return self._back_out(carry, pitch)
                left, right = _drive(speed, err)
                return np.array([left, right, carry, pitch], dtype=np.float32)
        if self.phase == "turn":
            err = _wrap(heading - yaw)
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
        ahead = float(ego[first : first + self.look_rows, mid - 4 : mid + 4].max())
        want = max(0.0, ahead - self.bite_m)
        lift = -(p[_P["edge_above_target_m"]] - want) / 0.1
        past = d * (x - bx)
        # SoilDoze-v0's stall guard, its slow-down half once the machine is under way.
        slow = (0.5 * self.push_speed - p[_P["speed_ratio"]]) / 0.3
        guard = max(
            (p[_P["resistance_ratio"]] - 0.6) / 0.15,
            slow if past > 1.0 - self.run_up_m else 0.0,
        )
        if guard > 0.0:
            lift = max(lift, guard)
        # Steer along the push direction onto the centreline, 1.5 m ahead.
        err = _wrap(math.atan2(by - y, 1.5 * d) - yaw)
        left, right = _drive(self.push_speed, err)
        (x0, x1) = self.site_x_m
        spent = p[_P["force_x_ratio"]] < self.spent_ratio
        if self._stuck(p, self.push_speed):
            return self._back_out(carry, pitch)
        if (past > self.run_out_m and spent) or (x > x1 if d > 0 else x < x0):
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
