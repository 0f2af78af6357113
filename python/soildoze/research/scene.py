"""Scenes as the core runs them: resolved after overrides, and a vehicle's blade.

The research tools read values of a scene (the height map's spacing, the grid, the lane,
the strata, the knobs' defaults). They read them from the scene the core resolved
(``Sim.scene_config`` or ``BladeRig.scene_config``, nested as the TOML), so the values
follow the overrides a run was built with.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import soildoze

#: Scene overrides by key or dotted path, as ``soildoze.Sim`` and ``BladeRig`` take them.
Overrides = dict[str, float | int | bool | str]

#: The keys that switch a subsystem's table on or off by a bool, as the core's overrides do.
_SWITCHES = ("erosion", "compaction", "particles", "vehicle")


def _scene_text(scene: str) -> str:
    """The TOML text of a scene given by name (in ``envs/``) or path."""
    p = Path(scene)
    if p.suffix == ".toml" and p.exists():
        return p.read_text()
    return soildoze.asset(f"{scene}.toml")


def _leaf_paths(table: dict[str, Any], key: str, prefix: tuple[str, ...] = ()
                ) -> list[tuple[str, ...]]:
    """The paths of every value named ``key`` in ``table`` (tables only if switchable)."""
    found = []
    for k, v in table.items():
        if k == key and (k in _SWITCHES or not isinstance(v, dict)):
            found.append((*prefix, k))
        elif isinstance(v, dict):
            found += _leaf_paths(v, key, (*prefix, k))
    return found


def _apply_override(doc: dict[str, Any], key: str, value: float | int | bool | str) -> None:
    """Sets one override (a key or dotted path) in a scene's dict as the core does."""
    paths = [tuple(key.split("."))] if "." in key else _leaf_paths(doc, key) or [(key,)]
    *parents, last = paths[0]
    node = doc
    for part in parents:
        node = node.setdefault(part, {})
    old = node.get(last)
    if last in _SWITCHES and isinstance(value, bool):
        if not value:
            node.pop(last, None)
        elif last not in node:
            node[last] = {}
    elif isinstance(old, list) and isinstance(value, str):
        node[last] = [s.strip() for s in value.split(",") if s.strip()]
    elif isinstance(old, float) and isinstance(value, int):
        node[last] = float(value)
    else:
        node[last] = value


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
            (one is built here if None and the core resolves scenes).

    Returns:
        The core's own resolved scene (``scene_config``) where the core exports it; from
        a core built before that, the scene's TOML with the overrides applied here (the
        core validates them when it builds the scene).
    """
    overrides = dict(overrides or {})
    if hasattr(soildoze.Sim, "scene_config"):
        config = (probe or _probe(scene, overrides)).scene_config
        return dict(config)
    doc = tomllib.loads(_scene_text(scene))
    for key, value in overrides.items():
        _apply_override(doc, key, value)
    return doc


def vehicle_blade(model: str) -> dict[str, Any]:
    """The ``[blade]`` table of a vehicle: an embedded one (``ctl``) or a vehicle file."""
    embedded = f"vehicles/{model}.toml"
    text = soildoze.asset(embedded) if embedded in soildoze.asset_paths() \
        else Path(model).read_text()
    return tomllib.loads(text)["blade"]
