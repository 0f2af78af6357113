"""SoilDoze: bulldozing on deformable terrain, with FEE soil cutting in a Rust core.

The soil mechanics are importable directly:

>>> import soildoze
>>> out = soildoze.fee(depth=0.1, blade_angle=1.396, surface_angle=0.0,
...                    friction_angle=0.6, cohesion=0.0, unit_weight=17000.0,
...                    tool_friction_angle=0.26, adhesion=0.0, surcharge=0.0)
>>> sand = soildoze.SoilMaterial.preset("sand")
>>> sand.properties(0.5)["unit_weight"]  # N/m^3 at 50 % relative density  # doctest: +SKIP

Importing the package registers the Gymnasium environments ``SoilDoze-v0`` (a compact
track loader grading heightfield soil: tracks with slip and sinkage, the blade on its arms
following the chassis over the ground, the carved soil a surcharge pile),
``SoilDozeParticles-v0`` (the same with the disturbed soil as particles: fidelity) and
``SoilDozeBlade-v0`` (the blade on a point-mass carrier, no tracks: speed), and
``SoilDozeLevel-v0`` (spread dumped piles over a site, driving and steering the
loader): ``gymnasium.make("SoilDoze-v0")``.

The observation's layout is :mod:`soildoze.observation`; the research and benchmark
tooling (datasets, estimator, soil map, studies, report) is :mod:`soildoze.research`
(``pip install 'soildoze[research]'``), which this package never imports.
"""

import gymnasium as _gym

from soildoze._core import (
    SITE_PROPRIO_NAMES,
    BladeRig,
    InvalidAction,
    InvalidArgument,
    MaterialError,
    SceneError,
    Sim,
    SimBatch,
    SoilDozeError,
    SoilMaterial,
    __version__,
    asset,
    asset_paths,
    scenes,
)
from soildoze.baseline import grade_controller
from soildoze.env import SoilDozeEnv
from soildoze.fee import FEE_OUTPUT_KEYS, fee
from soildoze.level import LevelPlanner, SoilDozeLevelEnv
from soildoze.observation import PROPRIO_NAMES, proprio_index
from soildoze.vector import SoilDozeVectorEnv

#: Registered env ids and their scenes. The TimeLimit is twice the steps the lane takes
#: at the commanded speed (16 m at 0.8 m/s, 15 steps/s: 300).
ENV_IDS = {
    "SoilDoze-v0": "soildoze_v0",
    "SoilDozeParticles-v0": "soildoze_particles_v0",
    "SoilDozeBlade-v0": "soildoze_blade_v0",
}

for _id, _scene in ENV_IDS.items():
    if _id not in _gym.registry:
        _gym.register(
            id=_id,
            entry_point="soildoze.env:SoilDozeEnv",
            vector_entry_point="soildoze.vector:SoilDozeVectorEnv",
            kwargs={"scene": _scene},
            max_episode_steps=600,
        )

#: The site-leveling id and its scene; its TimeLimit is 5 minutes at 10 Hz.
LEVEL_ENV_IDS = {"SoilDozeLevel-v0": "soildoze_level_v0"}
if "SoilDozeLevel-v0" not in _gym.registry:
    _gym.register(
        id="SoilDozeLevel-v0",
        entry_point="soildoze.level:SoilDozeLevelEnv",
        vector_entry_point="soildoze.vector:SoilDozeVectorEnv",
        kwargs={"scene": "soildoze_level_v0"},
        max_episode_steps=3000,
    )

__all__ = [
    "ENV_IDS",
    "FEE_OUTPUT_KEYS",
    "LEVEL_ENV_IDS",
    "PROPRIO_NAMES",
    "SITE_PROPRIO_NAMES",
    "BladeRig",
    "InvalidAction",
    "InvalidArgument",
    "LevelPlanner",
    "MaterialError",
    "SceneError",
    "Sim",
    "SimBatch",
    "SoilDozeError",
    "SoilDozeEnv",
    "SoilDozeLevelEnv",
    "SoilDozeVectorEnv",
    "SoilMaterial",
    "__version__",
    "asset",
    "asset_paths",
    "fee",
    "grade_controller",
    "proprio_index",
    "scenes",
]
