"""Write the README's frame of SoilDoze-v0: ``python training/frame.py docs/soildoze_v0.png``.

The scripted baseline grades seed 0 for 150 steps (half the lane); the frame shows the
terrain shaded and coloured by cut (red) and fill (blue) against the target, the carrier
and the blade.
"""

from __future__ import annotations

import sys

import gymnasium as gym
import imageio.v2 as imageio

import soildoze


def main(out: str) -> None:
    """Renders and writes the frame."""
    env = gym.make("SoilDoze-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    for _ in range(150):
        obs, *_ = env.step(soildoze.grade_controller(obs))
    imageio.imwrite(out, env.render())


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/soildoze_v0.png")
