"""The accuracy, stability and performance report.

Run as ``python -m soildoze.research.report [--quick]``.

Writes ``report.md`` and PNG plots into ``--out`` (default ``out/report``):

1. error against run time of the soil model's fidelity knobs (``soildoze.research.fidelity``: cell
   size, dt, blade slices, erosion iterations, particle radius and substeps) and of the
   env's control frame skip (final grade and terrain error of the scripted baseline
   against the finest setting, wall time per simulated second);
2. a Pareto plot of every knob's error against its cost, the scene defaults marked, and
   one line per knob on why its default was chosen, from the numbers just measured;
3. how the cost of a step grows with blade width, lane length, grid extent and particle
   count (``soildoze.research.scaling``);
4. stiff and extreme cases of ``SoilDoze-v0`` (soils, time steps, blade faces through the
   FEE singularity, slammed blades): finite, no soil lost, no speed gained;
5. the terrain: trench-wall angles per preset and depth beside Culmann's limit, the
   repose of the piles (and particles) each preset leaves, and erosion's rounds and rate
   against the error of a settled wall and its cost per step (a Pareto table);
6. the cost of each subsystem (erosion, compaction, particles) on and off;
7. throughput of every registered id, one env and the native vector env at 1 and 2
   threads, beside Gymnasium's MuJoCo ``Ant-v5`` and ``HalfCheetah-v5`` when installed.

``--quick`` runs a reduced study in well under two minutes (the test suite runs it and
asserts the invariants, never the timings).
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import platform
import tempfile
import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import soildoze
from soildoze.research import bench, fidelity, scaling


@dataclass
class Case:
    """One stiff or extreme case and what it did.

    ``speed_bound`` is the most the machine may reach without gaining energy: the
    commanded speed plus what rolling down the whole relief of the terrain gives, ``sqrt(v^2
    + 2 g H)`` (its tracks brake only with the soil's grip, so a very weak soil lets it run
    down a mound's back faster than its belts).
    """

    name: str
    finite: bool
    ledger_drift: float
    max_speed: float
    speed_bound: float
    stalled_steps: int


SAND_KEYS = (
    ("particle_density_kg_m3 = 2650.0", "particle_density_kg_m3 = {rho:.1f}"),
    ("relative_density = 0.5", "relative_density = {rd}"),
    (
        "friction_table = [[0.50, 0.8693], [0.675, 0.7265], [0.85, 0.6009]]",
        "friction_table = [[0.50, {tan}], [0.85, {tan}]]",
    ),
    (
        "cohesion_table_pa = [[0.50, 2000.0], [0.85, 0.0]]",
        "cohesion_table_pa = [[0.50, {c}], [0.85, {c}]]",
    ),
)


def extreme_soil(folder: pathlib.Path, phi_deg: float, c_pa: float, gamma: float, rd: float) -> str:
    """A sand-like material with constant phi and c and moist unit weight ``gamma``."""
    text = soildoze.asset("soils/sand.toml")
    fill = {
        "rho": gamma * 1.675 / (9.81 * 1.05),
        "rd": rd,
        "tan": math.tan(math.radians(phi_deg)),
        "c": c_pa,
    }
    for old, new in SAND_KEYS:
        text = text.replace(old, new.format(**fill))
    path = folder / f"soil_phi{phi_deg}_c{c_pa:g}_g{gamma:g}_rd{rd}.toml"
    path.write_text(text)
    return str(path)


#: SoilDoze-v0's commanded speed, m/s (``task.speed_m_s``; the cases do not change it).
COMMANDED_SPEED = 0.8

# Slam the blade down at full rate, push, pitch to both stops, then lift out.
SLAM = ((-1.0, 0.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, 0.0))


def run_case(name: str, steps: int, **make: object) -> Case:
    """Runs the slam schedule on ``gym.make("SoilDoze-v0", **make)``."""
    env = gym.make("SoilDoze-v0", **make)
    _, info = env.reset(seed=4)
    total0 = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
    heights = env.unwrapped.sim.heights
    relief = float(heights.max() - heights.min())
    bound = math.sqrt(COMMANDED_SPEED**2 + 2 * 9.81 * relief)
    finite, drift, vmax, stalls = True, 0.0, 0.0, 0
    for k in range(steps):
        a = np.asarray(SLAM[min(k * len(SLAM) // steps, len(SLAM) - 1)], np.float32)
        obs, r, term, trunc, info = env.step(a)
        finite &= bool(
            np.all(np.isfinite(obs))
            and np.isfinite(r)
            and np.all(np.isfinite(info["blade_force_n"]))
        )
        total = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
        drift = max(drift, abs(total - total0) / total0)
        vmax = max(vmax, info["speed_m_s"])
        stalls += int(info["stalled"])
        if term or trunc:
            break
    return Case(name, finite, drift, vmax, bound, stalls)


def extreme_cases(quick: bool) -> list[Case]:
    """Soils, time steps and blade faces at and beyond their ranges."""
    steps = 120 if quick else 300
    soils = [(5, 0, 12_000, 0.0), (60, 0, 24_000, 1.0), (30, 200_000, 20_000, 0.5)]
    if not quick:
        soils += [(45, 50_000, 16_000, 1.0), (20, 100_000, 18_000, 0.0), (35, 0, 24_000, 0.0)]
    cases = []
    with tempfile.TemporaryDirectory() as tmp:
        for phi, c, g, rd in soils:
            path = extreme_soil(pathlib.Path(tmp), phi, c, g, rd)
            name = f"soil phi {phi} deg, c {c / 1000:g} kPa, gamma {g / 1000:g} kN/m3, Id {rd}"
            cases.append(run_case(name, steps, soil=path))
    for dt in (1 / 240, 1 / 20) if quick else (1 / 240, 1 / 120, 1 / 60, 1 / 30, 1 / 20):
        cases.append(run_case(f"dt 1/{round(1 / dt)} s", steps, dt_s=dt))
    for angle in (100.0, 159.0) if quick else (40.0, 80.0, 100.0, 124.0, 140.0, 159.0):
        cases.append(run_case(f"blade face {angle:g} deg", steps, **{"blade.angle_deg": angle}))
    return cases


class GradeRun(NamedTuple):
    """One lane of the scripted baseline in ``SoilDoze-v0``."""

    rms_error_m: float  # final RMS grade error
    wall_per_sim_s: float  # wall s per simulated s
    steps_per_s: float  # env steps per wall s
    heights: NDArray[np.float64]  # the final height grid
    ledger: float  # relative change of the soil ledger (domain + spilled) over the lane


def grade_run(**make: object) -> GradeRun:
    """Runs the scripted baseline over one lane of ``gym.make("SoilDoze-v0", **make)``.

    The time limit is twice the lane's steps at this setting (the registered 600 steps
    would cut a lane short at frame skips below 2).
    """
    lane_steps = gym.make("SoilDoze-v0", **make).unwrapped.lane_steps
    env = gym.make("SoilDoze-v0", max_episode_steps=2 * lane_steps, **make)
    sim = env.unwrapped.sim
    obs, info = env.reset(seed=2)
    total0 = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
    start, n = time.perf_counter(), 0
    while True:
        obs, _, term, trunc, info = env.step(soildoze.grade_controller(obs))
        n += 1
        if term or trunc:
            break
    wall = time.perf_counter() - start
    total = info["soil_solid_volume_m3"] + info["spilled_solid_volume_m3"]
    return GradeRun(
        info["rms_error_m"], wall / (n * sim.dt * sim.frame_skip), n / wall, sim.heights.copy(),
        abs(total - total0) / total0,
    )


def grade_runs(settings: list[dict[str, object]], repeats: int) -> list[GradeRun]:
    """:func:`grade_run` of every setting, timed in ``repeats`` interleaved rounds.

    Each round runs every setting once (the same episode each time); the fastest round
    counts, so a spell of load on a shared machine falls on all the settings.
    """
    runs = [grade_run(**make) for make in settings]
    for _ in range(repeats - 1):
        for i, make in enumerate(settings):
            again = grade_run(**make)
            if again.wall_per_sim_s < runs[i].wall_per_sim_s:
                runs[i] = runs[i]._replace(
                    wall_per_sim_s=again.wall_per_sim_s, steps_per_s=again.steps_per_s
                )
    return runs


@dataclass
class Setting:
    """One setting of a fidelity knob: its errors against the knob's finest and its cost."""

    value: Any
    label: str
    force_err: float  # relative error of the mean blade force (NaN: not measured)
    terrain_err: float  # RMS error of the final height grid, m
    ledger: float  # largest relative change of the soil ledger
    cost_ms: float  # wall ms per simulated s


@dataclass
class Knob:
    """A fidelity knob's settings, coarse to fine (the last is the reference)."""

    name: str
    where: str
    default: Any
    settings: list[Setting]

    def default_index(self) -> int | None:
        """Index of the scene's default among the settings (None: not measured)."""
        for i, s in enumerate(self.settings):
            if math.isclose(float(s.value), float(self.default), rel_tol=1e-9):
                return i
        return None


def frame_skip_study(quick: bool) -> tuple[Knob, list[tuple[int, float, float, float]]]:
    """Control frame skip under the scripted baseline, against frame skip 1.

    Returns:
        The knob (terrain error of the final grid over the whole map) and rows of
        (frame skip, |final RMS grade error - frame skip 1's|, terrain RMS m, wall per sim s).
    """
    skips, repeats = ([8, 4, 1], 1) if quick else ([16, 8, 4, 2, 1], 3)
    runs = grade_runs([{"task.frame_skip": k} for k in skips], repeats)
    finest = runs[-1]
    rows = [
        (k, abs(r.rms_error_m - finest.rms_error_m),
         fidelity.terrain_rms(r.heights, finest.heights), r.wall_per_sim_s)
        for k, r in zip(skips, runs, strict=True)
    ]
    settings = [
        Setting(k, str(k), float("nan"), terrain, r.ledger, cost * 1e3)
        for (k, _, terrain, cost), r in zip(rows, runs, strict=True)
    ]
    default = fidelity.scene_default("task.frame_skip", "soildoze_v0")
    return Knob("task.frame_skip", "SoilDoze-v0", default, settings), rows


def rig_knobs(rows: list[fidelity.Row]) -> list[Knob]:
    """The fidelity study's rows as knobs, each with its scene default."""
    knobs = []
    for name in dict.fromkeys(r.knob for r in rows):
        sel = [r for r in rows if r.knob == name]
        settings = [
            Setting(r.value, fidelity.fmt_value(name, r.value), r.ref_err, r.terrain_err,
                    r.ledger, r.cost_us / 1e3)
            for r in sel
        ]
        scene = fidelity.scene_of(name)
        knobs.append(Knob(name, scene, fidelity.scene_default(name), settings))
    return knobs


def _errors(s: Setting) -> str:
    """A setting's errors in words: the force's (when measured) and the terrain's."""
    force = "" if math.isnan(s.force_err) else f"force error {s.force_err:.1e}, "
    terrain = "terrain n/a" if math.isnan(s.terrain_err) else f"terrain error {s.terrain_err:.1e} m"
    return force + terrain


def _change(new: float, old: float, what: str, unit: str = "") -> str:
    """How much less (or more) error ``new`` has than ``old``; empty when either is NaN."""
    if math.isnan(new) or math.isnan(old):
        return ""
    return f"{abs(old - new):.1e}{unit} {'less' if new <= old else 'more'} {what}"


def reason(knob: Knob) -> str:
    """Why the default was chosen, in the measured numbers (one Markdown line)."""
    i = knob.default_index()
    shown = fidelity.fmt_value(knob.name, knob.default)
    head = f"- `{knob.name}` ({knob.where}), default {shown}"
    if i is None:
        return f"{head}: not among the settings measured."
    s = knob.settings[i]
    line = f"{head}: {_errors(s)} at {s.cost_ms:,.1f} ms per simulated s"
    if i + 1 < len(knob.settings):
        n = knob.settings[i + 1]
        gains = [_change(n.force_err, s.force_err, "force error"),
                 _change(n.terrain_err, s.terrain_err, "terrain error", " m")]
        gained = " and ".join(g for g in gains if g) or "no error measured"
        ratio = n.cost_ms / s.cost_ms
        line += f"; the next finer setting, {n.label}, costs {ratio:.2f}x for {gained}"
    else:
        line += " (the finest measured, so the reference)"
    if i > 0:
        c = knob.settings[i - 1]
        line += (f"; the next coarser, {c.label}, costs {c.cost_ms / s.cost_ms:.2f}x with "
                 f"{_errors(c)}")
    return line + "."


def pareto_plot(knobs: list[Knob], path: pathlib.Path) -> None:
    """Saves error against cost for every knob, the scene defaults ringed.

    Two panels: the blade force's error (rig knobs) and the final terrain's (every knob).
    Each knob's finest setting is its reference (error 0): drawn on the panel's floor.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6))
    panels = (("force_err", "relative error of the mean blade force"),
              ("terrain_err", "RMS error of the final terrain, m"))
    for ax, (field, ylabel) in zip(axes, panels, strict=True):
        values = [getattr(s, field) for k in knobs for s in k.settings]
        positive = [v for v in values if v > 0 and math.isfinite(v)]
        floor = min(positive) / 4 if positive else 1e-6
        for n, knob in enumerate(knobs):
            pts = [(s, e) for s in knob.settings if math.isfinite(e := getattr(s, field))]
            if not pts:
                continue
            cost = [s.cost_ms for s, _ in pts]
            err = [max(e, floor) for _, e in pts]
            (line,) = ax.plot(cost, err, marker="osD^vP<>"[n % 8], color=f"C{n % 10}",
                              label=f"{knob.name} ({knob.where})")
            for (s, _), c, e in zip(pts, cost, err, strict=True):
                ax.annotate(s.label, (c, e), textcoords="offset points", xytext=(4, 4), fontsize=7)
            i = knob.default_index()
            if i is not None and math.isfinite(getattr(knob.settings[i], field)):
                d = knob.settings[i]
                ax.plot(d.cost_ms, max(getattr(d, field), floor), marker="o", ms=14, mfc="none",
                        mec=line.get_color(), mew=2)
        ax.axhline(floor, color="grey", lw=0.6, ls=":")
        ax.annotate("error 0: the knob's finest setting (its reference)", (0.01, 0.01),
                    xycoords="axes fraction", fontsize=7, color="grey")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("cost, ms of wall time per simulated second")
        ax.set_ylabel(ylabel + " (vs the knob's finest)")
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle("SoilDoze: error against run time; ringed: the scene's default")
    fig.tight_layout(rect=(0.0, 0.1, 1.0, 1.0))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def subsystem_costs(repeats: int = 1) -> list[tuple[str, float, float]]:
    """(subsystem, env steps/s off, on) under the scripted baseline, fastest of ``repeats``."""
    names = ("erosion", "compaction", "particles")
    base, *on = grade_runs([{}, *({name: True} for name in names)], repeats)
    return [(name, base.steps_per_s, r.steps_per_s) for name, r in zip(names, on, strict=True)]


# --- Terrain: trench walls, pile repose, erosion's cost against its accuracy -------------

#: Presets of the terrain section, in the order of their tables.
PRESETS = ("clay", "loam", "sand", "gravel")


@dataclass
class Wall:
    """The steepest side wall of a trench cut in undisturbed soil, after erosion settled it.

    ``culmann_deg`` is the limit-equilibrium angle a face of the trench's height stands at
    (Culmann's plane slip through the toe, at the stratum's ``c``, ``phi`` and ``gamma``;
    not below the loose soil's repose, as the erosion module holds it); ``grid_deg`` is
    the steepest a 2x2-cell plane fit can see of a vertical step of that height on that grid
    (``atan(H / cell)``), so the measured angle is expected at the lesser of the two.
    """

    soil: str
    depth_m: float
    critical_height_m: float
    culmann_deg: float
    grid_deg: float
    measured_deg: float
    ledger: float


@dataclass
class Pile:
    """The loose pile a cut leaves, after erosion settled it, against its repose angle."""

    soil: str
    particles: bool
    repose_deg: float
    measured_deg: float
    ledger: float


@dataclass
class ErosionSetting:
    """One erosion setting: its wall angle error after a fixed settling time, and its cost."""

    max_iterations: int
    rate: float
    error_deg: float
    us_per_step: float
    default: bool
    pareto: bool = False


def culmann_angle(height_m: float, c_pa: float, phi: float, gamma: float) -> float:
    """The steepest face angle (rad) of height ``height_m`` that stands, by Culmann.

    A face of angle ``beta`` stands while ``H <= (4 c / gamma) sin(beta) cos(phi) / (1 -
    cos(beta - phi))``, the bound falling with ``beta``: pi/2 below the critical height
    ``4 c / gamma tan(45 deg + phi / 2)``, ``phi`` when ``c = 0``.
    """
    if c_pa <= 0.0:
        return phi

    def limit(beta: float) -> float:
        return 4.0 * c_pa / gamma * math.sin(beta) * math.cos(phi) / (1.0 - math.cos(beta - phi))

    if limit(math.pi / 2) >= height_m:
        return math.pi / 2
    lo, hi = phi + 1e-9, math.pi / 2  # limit(lo) is unbounded, limit(hi) < height
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if limit(mid) >= height_m else (lo, mid)
    return lo


def critical_height(c_pa: float, phi: float, gamma: float) -> float:
    """Culmann's critical height of a vertical cut, ``4 c / gamma tan(45 deg + phi / 2)``, m."""
    return 4.0 * c_pa / gamma * math.tan(math.pi / 4 + phi / 2)


def face_angles(heights: NDArray[np.float64], cell: float) -> NDArray[np.float64]:
    """Angle (deg) of the plane fitted through each 2x2 block of cell centres, ``(ny-1, nx-1)``."""
    h = np.asarray(heights, np.float64)
    gx = ((h[:-1, 1:] - h[:-1, :-1]) + (h[1:, 1:] - h[1:, :-1])) / (2 * cell)
    gy = ((h[1:, :-1] - h[:-1, :-1]) + (h[1:, 1:] - h[:-1, 1:])) / (2 * cell)
    return np.degrees(np.arctan(np.hypot(gx, gy)))


def _ledger_change(rig: soildoze.BladeRig, total0: float) -> float:
    ledger = rig.ledger()
    return abs(ledger["total"] - total0) / total0


def _terrain_rig(soil: str, depth: float, quick: bool, **extra: object) -> soildoze.BladeRig:
    """A flat ground of one soil (blade_fee's), erosion on, sized for a ``depth`` m trench."""
    cell = 0.1 if quick else 0.05
    # A c = 0 wall of height H runs out H / tan(repose) on either side of the blade.
    width = 1.0 + 2.0 * (1.5 * depth / math.tan(math.radians(30.0)) + 0.3)
    overrides: dict[str, object] = {
        "erosion": True,
        "erosion.max_iterations": 50,
        "erosion.rate": 0.5,
        "grid.length_m": round(3.0 + 3.0 * depth + 2.0 * (1.0 + 3.0 * depth) ** 0.5 + 2.0, 1),
        "grid.width_m": round(width, 1),
        "grid.cell_size_m": cell,
        "grid.bedrock_depth_m": depth + 1.0,
        "blade.width_m": 1.0,
        "blade.height_m": max(0.6, depth + 0.2),
        "blade.slices": 5,
    }
    overrides.update(extra)
    return soildoze.BladeRig("blade_fee", soil=soil, seed=0, **overrides)  # type: ignore[arg-type]


def _settle(rig: soildoze.BladeRig, seconds: float) -> float:
    """Lifts the blade clear and backs it off the grid; erosion works for ``seconds``.

    Returns the wall time per physics step, us.
    """
    start = time.perf_counter()
    rig.run(depth=-1.0, speed=-10.0, duration=seconds, reset=False)
    return (time.perf_counter() - start) / max(1, round(seconds / rig.dt)) * 1e6


def _back_wall_deg(rig: soildoze.BladeRig, depth: float) -> float:
    """The steepest 2x2-cell face of the wall where the blade went in, degrees.

    Across the middle of the blade's width only: its ends carry the windrows, which spill
    into the trench.
    """
    cell = rig.cell_size
    x0 = rig.scene_config["blade"]["start_x_m"]
    ox, oy = rig.origin
    faces = face_angles(rig.heights, cell)
    ny, nx = faces.shape
    xc = ox + (np.arange(nx) + 1.0) * cell
    yc = (np.arange(ny) + 1.0) * cell - 0.5 * rig.heights.shape[0] * cell
    run = depth / math.tan(math.radians(25.0))
    back = (xc > x0 - run - 2 * cell) & (xc < x0 + 2 * cell)
    middle = np.abs(yc) < 0.3
    return float(faces[np.ix_(middle, back)].max())


def trench_wall(soil: str, depth: float, quick: bool, settle_s: float = 3.0,
                **extra: object) -> tuple[Wall, float]:
    """Cuts a trench ``depth`` deep in undisturbed ``soil`` and measures its settled wall.

    The trench is 1 + 3 depth m long, so that the pile left at its end does not run back
    to where it began; erosion settles it for ``settle_s``; the wall measured is the one
    where the blade went in.

    Returns the wall and the settling's wall time per physics step, us.
    """
    rig = _terrain_rig(soil, depth, quick, **extra)
    total0 = rig.ledger()["total"]
    rig.run(depth=depth, speed=0.5, duration=(1.0 + 3.0 * depth) / 0.5)
    us = _settle(rig, settle_s)
    mat = soildoze.SoilMaterial.preset(soil)
    props = mat.properties(mat.relative_density)
    phi, c, gamma = props["friction_angle"], props["cohesion"], props["unit_weight"]
    culmann = max(culmann_angle(depth, c, phi, gamma), mat.angle_of_repose)
    cell = rig.cell_size
    wall = Wall(soil, depth, critical_height(c, phi, gamma), math.degrees(culmann),
                math.degrees(math.atan(depth / cell)), _back_wall_deg(rig, depth),
                _ledger_change(rig, total0))
    return wall, us


def trench_walls(quick: bool) -> list[Wall]:
    """:func:`trench_wall` of every preset at 0.2, 0.5, 1 and 2 m (quick: 0.2 and 0.5 m)."""
    depths = (0.2, 0.5) if quick else (0.2, 0.5, 1.0, 2.0)
    return [trench_wall(s, d, quick)[0] for s in PRESETS for d in depths]


def _pile_run(soil: str, particles: bool, quick: bool, settle_s: float,
              **extra: object) -> tuple[float, float, float]:
    """Cuts 0.1 m deep, leaves the pile on flat ground and lets erosion settle it.

    The cut runs 2 m (quick: 1 m) in ``soil``; the blade's pile (or its particles) is left
    on the ground ahead of it; erosion works for ``settle_s``. Returns the steepest
    2x2-cell face beyond the cut (degrees), the wall time per physics step of the whole run
    (us) and the soil ledger's relative change.
    """
    overrides: dict[str, object] = {
        "erosion": True, "erosion.max_iterations": 50, "erosion.rate": 0.5,
        "grid.length_m": 5.0, "grid.width_m": 3.0, "grid.cell_size_m": 0.1 if quick else 0.05,
        "blade.width_m": 1.0, "blade.slices": 5,
    }
    if particles:
        overrides["particles"] = True
    overrides.update(extra)
    rig = soildoze.BladeRig("blade_fee", soil=soil, seed=0, **overrides)  # type: ignore[arg-type]
    total0 = rig.ledger()["total"]
    distance = 1.0 if quick else 2.0
    start = time.perf_counter()
    out = rig.run(depth=0.1, speed=0.5, duration=distance / 0.5)
    rig.run(depth=-1.0, speed=-10.0, duration=settle_s, reset=False)
    us = (time.perf_counter() - start) / (round(distance / 0.5 / rig.dt) + round(settle_s / rig.dt))
    cell = rig.cell_size
    ox, _ = rig.origin
    faces = face_angles(rig.heights, cell)
    xc = ox + (np.arange(faces.shape[1]) + 1.0) * cell
    beyond = xc > float(out["x"][-1]) + 0.1
    return float(faces[:, beyond].max()), us * 1e6, _ledger_change(rig, total0)


def pile_repose(soil: str, particles: bool, quick: bool) -> Pile:
    """The settled pile a 0.1 m cut leaves on flat ``soil``, against its angle of repose.

    With ``particles`` the carved soil becomes particles, which merge into the grid as
    loose soil once at rest.
    """
    measured, _, ledger = _pile_run(soil, particles, quick, 3.0 if particles else 2.0)
    mat = soildoze.SoilMaterial.preset(soil)
    return Pile(soil, particles, math.degrees(mat.angle_of_repose), measured, ledger)


def pile_reposes(quick: bool) -> list[Pile]:
    """:func:`pile_repose` of every preset, with the surcharge pile and (not quick) particles."""
    piles = [pile_repose(s, False, quick) for s in PRESETS]
    if not quick:
        piles += [pile_repose(s, True, quick) for s in PRESETS]
    return piles


def erosion_pareto(quick: bool) -> list[ErosionSetting]:
    """Erosion's rounds per step and rate against the error of a freshly dumped pile.

    Each setting cuts the same 0.1 m in sand (:func:`_pile_run`), dumps the pile and lets
    it settle for 0.25 s; the error is its steepest face's distance from where 50 rounds
    at rate 0.5 leave it after 2 s (the settled pile), the cost the wall time per physics
    step of the cut and the settling together (erosion runs during the cut too), the
    fastest of three interleaved rounds (quick: one). A
    setting is Pareto-optimal when no other is at once no dearer and more accurate.
    """
    settings = [(1, 0.4), (1, 0.5), (4, 0.5), (50, 0.5)] if quick else \
        [(1, 0.2), (1, 0.4), (1, 0.5), (2, 0.5), (4, 0.5), (8, 0.5), (50, 0.5)]
    default = (int(fidelity.scene_default("erosion.max_iterations")),
               float(fidelity.scene_default("erosion.rate")))
    settled, _, _ = _pile_run("sand", False, quick, 2.0)
    out = []
    # Interleaved rounds, the fastest of each setting counting: a spell of load on a shared
    # machine falls on all of them.
    for round_ in range(1 if quick else 3):
        for k, (iters, rate) in enumerate(settings):
            angle, us, _ = _pile_run("sand", False, quick, 0.25, **{
                "erosion.max_iterations": iters, "erosion.rate": rate})
            if round_ == 0:
                out.append(ErosionSetting(iters, rate, abs(angle - settled), us,
                                          (iters, rate) == default))
            else:
                out[k].us_per_step = min(out[k].us_per_step, us)
    for s in out:
        s.pareto = not any(o.us_per_step <= s.us_per_step and o.error_deg < s.error_deg
                           for o in out if o is not s)
    return out


@dataclass
class TerrainStudy:
    """The terrain section's measurements."""

    walls: list[Wall]
    piles: list[Pile]
    erosion: list[ErosionSetting]

    def ledger(self) -> float:
        """The largest relative change of the soil ledger over every run."""
        return max(x.ledger for x in [*self.walls, *self.piles])


def terrain_study(quick: bool) -> TerrainStudy:
    """Trench walls, pile repose and erosion's Pareto table (quick: 0.1 m cells, fewer runs)."""
    return TerrainStudy(trench_walls(quick), pile_reposes(quick), erosion_pareto(quick))


def terrain_section(study: TerrainStudy) -> list[str]:
    """The report's terrain section, as Markdown lines."""
    walls, piles, settings = study.walls, study.piles, study.erosion
    lines = [
        "## Terrain: trench walls, pile repose, erosion's cost against its accuracy",
        "",
        "Flat ground of one preset at its own density (`blade_fee` with erosion on, 50 rounds "
        "a step at rate 0.5, so each settles within the time given), a 1 m blade. **Trench "
        "walls**: a trench cut at the depth `H` given, `1 + 3 H` m long, erosion for 3 s, the "
        "steepest 2x2-cell face of the wall where the blade went in (across the middle 0.6 m "
        "of the blade: its ends carry the windrows, which spill into the trench); beside it "
        "Culmann's angle for a face of that height "
        "(`python -m soildoze.research.report`, `terrain_section`; not below the loose soil's "
        "repose, as `terrain/erosion.rs` holds it) and the steepest a 2x2 fit can see of a "
        "vertical step on that grid, `atan(H / cell)`.",
        "",
        "| soil | depth m | H_c m | Culmann deg | grid limit deg | measured deg | ledger |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {w.soil} | {w.depth_m:g} | {w.critical_height_m:.2f} | {w.culmann_deg:.1f} | "
        f"{w.grid_deg:.1f} | {w.measured_deg:.1f} | {w.ledger:.1e} |"
        for w in walls
    ]
    lines += [
        "",
        "**Pile repose**: a 0.1 m cut, the pile (or the particles) left on flat ground ahead "
        "of it, erosion for 2 s (particles: 3 s, merged into the grid as loose soil), the "
        "steepest 2x2-cell face beyond the cut, against the preset's `angle_of_repose_deg`.",
        "",
        "| soil | carved soil | repose deg | measured deg | ledger |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {p.soil} | {'particles' if p.particles else 'pile'} | {p.repose_deg:.1f} | "
        f"{p.measured_deg:.1f} | {p.ledger:.1e} |"
        for p in piles
    ]
    lines += [
        "",
        "**Erosion: cost against accuracy** (the sand pile above, 0.25 s after it was dumped; "
        "error of its steepest face against the pile settled for 2 s at 50 rounds; cost per "
        "physics step of the cut and the settling; `default`: `blade_default`'s setting).",
        "",
        "| max_iterations | rate | pile face error deg | us per step | |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {s.max_iterations} | {s.rate:g} | {s.error_deg:.2f} | {s.us_per_step:,.0f} | "
        f"{'Pareto' if s.pareto else ''}{' default' if s.default else ''} |"
        for s in settings
    ]
    lines.append("")
    return lines


def machine() -> str:
    """The CPU model and core count, as the report's header names them."""
    model = platform.processor() or platform.machine()
    cpuinfo = pathlib.Path("/proc/cpuinfo")
    if cpuinfo.exists():
        names = [ln.split(":", 1)[1].strip() for ln in cpuinfo.read_text().splitlines()
                 if ln.startswith("model name")]
        model = names[0] if names else model
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}"


def main(argv: list[str] | None = None) -> None:
    """Runs the study and writes the report."""
    parser = argparse.ArgumentParser(prog="python -m soildoze.research.report",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a reduced study (< 2 min)")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/report"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    seconds = 0.5 if args.quick else 3.0
    started, load0 = time.perf_counter(), os.getloadavg()[0]
    parts = [
        "# SoilDoze report",
        "",
        f"`python -m soildoze.research.report{' --quick' if args.quick else ''}` on {machine()}; "
        f"1-minute load average {load0:.1f} at the start.",
        "",
    ]

    rows = fidelity.study(
        fidelity.QUICK_KNOBS if args.quick else fidelity.KNOBS,
        0.5 if args.quick else 4.0,
        repeats=1 if args.quick else 5,
    )
    fidelity.plot(rows, args.out / "fidelity.png")
    parts += [
        "## Error against run time: soil-model knobs (blade rig)",
        "",
        fidelity.table(rows),
        "",
        "![force error against cost](fidelity.png)",
        "",
    ]
    skip_knob, skips = frame_skip_study(args.quick)
    parts += [
        "## Error against run time: control frame skip (SoilDoze-v0, scripted baseline)",
        "",
        "| frame skip | final RMS grade error vs frame skip 1 (m) | terrain_rms_m | "
        "ledger | wall s per simulated s |",
        "|---|---|---|---|---|",
    ]
    parts += [
        f"| {k} | {err:.2e} | {terrain:.1e} | {s.ledger:.1e} | {cost:.4f} |"
        for (k, err, terrain, cost), s in zip(skips, skip_knob.settings, strict=True)
    ]
    knobs = [*rig_knobs(rows), skip_knob]
    pareto_plot(knobs, args.out / "pareto.png")
    parts += [
        "",
        "## Pareto: error against cost, the defaults and why",
        "",
        "![error against cost, every knob, the defaults ringed](pareto.png)",
        "",
        "Each knob alone, the others at the scene's values; errors against the knob's finest "
        "setting, cost in wall time per simulated second (the rig's or the env's).",
        "",
    ]
    parts += [reason(k) for k in knobs]
    parts.append("")

    points = scaling.study(args.quick)
    scaling.plot(points, args.out / "scaling.png")
    parts += [
        "## Cost scaling: what a step touches, not the map's size",
        "",
        scaling.table(points),
        "",
        "![step cost against what it touches](scaling.png)",
        "",
    ]

    cases = extreme_cases(args.quick)
    parts += [
        "## Stiff and extreme cases (SoilDoze-v0, blade slammed, pushed, pitched to its stops)",
        "",
        "| case | finite | ledger drift | max speed (bound), m/s | stalled steps |",
        "|---|---|---|---|---|",
    ]
    parts += [
        f"| {c.name} | {'yes' if c.finite else 'NO'} | {c.ledger_drift:.1e} | "
        f"{c.max_speed:.3f} ({c.speed_bound:.2f}) | {c.stalled_steps} |"
        for c in cases
    ]
    parts.append("")

    terrain = terrain_study(args.quick)
    parts += terrain_section(terrain)

    costs = subsystem_costs(1 if args.quick else 3)
    parts += [
        "## Subsystems on and off (env steps/s, scripted baseline)",
        "",
        "| subsystem | off (the default scene) | on |",
        "|---|---|---|",
    ]
    parts += [f"| {n} | {off:,.0f} | {on:,.0f} |" for n, off, on in costs]
    parts.append("")

    rates = bench.single_env_rates(seconds)
    parts += ["## Throughput (random actions)", "", "| env | steps/s, one env |", "|---|---|"]
    parts += [
        f"| {k} | {'not installed' if v is None else f'{v:,.0f}'} |" for k, v in rates.items()
    ]
    parts += ["", "| vector env, 8 sub-envs | 1 thread | 2 threads |", "|---|---|---|"]
    for env_id in soildoze.ENV_IDS:
        one, two = bench.vector_rates(env_id, 8, (1, 2), seconds)
        parts.append(f"| {env_id} | {one:,.0f} | {two:,.0f} ({two / one:.2f}x) |")
    parts += [
        "",
        f"The study took {time.perf_counter() - started:.0f} s of wall time; 1-minute load "
        f"average {os.getloadavg()[0]:.1f} at the end (timings on a loaded machine are slower "
        "and noisier; the errors and invariants do not depend on it).",
    ]
    text = "\n".join(parts) + "\n"
    (args.out / "report.md").write_text(text)
    print(text)
    bad = [
        c.name
        for c in cases
        if not c.finite or c.ledger_drift > 1e-9 or c.max_speed > c.speed_bound
    ]
    if max(s.ledger for k in knobs for s in k.settings) > 1e-9:
        bad.append("the fidelity study's soil ledger")
    if terrain.ledger() > 1e-9:
        bad.append("the terrain study's soil ledger")
    if bad:
        raise SystemExit(f"invariants broken in: {bad}")
    print(f"wrote {args.out / 'report.md'}")


if __name__ == "__main__":
    main()
