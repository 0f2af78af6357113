"""How the cost of a step grows with what it touches.

Run as ``python -m soildoze.research.scaling [--quick]``.

Each case grows one quantity, everything else at the scene's value, and times a step:

* ``blade width`` (``blade.width_m`` of ``SoilDozeBlade-v0``): the blade cuts, and the lane
  holds, more cells; the cost should grow with it;
* ``lane length`` (``task.lane_end_x_m``, the grid lengthened with the lane): the blade
  touches the same cells per step, so the cost of a step should not grow;
* ``grid extent`` (``grid.length_m`` and ``grid.width_m`` at the scene's 0.1 m cells, the
  lane fixed; mounds and ruts off, so the lane's ground is the same in every case):
  nothing the blade touches changes, so the cost should stay flat;
* ``particles`` (``particles.radius_m`` of the ``blade_particles`` rig, whose 1/60 s step
  reports the particles alive; the env does not): the cost should grow with their count.

An env step is timed alone (not the scripted baseline that chooses its action), over the
first steps of the lane, the fastest of a few repeats (the machine is shared). Prints a
Markdown table and saves ``scaling.md`` and ``scaling.png`` into ``--out`` (default
``out/scaling``).
"""

from __future__ import annotations

import argparse
import math
import pathlib
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import soildoze
from soildoze.research import fidelity

#: The point-mass carrier's lane: its blade width is the scene's (the CTL's is its vehicle's).
ENV_SCENE = "soildoze_blade_v0"


@dataclass
class Point:
    """One case's setting and its cost."""

    case: str
    value: float
    unit: str
    size: float  # the quantity grown, relative to the scene's own (1 = the scene)
    grid_cells: int
    us_per_step: float
    particles: float = float("nan")  # mean particles alive (particle case only)


def time_env(env: gym.Env[Any, Any], steps: int) -> float:
    """Mean wall time of one env step, s, over ``steps`` steps of the scripted baseline.

    Only ``env.step`` is timed, not the baseline choosing the action; the episode starts
    from seed 2 and may end early.
    """
    obs, _ = env.reset(seed=2)
    spent, n = 0.0, 0
    for _ in range(steps):
        action = soildoze.grade_controller(obs)
        start = time.perf_counter()
        obs, _, term, trunc, _ = env.step(action)
        spent += time.perf_counter() - start
        n += 1
        if term or trunc:
            break
    return spent / n


def env_settings(quick: bool) -> list[tuple[str, float, str, float, dict[str, Any]]]:
    """(case, value, unit, size vs the scene's, gym.make overrides) of every env case."""
    width = float(fidelity.scene_default("blade.width_m", ENV_SCENE))
    start = float(fidelity.scene_default("task.lane_start_x_m", ENV_SCENE))
    end = float(fidelity.scene_default("task.lane_end_x_m", ENV_SCENE))
    length = float(fidelity.scene_default("grid.length_m", ENV_SCENE))
    grid_w = float(fidelity.scene_default("grid.width_m", ENV_SCENE))
    lane, margin = end - start, length - end
    out: list[tuple[str, float, str, float, dict[str, Any]]] = []
    for w in (1.0, 2.0) if quick else (0.5, 1.0, 2.0, 3.5):
        out.append(("blade width", w, "m", w / width, {"blade.width_m": w}))
    for k in (1, 2) if quick else (0.5, 1, 2, 4):
        make = {"task.lane_end_x_m": start + k * lane, "grid.length_m": start + k * lane + margin}
        out.append(("lane length", k * lane, "m", k, make))
    flat = {"terrain.mounds.count": 0, "terrain.ruts.count": 0}
    for k in (1, 2) if quick else (1, 2, 4):
        make = {**flat, "grid.length_m": k * length, "grid.width_m": k * grid_w}
        out.append(("grid extent", k * k, "x the scene's area", k * k, make))
    return out


def env_cases(quick: bool) -> list[Point]:
    """Blade width, lane length and grid extent of ``SoilDozeBlade-v0``.

    Every case's env is built first, then the cases are timed in turn, ``repeats`` rounds
    (the fastest round counts), so a spell of load on the shared machine falls on all of
    them rather than on one.
    """
    # 150 steps: the shortest lane (8 m at 0.8 m/s, 15 steps/s), so every case covers the
    # same ground.
    steps, repeats = (40, 1) if quick else (150, 10)
    settings = env_settings(quick)
    envs = [gym.make("SoilDozeBlade-v0", **make) for *_, make in settings]
    time_env(envs[0], steps)  # warm up (the first steps of a process are slower)
    best = [math.inf] * len(envs)
    for _ in range(repeats):
        for i, env in enumerate(envs):
            best[i] = min(best[i], time_env(env, steps))
    points = []
    for (case, value, unit, size, _), env, t in zip(settings, envs, best, strict=True):
        cells = int(env.unwrapped.sim.heights.size)
        points.append(Point(case, value, unit, size, cells, t * 1e6))
        env.close()
    return points


def particle_cases(quick: bool) -> list[Point]:
    """The ``blade_particles`` rig's 1/60 s step against the particles alive.

    Timed in rounds as :func:`env_cases` does (each run regenerates the same terrain).
    """
    radii = (0.07, 0.05) if quick else (0.07, 0.05, 0.035, 0.025)
    duration, repeats = (0.5, 1) if quick else (3.0, 2)
    rigs = [soildoze.BladeRig(fidelity.PARTICLE_SCENE, seed=0, **{"particles.radius_m": r})
            for r in radii]
    best = [math.inf] * len(rigs)
    runs: list[dict[str, Any]] = [{} for _ in rigs]
    for _ in range(repeats):
        for i, rig in enumerate(rigs):
            start = time.perf_counter()
            runs[i] = rig.run(depth=fidelity.DEPTH_M, speed=fidelity.SPEED_M_S, duration=duration)
            best[i] = min(best[i], (time.perf_counter() - start) / len(runs[i]["t"]))
    alive = [float(np.mean(run["particles"])) for run in runs]
    count0 = max(alive[0], 1.0)
    return [
        Point("particles", r, "m radius", a / count0, int(rig.heights.size), t * 1e6, a)
        for r, rig, t, a in zip(radii, rigs, best, alive, strict=True)
    ]


def study(quick: bool) -> list[Point]:
    """Every case, env cases first."""
    return env_cases(quick) + particle_cases(quick)


def slope(points: list[Point]) -> float:
    """Log-log slope of cost against the quantity grown: ~0 flat, ~1 proportional."""
    x = np.log([p.size for p in points])
    y = np.log([p.us_per_step for p in points])
    if np.ptp(x) == 0:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0])


def cases(points: list[Point]) -> dict[str, list[Point]]:
    """The points grouped by case, in the order measured."""
    out: dict[str, list[Point]] = {}
    for p in points:
        out.setdefault(p.case, []).append(p)
    return out


def table(points: list[Point]) -> str:
    """The Markdown table: every point, then one line of growth per case."""
    lines = [
        "| case | value | relative size | grid cells | particles alive | us per step | "
        "cost vs first |",
        "|---|---|---|---|---|---|---|",
    ]
    for case, group in cases(points).items():
        first = group[0].us_per_step
        for p in group:
            alive = "-" if np.isnan(p.particles) else f"{p.particles:,.0f}"
            value = f"{p.value:g} {p.unit}"
            lines.append(
                f"| {case} | {value} | {p.size:.2f}x | {p.grid_cells:,} | {alive} | "
                f"{p.us_per_step:,.0f} | {p.us_per_step / first:.2f}x |"
            )
    lines += ["", "| case | quantity grown | step cost grew | log-log slope |", "|---|---|---|---|"]
    for case, group in cases(points).items():
        grown = group[-1].size / group[0].size
        cost = group[-1].us_per_step / group[0].us_per_step
        lines.append(f"| {case} | {grown:.1f}x | {cost:.2f}x | {slope(group):.2f} |")
    return "\n".join(lines)


def plot(points: list[Point], path: pathlib.Path) -> None:
    """Saves step cost against the quantity grown (log-log, both relative to the first)."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    top = 1.0
    for case, group in cases(points).items():
        x0, y0 = group[0].size, group[0].us_per_step
        x = [p.size / x0 for p in group]
        y = [p.us_per_step / y0 for p in group]
        top = max(top, *x)
        where = "blade_particles rig" if case == "particles" else "SoilDozeBlade-v0"
        ax.plot(x, y, marker="o", label=f"{case} ({where})")
    ref = np.geomspace(1.0, top, 20)
    ax.plot(ref, ref, "k:", lw=1, label="proportional")
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="flat")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("quantity grown, relative to the smallest case")
    ax.set_ylabel("wall time per step, relative")
    ax.set_title("SoilDoze: step cost against what it touches")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """Runs the cases and writes the table and the plot."""
    parser = argparse.ArgumentParser(prog="python -m soildoze.research.scaling",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two settings per case, short runs")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/scaling"))
    args = parser.parse_args(argv)
    points = study(args.quick)
    text = table(points)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scaling.md").write_text(text + "\n")
    plot(points, args.out / "scaling.png")
    print(f"\nwrote {args.out / 'scaling.md'} and {args.out / 'scaling.png'}")


if __name__ == "__main__":
    main()
