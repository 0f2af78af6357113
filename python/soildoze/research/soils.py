"""Per-episode soil draws of the datasets, and the prior they imply.

:func:`draw_soil` draws a preset and perturbs its strength within physical ranges
(:data:`SOIL_RANGES`); :meth:`SoilDraw.material_toml` is the drawn material as a soil file
the core loads. :func:`preset_prior` is the Gaussian prior over the range such draws cover,
which the estimator holds parameters at and the soil map starts from.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from typing import Any

import numpy as np

import soildoze
from soildoze import _core

#: The soil parameters the draws perturb and the estimator fits (SI: rad, Pa, N/m^3, rad,
#: Pa), in the estimator's fit order.
SOIL_PARAMS = ("friction_angle", "cohesion", "unit_weight", "tool_friction_angle", "adhesion")

#: Ranges of the per-episode soil draw. Sources: the presets' own files (envs/soils/, each
#: figure cited there) for the classes; within a class, friction angle +-3 deg (Das,
#: Table 12.1 gives 3-5 deg bands per density class), cohesion and adhesion x0.5-1.5 (the
#: presets' tables are typical values with a spread of about that much between sources),
#: soil-tool friction x0.75-1.25 (Potyondy 1961: delta/phi 0.54-0.76 for steel, i.e. +-17 %
#: about the middle), relative density 5-95 % (the whole loose-to-dense range).
SOIL_RANGES: dict[str, tuple[float, float]] = {
    "relative_density": (0.05, 0.95),
    "friction_shift_deg": (-3.0, 3.0),
    "cohesion_scale": (0.5, 1.5),
    "tool_friction_scale": (0.75, 1.25),
    "adhesion_scale": (0.5, 1.5),
}


@dataclass(frozen=True)
class SoilDraw:
    """One episode's soil: a preset and its perturbations (the intended values)."""

    preset: str
    relative_density: float
    friction_shift_deg: float
    cohesion_scale: float
    tool_friction_scale: float
    adhesion_scale: float

    def material_toml(self) -> str:
        """The perturbed material as TOML text (validated by the core when loaded)."""
        text = soildoze.asset(f"soils/{self.preset}.toml")
        m = tomllib.loads(text)
        m["name"] = f"{m['name']} (drawn)"
        m["density"]["relative_density"] = self.relative_density
        s = m["strength"]
        rows = []
        for e, tan_phi in s["friction_table"]:
            phi = math.degrees(math.atan(tan_phi)) + self.friction_shift_deg
            rows.append([e, math.tan(math.radians(min(max(phi, 5.0), 60.0)))])
        s["friction_table"] = rows
        s["cohesion_table_pa"] = [[e, c * self.cohesion_scale] for e, c in s["cohesion_table_pa"]]
        # Soil-tool friction stays below the loosest soil's friction angle (a steel face
        # is smoother than the soil itself).
        phi_min = min(math.degrees(math.atan(t)) for _, t in rows)
        s["tool_friction_angle_deg"] = min(
            s["tool_friction_angle_deg"] * self.tool_friction_scale, phi_min
        )
        s["tool_adhesion_pa"] = s["tool_adhesion_pa"] * self.adhesion_scale
        return _toml_dumps(m)

    def as_dict(self) -> dict[str, Any]:
        """The draw as a JSON-able dict."""
        return dict(self.__dict__)


def draw_soil(rng: np.random.Generator, presets: list[str] | None = None) -> SoilDraw:
    """Draws one episode's soil: a preset uniformly, then each perturbation uniformly.

    Args:
        rng: The episode's generator.
        presets: The presets to draw from (all of them if None).

    Returns:
        The draw; its :meth:`SoilDraw.material_toml` is the material the rig loads.
    """
    names = sorted(presets or _core.SoilMaterial.presets())
    preset = names[int(rng.integers(len(names)))]
    u = {k: float(rng.uniform(*r)) for k, r in SOIL_RANGES.items()}
    return SoilDraw(preset=preset, **u)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_dumps(doc: dict[str, Any]) -> str:
    """Writes a TOML document of top-level scalars and one level of tables."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def preset_prior(presets: list[str] | None = None) -> dict[str, tuple[float, float]]:
    """A Gaussian prior per parameter from the presets' ranges (mean, std; SI).

    The range of a parameter is what the dataset's soil draw can produce: every preset
    at relative densities across ``SOIL_RANGES``, friction angles shifted by its shift
    range, cohesion and adhesion scaled by their scale ranges. The prior is the uniform
    distribution's mean and standard deviation over that range, ``(lo + hi) / 2`` and
    ``(hi - lo) / sqrt(12)``.

    Args:
        presets: Preset names (all of them if None).

    Returns:
        ``{param: (mean, std)}`` for every name of :data:`SOIL_PARAMS`.
    """
    names = sorted(presets or _core.SoilMaterial.presets())
    rd = np.linspace(*SOIL_RANGES["relative_density"], 7)
    vals: dict[str, list[float]] = {p: [] for p in SOIL_PARAMS}
    for name in names:
        m = _core.SoilMaterial.preset(name)
        for r in rd:
            props = m.properties(float(r))
            for p in ("friction_angle", "cohesion", "unit_weight", "adhesion"):
                vals[p].append(props[p])
        # The material's own soil-tool friction (``properties`` gives it after the
        # velocity smoothing, at rest).
        doc = tomllib.loads(soildoze.asset(f"soils/{name}.toml"))
        vals["tool_friction_angle"].append(
            math.radians(doc["strength"]["tool_friction_angle_deg"]))
    shift = [math.radians(v) for v in SOIL_RANGES["friction_shift_deg"]]
    bounds = {
        "friction_angle": (min(vals["friction_angle"]) + shift[0],
                           max(vals["friction_angle"]) + shift[1]),
        "cohesion": (min(vals["cohesion"]) * SOIL_RANGES["cohesion_scale"][0],
                     max(vals["cohesion"]) * SOIL_RANGES["cohesion_scale"][1]),
        "unit_weight": (min(vals["unit_weight"]), max(vals["unit_weight"])),
        "tool_friction_angle": (min(vals["tool_friction_angle"])
                                * SOIL_RANGES["tool_friction_scale"][0],
                                max(vals["tool_friction_angle"])
                                * SOIL_RANGES["tool_friction_scale"][1]),
        "adhesion": (min(vals["adhesion"]) * SOIL_RANGES["adhesion_scale"][0],
                     max(vals["adhesion"]) * SOIL_RANGES["adhesion_scale"][1]),
    }
    return {p: (0.5 * (lo + hi), (hi - lo) / math.sqrt(12.0)) for p, (lo, hi) in bounds.items()}
