"""Error against run time of the soil model's fidelity knobs.

Run as ``python -m soildoze.research.fidelity``.

For each knob (cell size, physics time step, blade slices, erosion iterations, particle
radius and substeps), every other value at the scene default, it runs the blade rig and
reports:

* ``fee_err``: in ``blade_fee`` (flat ground, surcharge off), the relative error of the mean
  horizontal force over the first 0.5 m of a 0.1 m cut against ``soildoze.fee(...) * width``;
* ``ref_err``: in ``blade_default`` (procedural layered ground, erosion, compaction, pile),
  the relative error of the mean horizontal force over the run against the finest setting of
  that knob;
* ``terrain_rms_m``: the RMS difference of the final height grid against the finest setting
  (across cell sizes, the finest grid block-averaged onto the coarser one's cells);
* ``ledger``: the largest relative change of the soil ledger over both runs;
* ``cost``: wall time of the ``blade_default`` run per simulated second, microseconds.

The particle knobs (``particles.radius_m``, ``particles.substeps``) are measured in
``blade_particles`` instead of ``blade_default``; they and ``erosion.max_iterations`` have
no ``fee_err`` (``blade_fee`` has neither particles nor erosion). :func:`scene_default`
reads each knob's default from its scene as the core resolves it.

It prints a Markdown table and saves ``fidelity.md`` and a PNG plot of error against cost
into ``--out`` (default ``out/fidelity``).
"""

from __future__ import annotations

import argparse
import pathlib
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

import soildoze
from soildoze.research.scene import resolved_scene

KNOBS: dict[str, list[Any]] = {
    "cell_size_m": [0.2, 0.1, 0.05, 0.025],
    "dt_s": [1 / 30, 1 / 60, 1 / 120, 1 / 240],
    "slices": [1, 2, 5, 10, 20],
    "erosion.max_iterations": [1, 2, 4, 8, 16],
    "particles.radius_m": [0.05, 0.035, 0.025],
    "particles.substeps": [1, 2, 4],
}
# Two values per knob, the scene default among them.
QUICK_KNOBS: dict[str, list[Any]] = {
    "cell_size_m": [0.1, 0.05],
    "dt_s": [1 / 60, 1 / 120],
    "slices": [2, 10],
    "erosion.max_iterations": [1, 4],
    "particles.substeps": [1, 2],
}
# Particle knobs are measured in the particle scene; the others in the default one.
PARTICLE_SCENE, DEFAULT_SCENE = "blade_particles", "blade_default"
# Knobs the FEE-only scene lacks (no particles, no erosion): no ``fee_err``.
NOT_IN_FEE_SCENE = ("particles.", "erosion.")
# The scene paths of the knobs given by their leaf name.
SCENE_PATHS = {"cell_size_m": "grid.cell_size_m", "slices": "blade.slices"}
DEPTH_M, SPEED_M_S = 0.1, 0.5


@dataclass
class Row:
    """One setting's figures."""

    knob: str
    value: Any
    fee_err: float
    mean_fx: float
    ledger: float
    cost_us: float
    heights: Any = None
    ref_err: float = float("nan")
    terrain_err: float = float("nan")


def _ledger_error(run: dict[str, Any]) -> float:
    before, after = run["soil_solid_m3_before"], run["soil_solid_m3_after"]
    return abs(after - before) / before


def scene_of(knob: str) -> str:
    """The blade-rig scene a knob is measured in."""
    return PARTICLE_SCENE if knob.startswith("particles.") else DEFAULT_SCENE


def scene_default(knob: str, scene: str | None = None) -> Any:
    """The value a scene gives ``knob`` (a leaf name or a dotted path), as the core reads it.

    Args:
        knob: The knob, as passed to ``soildoze.BladeRig`` or ``gym.make``.
        scene: An embedded scene's name; by default the one :func:`scene_of` measures
            the knob in.

    Returns:
        The scene's value (:func:`soildoze.research.scene.resolved_scene`).

    Raises:
        KeyError: The scene does not set the knob.
    """
    node: Any = resolved_scene(scene or scene_of(knob))
    for part in SCENE_PATHS.get(knob, knob).split("."):
        node = node[part]
    return node


def terrain_rms(heights: Any, finest: Any) -> float:
    """RMS difference of two final height grids, m.

    Where the grids differ in cell size by a whole factor, the finer one is block-averaged
    onto the coarser one's cells; otherwise (no common cells) NaN.
    """
    if heights.shape != finest.shape:
        fy, fx = (f // c for f, c in zip(finest.shape, heights.shape, strict=True))
        if fy < 1 or (fy * heights.shape[0], fx * heights.shape[1]) != finest.shape:
            return float("nan")
        finest = finest.reshape(heights.shape[0], fy, heights.shape[1], fx).mean(axis=(1, 3))
    return float(np.sqrt(np.mean((heights - finest) ** 2)))


def timed_run(knob: str, value: Any, duration_s: float) -> tuple[Any, dict[str, Any], float]:
    """One run of the knob's scene with the knob set: (the rig, its run, wall time s)."""
    rig = soildoze.BladeRig(scene_of(knob), seed=0, **{knob: value})
    start = time.perf_counter()
    run = rig.run(depth=DEPTH_M, speed=SPEED_M_S, duration=duration_s)
    return rig, run, time.perf_counter() - start


def measure(knob: str, value: Any, duration_s: float) -> Row:
    """Runs the scenes with one knob set and returns its figures (one timed run)."""
    fee_err, ledgers = float("nan"), []
    if not knob.startswith(NOT_IN_FEE_SCENE):
        fee_rig = soildoze.BladeRig("blade_fee", seed=0, surcharge_factor=0.0, **{knob: value})
        run = fee_rig.run(depth=DEPTH_M, speed=SPEED_M_S, duration=min(duration_s, 1.2))
        first = (run["x"] - run["x"][0]) <= 0.5
        analytic = float(soildoze.fee(**fee_rig.fee_inputs(DEPTH_M, speed=SPEED_M_S))["fx"])
        # The FEE's part of the force: the carved pile's sliding drag is not the FEE's.
        fee_fx = run["fx"] - run["pile_drag"]
        fee_err = abs(fee_fx[first].mean() / (analytic * fee_rig.blade_width) - 1.0)
        ledgers.append(_ledger_error(run))
    rig, full, wall = timed_run(knob, value, duration_s)
    ledgers.append(_ledger_error(full))
    return Row(knob, value, fee_err, float(full["fx"].mean()), max(ledgers),
               wall / duration_s * 1e6, heights=rig.heights)


def study(knobs: dict[str, list[Any]], duration_s: float, repeats: int = 1) -> list[Row]:
    """Measures every setting of every knob; the finest setting is the reference.

    With ``repeats`` > 1 each knob's settings are timed again in turn, ``repeats`` rounds
    in all (each run regenerates the same terrain), and the fastest run counts: a spell of
    load on a shared machine then falls on all of a knob's settings, not on one.
    """
    rows: list[Row] = []
    for knob, values in knobs.items():
        measured = [measure(knob, v, duration_s) for v in values]
        for _ in range(repeats - 1):
            for r in measured:
                wall = timed_run(knob, r.value, duration_s)[2]
                r.cost_us = min(r.cost_us, wall / duration_s * 1e6)
        finest = measured[-1]  # values are listed coarse to fine
        for r in measured:
            r.ref_err = abs(r.mean_fx / finest.mean_fx - 1.0)
            r.terrain_err = terrain_rms(r.heights, finest.heights)
        rows.extend(measured)
    return rows


def fmt_value(knob: str, value: Any) -> str:
    """A knob's value as the tables show it (time steps as ``1/N``)."""
    if knob == "dt_s":
        return f"1/{round(1 / value)}"
    return f"{value:g}"


def table(rows: list[Row]) -> str:
    """The Markdown table of the study."""
    lines = ["| knob | value | fee_err | ref_err | terrain_rms_m | ledger | cost (us per sim. s) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        fee = "n/a" if np.isnan(r.fee_err) else f"{r.fee_err:.2e}"
        terrain = "n/a" if np.isnan(r.terrain_err) else f"{r.terrain_err:.1e}"
        lines.append(f"| {r.knob} | {fmt_value(r.knob, r.value)} | {fee} | {r.ref_err:.2e} | "
                     f"{terrain} | {r.ledger:.1e} | {r.cost_us:,.0f} |")
    return "\n".join(lines)


def plot(rows: list[Row], path: pathlib.Path) -> None:
    """Saves error against cost, one line per knob, log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for knob in dict.fromkeys(r.knob for r in rows):
        # The finest setting is the reference (error 0 by definition): not drawn.
        sel = [r for r in rows if r.knob == knob][:-1]
        cost = [r.cost_us for r in sel]
        err = [max(r.ref_err, 1e-6) for r in sel]
        ax.plot(cost, err, marker="o", label=knob)
        for r, c, e in zip(sel, cost, err, strict=True):
            ax.annotate(fmt_value(r.knob, r.value), (c, e), textcoords="offset points",
                        xytext=(4, 4), fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("cost, us of wall time per simulated second")
    ax.set_ylabel("force error against the knob's finest setting")
    ax.set_title("SoilDoze blade rig: error against run time")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """Runs the study and writes the table and the plot."""
    parser = argparse.ArgumentParser(prog="python -m soildoze.research.fidelity",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two values per knob, short runs")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/fidelity"))
    args = parser.parse_args(argv)
    knobs = QUICK_KNOBS if args.quick else KNOBS
    rows = study(knobs, duration_s=0.5 if args.quick else 4.0, repeats=1 if args.quick else 5)
    text = table(rows)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fidelity.md").write_text(text + "\n")
    plot(rows, args.out / "fidelity.png")
    worst = max(r.ledger for r in rows)
    print(f"\nworst soil-ledger error {worst:.1e}; wrote {args.out / 'fidelity.md'} and "
          f"{args.out / 'fidelity.png'}")
    if not np.isfinite([r.mean_fx for r in rows]).all():
        raise SystemExit("non-finite force in the study")


if __name__ == "__main__":
    main()
