"""A scripted grading controller: the bar a learned SoilDoze-v0 policy has to approach."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from soildoze.observation import proprio_index

# Indices from the observation's end: right for any height-map size.
_ABOVE_TARGET = proprio_index("edge_above_target_m")
_PITCH = proprio_index("pitch_rad")
_SPEED = proprio_index("speed_ratio")
_RESISTANCE = proprio_index("resistance_ratio")


def grade_controller(
    obs: NDArray[np.float32],
    gain_m: float = 0.1,
    pitch_gain_rad: float = 0.2,
    stall_ratio: float = 0.6,
    slow_fraction: float = 0.5,
) -> NDArray[np.float32]:
    """Holds the cutting edge at the target grade and the blade level, with a stall guard.

    A proportional law on what a machine senses: the lift rate command is the edge's
    height above the target over ``gain_m`` (full rate at ``gain_m`` off grade), and the
    pitch rate command brings the pitch back to zero. The stall guard raises the blade
    when the soil's resistance passes ``stall_ratio`` of the drawbar pull or the machine
    slows below ``slow_fraction`` of its commanded speed (full rate 0.15 and 0.3 beyond),
    as an operator lifts out of a cut the machine cannot push. It works on a single
    observation or a batch (``(..., obs_len)``).

    Args:
        obs: SoilDoze-v0 observation(s).
        gain_m: edge height error, m, that commands the full lift rate.
        pitch_gain_rad: pitch error, rad, that commands the full pitch rate.
        stall_ratio: resistance over drawbar pull at which the guard starts to lift.
        slow_fraction: speed over the commanded speed below which the guard lifts.

    Returns:
        The action(s), ``(..., 2)`` float32 in [-1, 1].
    """
    o = np.asarray(obs, dtype=np.float64)
    lift = -o[..., _ABOVE_TARGET] / gain_m
    pitch = -o[..., _PITCH] / pitch_gain_rad
    guard = np.maximum(
        (o[..., _RESISTANCE] - stall_ratio) / 0.15, (slow_fraction - o[..., _SPEED]) / 0.3
    )
    lift = np.where(guard > 0.0, np.maximum(lift, guard), lift)
    return np.clip(np.stack([lift, pitch], axis=-1), -1.0, 1.0).astype(np.float32)
