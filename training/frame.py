"""Write the README's frames: ``python training/frame.py docs/soildoze_v0.png [ENV_ID]``.

The scripted baseline grades seed 0 for 150 steps (half the lane) on ``ENV_ID``
(``SoilDoze-v0`` by default); the frame's top view shows the terrain shaded and coloured by
cut (red) and fill (blue) against the target, the machine and the blade, its side profile
below the ground, the target grade, the blade and its pile along the blade's path.
"""

from __future__ import annotations

import sys

import gymnasium as gym
import imageio.v2 as imageio

import soildoze


def main(out: str, env_id: str = "SoilDoze-v0") -> None:
    """Renders and writes the frame.

    Args:
        out: PNG path.
        env_id: a registered SoilDoze id.
    """
    env = gym.make(env_id, render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    for _ in range(150):
        obs, *_ = env.step(soildoze.grade_controller(obs))
    imageio.imwrite(out, env.render())


if __name__ == "__main__":
    main(*(sys.argv[1:3] if len(sys.argv) > 1 else ["docs/soildoze_v0.png"]))
