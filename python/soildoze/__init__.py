"""SoilDoze: bulldozing on deformable terrain, with FEE soil cutting in a Rust core.

The soil mechanics are importable directly:

>>> import soildoze
>>> out = soildoze.fee(depth=0.1, blade_angle=1.396, surface_angle=0.0,
...                    friction_angle=0.6, cohesion=0.0, unit_weight=17000.0,
...                    tool_friction_angle=0.26, adhesion=0.0, surcharge=0.0)
>>> sand = soildoze.SoilMaterial.preset("sand")
>>> sand.properties(0.5)["unit_weight"]  # N/m^3 at 50 % relative density  # doctest: +SKIP
"""

from soildoze._core import (
    BladeRig,
    InvalidAction,
    InvalidArgument,
    MaterialError,
    SceneError,
    SoilDozeError,
    SoilMaterial,
    __version__,
    asset,
    asset_paths,
    scenes,
)
from soildoze.fee import FEE_OUTPUT_KEYS, fee

__all__ = [
    "FEE_OUTPUT_KEYS",
    "BladeRig",
    "InvalidAction",
    "InvalidArgument",
    "MaterialError",
    "SceneError",
    "SoilDozeError",
    "SoilMaterial",
    "__version__",
    "asset",
    "asset_paths",
    "fee",
    "scenes",
]
