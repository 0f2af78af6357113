"""Soil-property estimation datasets: episodes of what a machine senses beside the truth.

``python -m soildoze.dataset --scene blade_fee --episodes 100 --out data/fee`` collects
episodes of a scene. Per episode the soil is drawn (a preset, its relative density, and
each strength parameter perturbed within its physical range, see :func:`draw_soil`), a
policy commands the blade, and every physics step is recorded: what a machine senses
(blade pose and velocity, the commands, the blade force, the height map ahead) and the
ground truth the simulator used (``true_*`` columns, read back from the Rust core, never
the intended values).

Layout of ``DIR``: one Parquet file per episode (``episode_00000.parquet``) and
``manifest.json`` (the collection's config and, per finished episode, its file, steps,
SHA-256 and soil draw). Every file is written to a temporary file and moved into place
(``os.replace``), the manifest after its episode: an interrupted run loses no finished
episode, and a rerun with the same config skips them (a different config is refused).
Episode ``i`` depends only on ``(seed, i)``: the same seed gives the same bytes.

Sensed columns (SI, FEE sign convention: ``fx``, ``fz`` are the tool's force on the soil,
whole blade; the force on the blade is the negative): ``t``, ``x``, ``z`` (cutting edge),
``vx``, ``vz``, ``angle`` (face from the horizontal), ``cmd_depth``, ``cmd_speed``,
``cmd_angle``, ``fx``, ``fz``, ``ahead_height`` (height map on the blade's centre line at
``ahead_offsets_m`` of the manifest ahead of the edge), ``ahead_pile`` (the surcharge
pile's height above it there). Truth columns: ``true_friction_angle``, ``true_cohesion``,
``true_unit_weight``, ``true_delta``, ``true_adhesion`` (as the FEE used them, after the
rig's velocity smoothing), ``true_void_ratio``, ``true_relative_density``, ``true_beta``,
``true_depth``, ``true_surcharge`` (N, whole blade), ``true_alpha``, ``true_rho``,
``true_term_gamma``, ``true_term_c``, ``true_term_q``, ``true_term_ca`` (N, whole blade),
``true_singular``, ``true_pile_solid_m3``.

Scenes are sources (:class:`EpisodeSource`): the blade rig's is :class:`BladeRigSource`
(the columns above); ``--scene soildoze_v0`` (the compact track loader's lane; or
``soildoze_blade_v0``, the blade on a point-mass carrier) is :class:`MachineSource`, the
grading env under ``--policy random|scripted|PATH`` (an SB3 model), one row per env step,
with the columns its docstring lists (the truth read per blade slice from the core).
"""

from __future__ import annotations

import argparse
import errno
import hashlib
import json
import math
import os
import sys
import tempfile
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

import soildoze
from soildoze import _core

#: Version of the on-disk layout; a manifest of another version is refused.
FORMAT_VERSION = 1
MANIFEST = "manifest.json"


class DatasetError(_core.SoilDozeError):
    """The dataset cannot be written or resumed (the message names the folder or file)."""


# ---------------------------------------------------------------------------------------
# Soil draws
# ---------------------------------------------------------------------------------------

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


# ---------------------------------------------------------------------------------------
# Sources and policies
# ---------------------------------------------------------------------------------------


@dataclass
class Episode:
    """One collected episode: per-step columns and per-episode metadata."""

    columns: dict[str, NDArray[Any]]
    meta: dict[str, Any] = field(default_factory=dict)


class EpisodeSource(Protocol):
    """A scene that produces episodes (the blade rig now; a machine scene later)."""

    def info(self) -> dict[str, Any]:
        """Constants of the scene that every episode shares (written to the manifest)."""
        ...

    def episode(self, index: int, rng: np.random.Generator) -> Episode:
        """Collects episode ``index`` from its own generator."""
        ...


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
        material = {k: float(held[k]) for k in ("friction_angle", "cohesion", "unit_weight",
                                                 "tool_friction_angle", "adhesion")}
        meta = {"soil_draw": draw.as_dict(), "terrain_seed": terrain_seed,
                "true_material": material,
                "ledger_drift_m3": float(run["soil_solid_m3_after"]
                                         - run["soil_solid_m3_before"])}
        return Episode(cols, meta)


#: A machine policy: observation to action (lift rate, pitch rate in [-1, 1]).
MachinePolicy = Callable[[NDArray[np.float32]], NDArray[np.float32]]


def random_machine_policy(rng: np.random.Generator, steps: int, dt: float) -> MachinePolicy:
    """The machine's random policy: lift and pitch rates through random knots.

    Knots every 0.5-1.0 s, each rate uniform in [-1, 1] at a knot, linear between (a
    random operator, smooth enough that the blade cuts for seconds at a time).

    Args:
        rng: The episode's generator.
        steps: Env steps of the episode.
        dt: Env step (control period), s.

    Returns:
        A policy that ignores the observation and plays the profile step by step.
    """
    duration = steps * dt
    knots = [0.0]
    while knots[-1] < duration:
        knots.append(knots[-1] + float(rng.uniform(0.5, 1.0)))
    k = np.asarray(knots)
    t = np.arange(steps + 1) * dt
    profile = np.stack([np.interp(t, k, rng.uniform(-1.0, 1.0, len(k))) for _ in range(2)],
                       axis=1).astype(np.float32)
    state = {"i": 0}

    def act(obs: NDArray[np.float32]) -> NDArray[np.float32]:
        i = min(state["i"], len(profile) - 1)
        state["i"] += 1
        return profile[i]

    return act


def load_sb3_policy(path: str) -> MachinePolicy:
    """A saved Stable-Baselines3 PPO or SAC model as a deterministic policy.

    Args:
        path: The model's ``.zip``.

    Returns:
        The policy.

    Raises:
        DatasetError: The file is missing, SB3 is not installed, or the file is not a PPO
            or SAC model.
    """
    if not Path(path).exists():
        raise DatasetError(
            f"policy: expected 'random', 'scripted' or a model file, got {path!r} (no such file)"
        )
    try:
        from stable_baselines3 import PPO, SAC
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise DatasetError(
            "policy: stable-baselines3 is not installed; run pip install 'soildoze[train]'"
        ) from exc
    for cls in (PPO, SAC):
        try:
            model = cls.load(path, device="cpu")
        except (KeyError, ValueError, TypeError):
            continue
        return lambda obs, m=model: np.asarray(m.predict(obs, deterministic=True)[0],
                                               dtype=np.float32)
    raise DatasetError(f"policy: {path} is neither a PPO nor a SAC model")


#: Scalar truth columns of a machine step (column: key of ``sim_slice_soil``): the FEE's
#: inputs of the soil cut, averaged over the slices in contact (NaN when none is).
_SLICE_MEANS = {"friction_angle": "friction_angle", "cohesion": "cohesion",
                "unit_weight": "unit_weight", "delta": "delta", "adhesion": "adhesion_used",
                "material_delta": "tool_friction_angle", "material_adhesion": "adhesion",
                "void_ratio": "void_ratio", "relative_density": "relative_density",
                "depth": "depth", "alpha": "alpha", "rho": "rho", "beta": "beta"}
#: Truth columns summed over the slices, times the slice width (N, whole blade).
_SLICE_SUMS = ("surcharge", "term_gamma", "term_c", "term_q", "term_ca")


class MachineSource:
    """Episodes of a grading scene (``soildoze_v0``): the machine and its policy.

    Each episode draws a soil (:func:`draw_soil`) for every stratum, unless
    ``draw=False`` keeps the scene's strata, and runs ``soildoze.SoilDozeEnv`` under the
    policy for ``duration_s`` (or until the episode ends). One row per env step; the
    truth columns describe the last physics step of the env step, as the sensed force
    does.

    Sensed columns: ``t``, ``x``, ``y``, ``z`` (cutting edge centre, m), ``vx``, ``vz``
    (its velocity over the env step, m/s), ``pitch`` (rad), ``angle`` (face from the
    horizontal, rad: the scene's blade angle minus the pitch), ``lift_rate`` (m/s),
    ``pitch_rate`` (rad/s), ``speed`` (m/s), ``cmd_lift``, ``cmd_pitch`` (the action),
    ``fx``, ``fy``, ``fz`` (tool on soil, world, N), ``edge_above_ground``,
    ``edge_above_target`` (m), ``height_map`` (the observation's map, row-major
    ``map_shape``, m above the target; offsets ``map_offsets_m`` ahead of the edge and
    ``map_across_m`` across). Not sensed here: actuator forces and track slip (the
    ``Sim`` API does not report them).

    Truth columns: ``true_<key>`` for the FEE's inputs of the soil cut (``friction_angle``,
    ``cohesion``, ``unit_weight``, ``delta`` and ``adhesion`` after the velocity
    smoothing, the material's own ``material_delta`` and ``material_adhesion``, ``void_ratio``,
    ``relative_density``, ``depth``, ``alpha``, ``rho``, ``beta``: mean over the slices
    in contact), ``true_surcharge`` and ``true_term_gamma|c|q|ca`` (N, whole blade),
    ``true_cut_width`` (m of blade in contact), ``true_material`` (stratum of the deepest
    slice's cut, -1 out of contact), ``true_slice_depth`` and ``true_slice_material``
    (per slice, right to left), ``true_top_friction_angle`` and ``true_top_cohesion``
    (the top layer just ahead, as ``info`` reports it).

    Args:
        scene: The scene's name or path.
        policy: ``random``, ``scripted`` (:func:`soildoze.grade_controller`) or the path
            of an SB3 model.
        duration_s: Simulated time per episode at most, s.
        overrides: Scene overrides by key or dotted path.
        draw: Draw each episode's soil; False keeps the scene's strata.
    """

    def __init__(
        self,
        scene: str = "soildoze_v0",
        policy: str = "scripted",
        duration_s: float = 6.0,
        overrides: dict[str, float | int | bool | str] | None = None,
        draw: bool = True,
    ) -> None:
        self._scene = scene
        self._policy_name = policy
        self._sb3: MachinePolicy | None = None
        if policy not in ("random", "scripted"):
            self._sb3 = load_sb3_policy(policy)
        self._overrides = dict(overrides or {})
        self._draw = draw
        probe = soildoze.Sim(scene, None, 0, **self._overrides)
        self._dt = probe.dt * probe.frame_skip
        self._frame_skip = probe.frame_skip
        self._steps = max(1, round(duration_s / self._dt))
        self._map_shape = probe.map_shape
        doc = tomllib.loads(_scene_text(scene))
        task = doc.get("task", {})
        self._angle = math.radians(doc["blade"]["angle_deg"])
        self._width = float(doc["blade"]["width_m"])
        ahead, across = self._map_shape
        self._offsets = [-task.get("map_behind_m", 0.5) + i * task.get("map_spacing_m", 0.25)
                         for i in range(ahead)]
        half = 0.5 * self._width
        self._across = [(-half + 2 * half * j / (across - 1)) if across > 1 else 0.0
                        for j in range(across)]

    def info(self) -> dict[str, Any]:
        """Blade width, control period and the height map's sample positions."""
        return {
            "blade_width_m": self._width,
            "dt_s": self._dt,
            "steps_per_episode": self._steps,
            "map_shape": list(self._map_shape),
            "map_offsets_m": self._offsets,
            "map_across_m": self._across,
            "blade_angle_rad": self._angle,
            "frame_skip": self._frame_skip,
        }

    def scene_doc(self) -> dict[str, Any]:
        """The scene's TOML as a dict (before overrides)."""
        return tomllib.loads(_scene_text(self._scene))

    def make_env(self, soil: str | None) -> soildoze.SoilDozeEnv:
        """The episode's env (``soil`` a preset or material file, None for the scene's)."""
        return soildoze.SoilDozeEnv(scene=self._scene, soil=soil, **self._overrides)

    def run(self, env: soildoze.SoilDozeEnv, policy: MachinePolicy, seed: int,
            steps: int | None = None,
            on_step: Callable[[soildoze.SoilDozeEnv], None] | None = None,
            ) -> dict[str, NDArray[Any]]:
        """Runs one episode of ``env`` under ``policy``; returns its columns.

        Args:
            env: The env (reset here with ``seed``).
            policy: Observation to action.
            seed: The reset seed.
            steps: Env steps at most (the source's episode length if None).
            on_step: Called after every step with the env (e.g. to read more truth).

        Returns:
            The sensed and truth columns (see the class docstring).
        """
        from soildoze._core import sim_slice_soil

        steps = self._steps if steps is None else steps
        obs, info = env.reset(seed=seed)
        rows: dict[str, list[Any]] = {}

        def put(k: str, v: Any) -> None:
            rows.setdefault(k, []).append(v)

        prev = np.asarray(info["edge_m"], dtype=np.float64)
        n_map = self._map_shape[0] * self._map_shape[1]
        for i in range(steps):
            action = np.asarray(policy(obs), dtype=np.float32).reshape(2)
            obs, _, terminated, truncated, info = env.step(action)
            edge = np.asarray(info["edge_m"], dtype=np.float64)
            proprio = obs[n_map:].astype(np.float64)
            put("t", (i + 1) * self._dt)
            for k, v in zip(("x", "y", "z"), edge, strict=True):
                put(k, v)
            put("vx", (edge[0] - prev[0]) / self._dt)
            put("vz", (edge[2] - prev[2]) / self._dt)
            prev = edge
            put("pitch", proprio[2])
            put("angle", self._angle - proprio[2])
            put("lift_rate", proprio[3])
            put("pitch_rate", proprio[4])
            put("speed", info["speed_m_s"])
            put("cmd_lift", float(action[0]))
            put("cmd_pitch", float(action[1]))
            f = info["blade_force_n"]
            put("fx", f[0])
            put("fy", f[1])
            put("fz", f[2])
            # The machine's own senses (NaN on the point-mass carrier).
            slip = info.get("track_slip", [math.nan, math.nan])
            put("track_slip_left", float(slip[0]))
            put("track_slip_right", float(slip[1]))
            put("track_load", float(np.sum(info.get("track_load_n", [math.nan]))))
            put("chassis_pitch", float(info.get("chassis_yaw_pitch_roll_rad", [0, math.nan])[1]))
            put("arm_lift", float(info.get("arm_lift_rad", math.nan)))
            put("edge_above_ground", proprio[0])
            put("edge_above_target", proprio[1])
            put("height_map", obs[:n_map].astype(np.float64))
            sl = sim_slice_soil(env.sim)
            cut = sl["depth"] > 0.0
            for col, k in _SLICE_MEANS.items():
                put(f"true_{col}", float(np.mean(sl[k][cut])) if cut.any() else math.nan)
            w_s = sl["slice_width"]
            for k in _SLICE_SUMS:
                put(f"true_{k}", float(np.sum(sl[k][cut]) * w_s))
            put("true_singular", bool(np.any(sl["singular"][cut])))
            put("true_cut_width", float(cut.sum() * w_s))
            put("true_material", int(sl["material"][int(np.argmax(sl["depth"]))])
                if cut.any() else -1)
            put("true_slice_depth", np.asarray(sl["depth"], dtype=np.float64))
            put("true_slice_material", np.asarray(sl["material"], dtype=np.float64))
            put("true_top_friction_angle", info.get("soil_friction_angle_rad", math.nan))
            put("true_top_cohesion", info.get("soil_cohesion_pa", math.nan))
            if on_step is not None:
                on_step(env)
            if terminated or truncated:
                break
        out: dict[str, NDArray[Any]] = {}
        for k, v in rows.items():
            out[k] = np.stack(v) if isinstance(v[0], np.ndarray) else np.asarray(v)
        return out

    def policy(self, rng: np.random.Generator) -> MachinePolicy:
        """The episode's policy (the random one draws its profile from ``rng``)."""
        if self._sb3 is not None:
            return self._sb3
        if self._policy_name == "random":
            return random_machine_policy(rng, self._steps, self._dt)
        return soildoze.grade_controller

    def episode(self, index: int, rng: np.random.Generator) -> Episode:
        """Draws the soil (unless disabled) and the terrain seed, runs the policy."""
        draw = draw_soil(rng) if self._draw else None
        policy = self.policy(rng)
        terrain_seed = int(rng.integers(2**63 - 1))
        with tempfile.TemporaryDirectory(prefix="soildoze-soil-") as tmp:
            soil = None
            if draw is not None:
                path = Path(tmp) / f"{draw.preset}_drawn.toml"
                path.write_text(draw.material_toml())
                soil = str(path)
            env = self.make_env(soil)
            run = self.run(env, policy, terrain_seed)
            materials = _strata(self._scene) if soil is None else []
        n = len(run["t"])
        cols: dict[str, NDArray[Any]] = {
            "episode": np.full(n, index, dtype=np.int32),
            "step": np.arange(n, dtype=np.int32),
            **run,
        }
        meta = {"soil_draw": draw.as_dict() if draw else None, "terrain_seed": terrain_seed,
                "scene_strata": materials}
        return Episode(cols, meta)


def _scene_text(scene: str) -> str:
    """The TOML text of a scene given by name (in ``envs/``) or path."""
    p = Path(scene)
    if p.suffix == ".toml" and p.exists():
        return p.read_text()
    return soildoze.asset(f"{scene}.toml")


def _strata(scene: str) -> list[str]:
    """The materials of a scene's strata, top down."""
    return [layer["material"] for layer in tomllib.loads(_scene_text(scene))["soil"]["layers"]]


#: Sources by scene name.
SOURCES: dict[str, Callable[..., EpisodeSource]] = {
    "blade_fee": lambda **kw: BladeRigSource("blade_fee", **kw),
    "blade_default": lambda **kw: BladeRigSource("blade_default", **kw),
    "soildoze_v0": lambda **kw: MachineSource("soildoze_v0", **kw),
    "soildoze_blade_v0": lambda **kw: MachineSource("soildoze_blade_v0", **kw),
}
#: Policies by scene (a machine scene also takes the path of an SB3 model).
POLICIES: dict[str, tuple[str, ...]] = {
    "blade_fee": tuple(RIG_POLICIES),
    "blade_default": tuple(RIG_POLICIES),
    "soildoze_v0": ("random", "scripted"),
    "soildoze_blade_v0": ("random", "scripted"),
}


# ---------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------


def _pyarrow() -> Any:
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise DatasetError(
            "pyarrow is not installed; run pip install 'soildoze[data]'"
        ) from exc
    return pyarrow


def episode_table(ep: Episode) -> Any:
    """The episode as a ``pyarrow.Table`` (2-D columns become fixed-size lists)."""
    pa = _pyarrow()
    arrays, names = [], []
    for k, v in ep.columns.items():
        v = np.asarray(v)
        if v.ndim == 2:
            flat = pa.array(np.ascontiguousarray(v, dtype=np.float64).reshape(-1))
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, v.shape[1]))
        else:
            arrays.append(pa.array(v))
        names.append(k)
    return pa.Table.from_arrays(arrays, names=names)


def _episode_name(i: int) -> str:
    return f"episode_{i:05d}.parquet"


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Writes ``path`` through a temporary file beside it, then ``os.replace``.

    On any error the temporary file is removed and a :class:`DatasetError` names the file
    and says what to do.
    """
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise DatasetError(
                f"{path.parent}: the disk is full while writing {path.name}; finished episodes "
                "are kept, free some space and rerun the same command to resume"
            ) from exc
        raise DatasetError(
            f"{path.parent}: cannot write {path.name}: {exc.strerror or exc}"
        ) from exc


def _write_parquet(table: Any, path: Path) -> None:
    import pyarrow.parquet as pq

    pq.write_table(table, path, compression="zstd")


def _write_json(obj: Any, path: Path) -> None:
    path.write_text(json.dumps(obj, indent=1, sort_keys=True) + "\n")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _prepare_folder(out: Path) -> None:
    """Creates ``out`` and proves it writable, or raises a DatasetError naming it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise DatasetError(
            f"{out}: the output folder is not writable ({exc.strerror or exc}); choose another "
            "--out or fix its permissions"
        ) from exc
    # Temporary files of an interrupted run: never finished, safe to drop.
    for stale in out.glob(".*.tmp-*"):
        try:
            stale.unlink()
        except OSError:
            pass


def collect(
    scene: str,
    episodes: int,
    out: str | os.PathLike[str],
    *,
    seed: int = 0,
    policy: str = "random",
    duration_s: float = 6.0,
    overrides: dict[str, float | int | bool | str] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Collects ``episodes`` episodes of ``scene`` into ``out`` (resuming if started).

    Args:
        scene: A key of :data:`SOURCES` (``blade_fee``, ``blade_default``).
        episodes: How many episodes the dataset holds when done.
        out: The dataset folder (created if missing).
        seed: The dataset's seed: episode ``i`` is drawn from ``(seed, i)``.
        policy: The policy's name (``random``).
        duration_s: Simulated time per episode, s.
        overrides: Scene overrides by key or dotted path.
        progress: Show a progress bar (tqdm).

    Returns:
        The manifest.

    Raises:
        DatasetError: An unwritable folder, a full disk, an unknown scene or policy, or a
            folder holding a dataset of another config.
    """
    if scene not in SOURCES:
        raise DatasetError(f"scene: expected one of {sorted(SOURCES)}, got {scene!r}")
    if episodes < 0:
        raise DatasetError(f"episodes: expected a count >= 0, got {episodes}")
    _pyarrow()
    out = Path(out)
    _prepare_folder(out)
    source = SOURCES[scene](policy=policy, duration_s=duration_s, overrides=overrides)
    config = {
        "format_version": FORMAT_VERSION,
        "scene": scene,
        "seed": int(seed),
        "policy": policy,
        "duration_s": float(duration_s),
        "overrides": dict(sorted((overrides or {}).items())),
        "soil_ranges": {k: list(v) for k, v in SOIL_RANGES.items()},
        "soildoze_version": soildoze.__version__,
        **source.info(),
    }
    manifest_path = out / MANIFEST
    manifest: dict[str, Any] = {"config": config, "episodes": {}}
    if manifest_path.exists():
        try:
            old = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{manifest_path}: unreadable manifest ({exc})") from exc
        if old.get("config") != config:
            diff = sorted(k for k in set(config) | set(old.get("config", {}))
                          if config.get(k) != old.get("config", {}).get(k))
            raise DatasetError(
                f"{out}: holds a dataset of another config (differs in {', '.join(diff)}); "
                "use another --out or the same arguments to resume"
            )
        manifest = old
    done = manifest["episodes"]
    todo = []
    for i in range(episodes):
        entry = done.get(str(i))
        path = out / _episode_name(i)
        if entry is not None and path.exists() and _sha256(path) == entry["sha256"]:
            continue
        done.pop(str(i), None)
        todo.append(i)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, initial=episodes - len(todo), desc=f"{scene} episodes",
                   unit="ep", file=sys.stderr)
    try:
        for i in todo:
            rng = np.random.default_rng([int(seed), i])
            ep = source.episode(i, rng)
            table = episode_table(ep)
            path = out / _episode_name(i)
            _atomic_write(path, lambda p, t=table: _write_parquet(t, p))
            done[str(i)] = {"file": path.name, "steps": table.num_rows,
                            "sha256": _sha256(path), **ep.meta}
            manifest["episodes"] = dict(sorted(done.items(), key=lambda kv: int(kv[0])))
            _atomic_write(manifest_path, lambda p: _write_json(manifest, p))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if not todo and not manifest_path.exists():
        _atomic_write(manifest_path, lambda p: _write_json(manifest, p))
    return manifest


def load(data: str | os.PathLike[str]) -> tuple[dict[str, Any], list[Any]]:
    """Reads a dataset: its manifest and one ``pyarrow.Table`` per finished episode.

    Args:
        data: The dataset folder.

    Returns:
        ``(manifest, tables)``, the tables in episode order.
    """
    import pyarrow.parquet as pq

    folder = Path(data)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{folder}: no readable {MANIFEST} ({exc})") from exc
    entries = sorted(manifest["episodes"].items(), key=lambda kv: int(kv[0]))
    return manifest, [pq.read_table(folder / e["file"]) for _, e in entries]


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m soildoze.dataset --scene S --episodes N --out DIR``."""
    ap = argparse.ArgumentParser(prog="python -m soildoze.dataset",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True, choices=sorted(SOURCES))
    ap.add_argument("--episodes", required=True, type=int)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", default="random",
                    help="random (default) or, for a grading scene, scripted or an SB3 model path")
    ap.add_argument("--duration", type=float, default=6.0, help="simulated s per episode")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        m = collect(args.scene, args.episodes, args.out, seed=args.seed, policy=args.policy,
                    duration_s=args.duration, progress=not args.no_progress)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{len(m['episodes'])} episodes in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
