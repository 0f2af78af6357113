"""The accuracy, stability and performance report: ``python -m soildoze.report [--quick]``.

Writes ``report.md`` and PNG plots into ``--out`` (default ``out/report``):

1. error against run time of the soil model's fidelity knobs (``soildoze.fidelity``) and
   of the env's control frame skip (final grade error of the scripted baseline against
   the finest setting, wall time per simulated second);
2. stiff and extreme cases of ``SoilDoze-v0`` (soils, time steps, blade faces through the
   FEE singularity, slammed blades): finite, no soil lost, no speed gained;
3. the cost of each subsystem (erosion, compaction, particles) on and off;
4. throughput of every registered id, one env and the native vector env at 1 and 2
   threads, beside Gymnasium's MuJoCo ``Ant-v5`` and ``HalfCheetah-v5`` when installed.

``--quick`` runs a reduced study in well under two minutes (the test suite runs it and
asserts the invariants, never the timings).
"""

from __future__ import annotations

import argparse
import math
import pathlib
import tempfile
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import soildoze
from soildoze import bench, fidelity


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


def grade_run(steps_per_s: float | None = None, **make: object) -> tuple[float, float, float]:
    """Scripted baseline over one lane: (final RMS grade error, wall s per sim s, steps/s)."""
    env = gym.make("SoilDoze-v0", **make)
    obs, _ = env.reset(seed=2)
    sim = env.unwrapped.sim
    start, n = time.perf_counter(), 0
    while True:
        obs, _, term, trunc, info = env.step(soildoze.grade_controller(obs))
        n += 1
        if term or trunc:
            break
    wall = time.perf_counter() - start
    return info["rms_error_m"], wall / (n * sim.dt * sim.frame_skip), n / wall


def frame_skip_study(quick: bool) -> list[tuple[int, float, float]]:
    """(frame skip, |RMS error - finest's|, wall per sim s) under the scripted baseline."""
    skips = [8, 4, 1] if quick else [16, 8, 4, 2, 1]
    runs = [(k, *grade_run(**{"task.frame_skip": k})[:2]) for k in skips]
    finest = runs[-1][1]
    return [(k, abs(rms - finest), cost) for k, rms, cost in runs]


def subsystem_costs() -> list[tuple[str, float, float]]:
    """(subsystem, env steps/s off, on) under the scripted baseline."""
    base = grade_run()[2]
    return [
        (name, base, grade_run(**{name: True})[2])
        for name in ("erosion", "compaction", "particles")
    ]


def main(argv: list[str] | None = None) -> None:
    """Runs the study and writes the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a reduced study (< 2 min)")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/report"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    seconds = 0.5 if args.quick else 3.0
    parts = [
        "# SoilDoze report",
        "",
        f"`python -m soildoze.report{' --quick' if args.quick else ''}`",
        "",
    ]

    rows = fidelity.study(
        fidelity.QUICK_KNOBS if args.quick else fidelity.KNOBS, 0.5 if args.quick else 4.0
    )
    fidelity.plot(rows, args.out / "fidelity.png")
    parts += [
        "## Error against run time: soil-model knobs (blade rig)",
        "",
        fidelity.table(rows),
        "",
        "![error against cost](fidelity.png)",
        "",
    ]
    skips = frame_skip_study(args.quick)
    parts += [
        "## Error against run time: control frame skip (SoilDoze-v0, scripted baseline)",
        "",
        "| frame skip | final RMS grade error vs frame skip 1 (m) | wall s per simulated s |",
        "|---|---|---|",
    ]
    parts += [f"| {k} | {err:.2e} | {cost:.4f} |" for k, err, cost in skips]
    parts += [
        "",
        "The registered envs use 4 (15 Hz control).",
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

    costs = subsystem_costs()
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
    text = "\n".join(parts) + "\n"
    (args.out / "report.md").write_text(text)
    print(text)
    bad = [
        c.name
        for c in cases
        if not c.finite or c.ledger_drift > 1e-9 or c.max_speed > c.speed_bound
    ]
    if bad or max(r.ledger for r in rows) > 1e-9:
        raise SystemExit(f"invariants broken in: {bad or 'the fidelity study ledger'}")
    print(f"wrote {args.out / 'report.md'}")


if __name__ == "__main__":
    main()
