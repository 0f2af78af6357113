"""Dataset episodes of the seed's blade rig: random cut profiles through a drawn soil.

:class:`BladeRigSource` runs ``soildoze.BladeRig.run_profile`` on a scene (``blade_fee``,
``blade_default``) under a profile of :data:`RIG_POLICIES`, one row per physics step, with
the columns listed in :mod:`soildoze.research.dataset`.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import soildoze
from soildoze.research.episode import DatasetError, Episode
from soildoze.research.soils import draw_soil


@dataclass(frozen=True)
class CutProfile:
    """Per-step blade commands of the blade rig."""

    depth: NDArray[np.float64]
    speed: NDArray[np.float64]
    blade_angle: NDArray[np.float64]


def random_cut_profile(rng: np.random.Generator, steps: int, dt: float) -> CutProfile:
    """The blade rig's random policy: a piecewise-linear profile through random knots.

    Knots every 0.5-1.0 s; at each a depth in [0.03, 0.25] m, a speed in [0.2, 0.8] m/s
    and a face angle in [65, 85] deg from the horizontal (the seed's blade is at 80 deg).

    Args:
        rng: The episode's generator.
        steps: Physics steps of the episode.
        dt: Physics time step, s.

    Returns:
        The commands, one per step.
    """
    duration = steps * dt
    knots = [0.0]
    while knots[-1] < duration:
        knots.append(knots[-1] + float(rng.uniform(0.5, 1.0)))
    k = np.asarray(knots)
    t = (np.arange(steps) + 1) * dt
    interp = lambda lo, hi: np.interp(t, k, rng.uniform(lo, hi, len(k)))  # noqa: E731
    return CutProfile(
        depth=interp(0.03, 0.25),
        speed=interp(0.2, 0.8),
        blade_angle=interp(math.radians(65.0), math.radians(85.0)),
    )


#: Policies of the blade rig by name.
RIG_POLICIES: dict[str, Callable[[np.random.Generator, int, float], CutProfile]] = {
    "random": random_cut_profile,
}


class BladeRigSource:
    """Episodes of a blade-rig scene (``blade_fee``, ``blade_default``).

    Args:
        scene: The scene's name or path.
        policy: A key of :data:`RIG_POLICIES`.
        duration_s: Simulated time per episode, s.
        overrides: Scene overrides, by key or dotted path (as for :class:`soildoze.BladeRig`).
    """

    def __init__(
        self,
        scene: str,
        policy: str = "random",
        duration_s: float = 6.0,
        overrides: dict[str, float | int | bool | str] | None = None,
    ) -> None:
        if policy not in RIG_POLICIES:
            raise DatasetError(
                f"policy: expected one of {sorted(RIG_POLICIES)} for the blade rig, got {policy!r}"
            )
        self._scene = scene
        self._policy = RIG_POLICIES[policy]
        self._overrides = dict(overrides or {})
        probe = soildoze.BladeRig(scene, seed=0, **self._overrides)
        self._dt = probe.dt
        self._width = probe.blade_width
        self._steps = max(1, round(duration_s / self._dt))

    def info(self) -> dict[str, Any]:
        """Blade width, time step and the offsets of the terrain samples ahead."""
        probe = soildoze.BladeRig(self._scene, seed=0, **self._overrides)
        offsets = probe.run(depth=0.0, speed=0.0, duration=self._dt)["ahead_offsets"]
        return {
            "blade_width_m": self._width,
            "dt_s": self._dt,
            "steps_per_episode": self._steps,
            "ahead_offsets_m": [float(o) for o in offsets],
        }

    def episode(self, index: int, rng: np.random.Generator) -> Episode:
        """Draws the soil and the profile, runs the rig, returns its columns."""
        draw = draw_soil(rng)
        profile = self._policy(rng, self._steps, self._dt)
        terrain_seed = int(rng.integers(2**63 - 1))
        with tempfile.TemporaryDirectory(prefix="soildoze-soil-") as tmp:
            path = Path(tmp) / f"{draw.preset}_drawn.toml"
            path.write_text(draw.material_toml())
            # The rig reads the file when built (and again on reset): run inside.
            rig = soildoze.BladeRig(self._scene, soil=str(path), seed=terrain_seed,
                                    **self._overrides)
            # The material as the core holds it (before any compaction or smoothing).
            held = rig.fee_inputs(0.1)
            run = rig.run_profile(depth=profile.depth, speed=profile.speed,
                                  blade_angle=profile.blade_angle, reset=False)
        n = len(run["t"])
        cols: dict[str, NDArray[Any]] = {
            "episode": np.full(n, index, dtype=np.int32),
            "step": np.arange(n, dtype=np.int32),
            "t": run["t"],
            "x": run["x"],
            "z": run["z"],
            "vx": run["vx"],
            "vz": run["vz"],
            "angle": run["angle"],
            "cmd_depth": profile.depth,
            "cmd_speed": profile.speed,
            "cmd_angle": profile.blade_angle,
            "fx": run["fx"],
            "fz": run["fz"],
            "ahead_height": run["ahead_height"],
            "ahead_pile": run["ahead_pile"],
        }
        for key in ("friction_angle", "cohesion", "unit_weight", "delta", "adhesion",
                    "void_ratio", "relative_density", "beta", "depth", "surcharge", "alpha",
                    "rho", "term_gamma", "term_c", "term_q", "term_ca", "singular"):
            cols[f"true_{key}"] = run[key]
        cols["true_pile_solid_m3"] = run["pile_solid_m3"]
        cols["true_pile_drag"] = run["pile_drag"]
        material = {k: float(held[k]) for k in ("friction_angle", "cohesion", "unit_weight",
                                                 "tool_friction_angle", "adhesion")}
        meta = {"soil_draw": draw.as_dict(), "terrain_seed": terrain_seed,
                "true_material": material,
                "ledger_drift_m3": float(run["soil_solid_m3_after"]
                                         - run["soil_solid_m3_before"])}
        return Episode(cols, meta)
