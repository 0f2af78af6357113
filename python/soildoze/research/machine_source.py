"""Dataset episodes of a grading machine: the env under a policy, the truth per blade slice.

:class:`MachineSource` runs :class:`soildoze.SoilDozeEnv` on a grading scene
(``soildoze_v0``: the compact track loader; ``soildoze_blade_v0``: the point-mass carrier)
under ``random``, ``scripted`` or an SB3 model, one row per env step, and reads the soil
the FEE cut from the core per blade slice (``soildoze._core.sim_slice_soil``).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import soildoze
from soildoze.observation import proprio_index
from soildoze.research.episode import DatasetError, Episode
from soildoze.research.scene import resolved_scene, vehicle_blade
from soildoze.research.soils import draw_soil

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


# Proprioception read from the observation's end (soildoze.observation).
_ABOVE_GROUND = proprio_index("edge_above_ground_m")
_ABOVE_TARGET = proprio_index("edge_above_target_m")
_PITCH = proprio_index("pitch_rad")
_LIFT_RATE = proprio_index("lift_rate_m_s")
_PITCH_RATE = proprio_index("pitch_rate_rad_s")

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
    horizontal, rad, as the core poses the blade: the blade's angle at zero pitch plus the
    pitch, less the loader's arm lift and chassis pitch), ``lift_rate`` (m/s),
    ``pitch_rate`` (rad/s), ``speed`` (m/s), ``cmd_lift``, ``cmd_pitch`` (the action),
    ``fx``, ``fy``, ``fz`` (tool on soil, world, N), ``edge_above_ground``,
    ``edge_above_target`` (m), ``height_map`` (the observation's map, row-major
    ``map_shape``, m above the target; offsets ``map_offsets_m`` ahead of the edge and
    ``map_across_m`` across); the loader's ``track_slip_left``, ``track_slip_right``,
    ``track_load`` (N), ``chassis_pitch`` and ``arm_lift`` (rad), NaN on the point-mass
    carrier. Not sensed here: actuator forces (the ``Sim`` API does not report them).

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
        self._doc = resolved_scene(scene, self._overrides, probe=probe)
        doc = self._doc
        task = doc.get("task", {})
        # A machine's blade has the machine's geometry (the scene's [blade] sets only the
        # slicing), as the core builds it.
        blade = vehicle_blade(doc["vehicle"]["model"]) if "vehicle" in doc else doc["blade"]
        self._angle = math.radians(blade["angle_deg"])
        self._width = float(blade["width_m"])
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
        """The scene as the env runs it (after the overrides), nested as its TOML."""
        return self._doc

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
            sensed = obs.astype(np.float64)
            put("t", (i + 1) * self._dt)
            for k, v in zip(("x", "y", "z"), edge, strict=True):
                put(k, v)
            put("vx", (edge[0] - prev[0]) / self._dt)
            put("vz", (edge[2] - prev[2]) / self._dt)
            prev = edge
            pitch = sensed[_PITCH]
            put("pitch", pitch)
            # The face's angle as the core poses the blade (BladePose.angle): pitching
            # tips the face back; the loader's pitch is relative to its arms, which turn
            # the blade forward as they lift, as does the chassis pitching nose up.
            turn = float(info.get("arm_lift_rad", 0.0))
            turn += float(info.get("chassis_yaw_pitch_roll_rad", [0.0, 0.0])[1])
            put("angle", self._angle + pitch - turn)
            put("lift_rate", sensed[_LIFT_RATE])
            put("pitch_rate", sensed[_PITCH_RATE])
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
            put("edge_above_ground", sensed[_ABOVE_GROUND])
            put("edge_above_target", sensed[_ABOVE_TARGET])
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
            materials = [layer["material"] for layer in self._doc["soil"]["layers"]] \
                if soil is None else []
        n = len(run["t"])
        cols: dict[str, NDArray[Any]] = {
            "episode": np.full(n, index, dtype=np.int32),
            "step": np.arange(n, dtype=np.int32),
            **run,
        }
        meta = {"soil_draw": draw.as_dict() if draw else None, "terrain_seed": terrain_seed,
                "scene_strata": materials}
        return Episode(cols, meta)
