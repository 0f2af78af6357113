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
5. the cost of each subsystem (erosion, compaction, particles) on and off;
6. throughput of every registered id, one env and the native vector env at 1 and 2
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
        one, two = (bench.vector_rate(env_id, 8, t, seconds) for t in (1, 2))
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
    if bad:
        raise SystemExit(f"invariants broken in: {bad}")
    print(f"wrote {args.out / 'report.md'}")


if __name__ == "__main__":
    main()
