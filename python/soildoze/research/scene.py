"""Scenes as the core runs them: resolved after overrides, and a vehicle's blade.

The research tools read values of a scene (the height map's spacing, the grid, the lane,
the strata, the knobs' defaults) from the scene the core resolved (``Sim.scene_config`` or
``BladeRig.scene_config``: defaults filled in, overrides applied, nested as the TOML), so
the values are the ones a run was built with.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import soildoze

#: Scene overrides by key or dotted path, as ``soildoze.Sim`` and ``BladeRig`` take them.
Overrides = dict[str, float | int | bool | str]


def _probe(scene: str, overrides: Overrides) -> soildoze.Sim | soildoze.BladeRig:
    """A grading sim of ``scene``, or its blade rig if it has no task."""
    try:
        return soildoze.Sim(scene, None, 0, **overrides)
    except soildoze.SceneError as exc:
        try:
            return soildoze.BladeRig(scene, seed=0, **overrides)
        except soildoze.SoilDozeError:
            raise exc from None


def resolved_scene(scene: str, overrides: Overrides | None = None,
                   probe: soildoze.Sim | soildoze.BladeRig | None = None) -> dict[str, Any]:
    """The scene as the core runs it, after the overrides, nested as its TOML.

    Args:
        scene: The scene's name or path.
        overrides: Overrides by key or dotted path.
        probe: A ``Sim`` or ``BladeRig`` already built from ``scene`` and ``overrides``
            (one is built here if None).

    Returns:
        The core's resolved scene (``scene_config``).

    Raises:
        soildoze.SceneError: The scene or an override is wrong (the core's message).
    """
    return dict((probe or _probe(scene, dict(overrides or {}))).scene_config)


def vehicle_blade(model: str) -> dict[str, Any]:
    """The ``[blade]`` table of a vehicle: an embedded one (``ctl``) or a vehicle file.

    The core reads a scene's vehicle from this file as it stands (the scene's overrides
    choose the file, ``vehicle.model``, but do not reach into it).
    """
    embedded = f"vehicles/{model}.toml"
    text = soildoze.asset(embedded) if embedded in soildoze.asset_paths() \
        else Path(model).read_text()
    return tomllib.loads(text)["blade"]
