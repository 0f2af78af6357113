"""A soil-property map: a per-cell Gaussian belief of the soil, updated by each estimate.

``python -m soildoze.research.soilmap --out DIR`` grades a two-soil site
(``envs/soildoze_map.toml``: loam on the flats, sand in a bank's core) with the scripted
controller, fits the soil of every window of the pass with
:mod:`soildoze.research.estimate`, and updates the map cells the blade's footprint
covered during the window. It writes ``table.md`` (the map's error
against the ground truth as the machine covers the site, and the calibration of the
estimator's uncertainties), ``report.json``, ``layers.npz`` (mean, std and truth layers)
and ``map.png`` (truth, mean and std of each mapped parameter).

The belief. Each mapped parameter ``p`` of each cell is an independent Gaussian
``N(mu, s^2)`` (independent across parameters and cells: the map keeps no correlation,
neither between phi and c nor between neighbours). The prior is the same in every cell,
from the presets' ranges (:func:`soildoze.research.soils.preset_prior`). An estimate
``m +- sigma`` of a window updates every cell of its footprint by the precision-weighted
(Kalman) rule::

    1 / s'^2 = 1 / s^2 + 1 / sigma^2,    mu' = s'^2 (mu / s^2 + m / sigma^2)

so a cell covered by several windows fuses them, and one never covered keeps the prior.

The estimate. The estimator's least squares on one window of ``window`` env steps (the
geometry d, alpha, rho and Q from the simulator: the machine's height map does not show
the pile) with ``gamma`` held at the prior's mean and ``c_a`` at 0 (one window's force does
not separate them from ``c``: see README); phi, c, delta and the two face reactions are
fitted. Its one-sigma (the Jacobian's covariance) is multiplied by an inflation factor
measured on calibration sites (other terrain seeds) so that +-1 sigma covers 68 % of the
true values there; the coverage on the reported site is printed beside it.

The ground truth. Per cell, the soil the grading cut meets: the stratum at the mid-depth
between the initial surface and the target grade (where the FEE takes the soil it cuts),
read from the core after reset (``soildoze._core.sim_soil_at``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import soildoze
from soildoze import _core
from soildoze.research.estimate import DISPLAY, PARAMS, calibration, fit_window, machine_windows
from soildoze.research.machine_source import MachineSource
from soildoze.research.soils import preset_prior

#: The parameters the map holds (names of :data:`soildoze.research.estimate.PARAMS`).
MAP_PARAMS = ("friction_angle", "cohesion")
#: Parameters held in each fit (see the module docstring): gamma at the prior's mean,
#: c_a at 0 (held at the prior's 7.5 kPa, it biased phi by -4.9 deg; at 0, -2.4 deg, on
#: 24 windows of seeds 1-2).
HELD = ("unit_weight", "adhesion")
SCENE = "soildoze_map"


@dataclass
class SoilMap:
    """Per-cell independent Gaussian beliefs of soil parameters over a height grid.

    Args:
        shape: Grid shape ``(ny, nx)``.
        origin: World ``(x, y)`` of the grid's corner, m.
        cell: Cell size, m.
        prior: ``{param: (mean, std)}`` (SI), the same in every cell.
        params: The mapped parameters.
    """

    shape: tuple[int, int]
    origin: tuple[float, float]
    cell: float
    prior: dict[str, tuple[float, float]]
    params: tuple[str, ...] = MAP_PARAMS
    mean: dict[str, NDArray[np.float64]] = field(init=False)
    var: dict[str, NDArray[np.float64]] = field(init=False)
    updates: NDArray[np.int32] = field(init=False)

    def __post_init__(self) -> None:
        self.mean = {p: np.full(self.shape, self.prior[p][0]) for p in self.params}
        self.var = {p: np.full(self.shape, self.prior[p][1] ** 2) for p in self.params}
        self.updates = np.zeros(self.shape, np.int32)

    def update(self, cells: NDArray[np.bool_], estimate: dict[str, float],
               sigma: dict[str, float]) -> None:
        """Fuses one estimate into the cells ``cells`` (a boolean mask of the grid).

        Args:
            cells: The footprint.
            estimate: ``{param: value}`` (SI).
            sigma: ``{param: one-sigma}`` (SI, > 0).
        """
        for p in self.params:
            s2 = max(float(sigma[p]), 1e-12) ** 2
            v, m = self.var[p][cells], self.mean[p][cells]
            post = 1.0 / (1.0 / v + 1.0 / s2)
            self.mean[p][cells] = post * (m / v + estimate[p] / s2)
            self.var[p][cells] = post
        self.updates[cells] += 1

    def std(self, p: str) -> NDArray[np.float64]:
        """The one-sigma layer of parameter ``p``."""
        return np.sqrt(self.var[p])

    def footprint(self, x0: float, x1: float, y: float, width: float) -> NDArray[np.bool_]:
        """Cells whose centres lie in ``[x0, x1]`` along x and within ``width / 2`` of ``y``."""
        ny, nx = self.shape
        xc = self.origin[0] + (np.arange(nx) + 0.5) * self.cell
        yc = self.origin[1] + (np.arange(ny) + 0.5) * self.cell
        return (((xc >= x0) & (xc <= x1))[None, :]
                & (np.abs(yc - y) <= 0.5 * width)[:, None])

    def layers(self) -> dict[str, NDArray[np.float64]]:
        """``<param>_mean`` and ``<param>_std`` layers, and ``updates`` (count per cell)."""
        out: dict[str, NDArray[np.float64]] = {}
        for p in self.params:
            out[f"{p}_mean"] = self.mean[p].copy()
            out[f"{p}_std"] = self.std(p)
        out["updates"] = self.updates.astype(np.float64)
        return out


def truth_layers(env: soildoze.SoilDozeEnv, target: float) -> dict[str, NDArray[Any]]:
    """The soil the grading cut meets per cell, read right after ``reset``.

    Args:
        env: The env, just reset.
        target: The target grade, m.

    Returns:
        The layers of ``soildoze._core.sim_soil_at`` at the mid-depth of the cut from the
        surface to ``target`` (just under the surface where there is nothing to cut).
    """
    h = env.sim.heights
    z = np.where(h > target, 0.5 * (h + target), h - 1e-3)
    return _core.sim_soil_at(env.sim, z)


@dataclass
class Interaction:
    """One window's estimate and where it applies."""

    x0: float
    x1: float
    y: float
    estimate: dict[str, float]
    sigma: dict[str, float]
    truth: dict[str, float]


def _survey(obs: np.ndarray) -> np.ndarray:
    """The scripted grader without its stall guard.

    A guard that lifts out of a cut midway changes the cut's geometry within a window,
    which the estimator takes as steady.
    """
    return soildoze.grade_controller(obs, stall_ratio=np.inf, slow_fraction=-np.inf)


def site_interactions(scene: str, seed: int, window: int = 24,
                      prior: dict[str, tuple[float, float]] | None = None,
                      ) -> tuple[list[Interaction], dict[str, NDArray[Any]], dict[str, Any]]:
    """Grades one site with the scripted controller and fits every window of the pass.

    Args:
        scene: The scene's name or path.
        seed: The terrain seed.
        window: Env steps per estimation window.
        prior: The prior (its means hold :data:`HELD`); :func:`preset_prior` if None.

    Returns:
        The interactions in order, the truth layers, and the grid's geometry
        (``shape``, ``origin``, ``cell``, ``lane`` mask, ``width``).
    """
    prior = prior or preset_prior()
    src = MachineSource(scene, policy="scripted", duration_s=1e4, draw=False)
    env = src.make_env(None)
    env.reset(seed=seed)
    doc = src.scene_doc()
    target = float(doc["task"]["target_height_m"])
    truth = truth_layers(env, target)
    g = doc["grid"]
    cell = float(g["cell_size_m"])
    origin = (float(g["origin_m"][0]), float(g["origin_m"][1]))
    shape = truth["friction_angle"].shape
    width = src.info()["blade_width_m"]
    xc = origin[0] + (np.arange(shape[1]) + 0.5) * cell
    yc = origin[1] + (np.arange(shape[0]) + 0.5) * cell
    t = doc["task"]
    lane = (((xc >= t["lane_start_x_m"]) & (xc <= t["lane_end_x_m"]))[None, :]
            & (np.abs(yc) <= 0.5 * width)[:, None])
    steps = env.lane_steps * 2
    cols = src.run(env, _survey, seed=seed, steps=steps)
    frame_skip = env.sim.frame_skip
    held = {"unit_weight": prior["unit_weight"][0], "adhesion": 0.0}
    out = []
    for w in machine_windows(cols, frame_skip, length=window):
        f = fit_window(w, "true", width, fixed=held)
        rows = w.rows if w.rows is not None else np.arange(len(cols["t"]))
        out.append(Interaction(
            x0=float(cols["x"][rows].min()),
            # The soil cut lies just ahead of the edge (the FEE samples it 1.5 cells on).
            x1=float(cols["x"][rows].max()) + 1.5 * cell,
            y=float(np.mean(cols["y"][rows])),
            estimate={p: float(f.theta[PARAMS.index(p)]) for p in PARAMS},
            sigma={p: float(f.sigma[PARAMS.index(p)]) for p in PARAMS},
            truth=dict(w.truth)))
    geo = {"shape": shape, "origin": origin, "cell": cell, "lane": lane, "width": width}
    return out, truth, geo


def measure_inflation(interactions: list[Interaction]) -> dict[str, float]:
    """Per mapped parameter, the factor that makes +-1 sigma cover 68.3 % of the truth."""
    cal = _coverage(interactions, {p: 1.0 for p in MAP_PARAMS})
    return {p: max(cal["inflation"][j], 1e-6) for j, p in enumerate(MAP_PARAMS)}


def _coverage(interactions: list[Interaction], factor: dict[str, float]) -> dict[str, Any]:
    e = np.array([[i.estimate[p] - i.truth[p] for p in MAP_PARAMS] for i in interactions])
    s = np.array([[i.sigma[p] * factor[p] for p in MAP_PARAMS] for i in interactions])
    return calibration(e.reshape(-1, len(MAP_PARAMS)), s.reshape(-1, len(MAP_PARAMS)))


def build_map(interactions: list[Interaction], truth: dict[str, NDArray[Any]],
              geo: dict[str, Any], prior: dict[str, tuple[float, float]],
              inflation: dict[str, float] | None = None,
              ) -> tuple[SoilMap, list[dict[str, float]]]:
    """Fuses the interactions in order; records the error after each.

    Args:
        interactions: From :func:`site_interactions`.
        truth: Its truth layers.
        geo: Its geometry.
        prior: The prior.
        inflation: Factors on the estimates' sigma (1 if None).

    Returns:
        The map and one row per stage (the prior, then after each interaction):
        ``covered`` (share of the lane's cells updated at least once), and per mapped
        parameter ``rms_<p>`` (mean against truth over the lane), ``std_<p>`` (mean
        one-sigma over the lane) and ``in2s_<p>`` (share of lane cells whose truth lies
        within 2 sigma of the mean).
    """
    inflation = inflation or {p: 1.0 for p in MAP_PARAMS}
    m = SoilMap(geo["shape"], geo["origin"], geo["cell"], prior)
    lane = geo["lane"]

    def stage() -> dict[str, float]:
        row = {"covered": float(np.mean(m.updates[lane] > 0))}
        for p in MAP_PARAMS:
            err = m.mean[p][lane] - truth[p][lane]
            std = m.std(p)[lane]
            row[f"rms_{p}"] = float(np.sqrt(np.mean(err**2)))
            row[f"std_{p}"] = float(np.mean(std))
            row[f"in2s_{p}"] = float(np.mean(np.abs(err) <= 2 * std))
        return row

    rows = [stage()]
    for it in interactions:
        cells = m.footprint(it.x0, it.x1, it.y, geo["width"])
        m.update(cells, it.estimate, {p: it.sigma[p] * inflation[p] for p in MAP_PARAMS})
        rows.append(stage())
    return m, rows


def coverage_table(
    rows: list[dict[str, float]], marks: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0),
) -> list[dict[str, float]]:
    """The first stage at or past each covered share in ``marks`` (the last one if none)."""
    out = []
    for mark in marks:
        hit = [r for r in rows if r["covered"] >= mark - 1e-9]
        out.append(hit[0] if hit else rows[-1])
    return out


def draw(path: Path, m: SoilMap, truth: dict[str, NDArray[Any]], geo: dict[str, Any]) -> None:
    """PNG of truth, mean and std of each mapped parameter over the grid (display units)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ny, nx = geo["shape"]
    x0, y0 = geo["origin"]
    ext = (x0, x0 + nx * geo["cell"], y0, y0 + ny * geo["cell"])
    fig, axes = plt.subplots(3, len(m.params), figsize=(6.5 * len(m.params), 6.0),
                             squeeze=False, constrained_layout=True)
    for j, p in enumerate(m.params):
        name, unit, f = DISPLAY[p]
        lo = float(np.nanmin(truth[p][geo["lane"]])) * f
        hi = float(np.nanmax(truth[p][geo["lane"]])) * f
        pad = 0.25 * max(hi - lo, 1e-6)
        for i, (title, layer, cmap, lim) in enumerate((
                (f"truth {name} ({unit})", truth[p] * f, "viridis", (lo - pad, hi + pad)),
                (f"map mean {name} ({unit})", m.mean[p] * f, "viridis", (lo - pad, hi + pad)),
                (f"map std {name} ({unit})", m.std(p) * f, "magma", (0.0, None)))):
            ax = axes[i, j]
            im = ax.imshow(layer, origin="lower", extent=ext, cmap=cmap, vmin=lim[0],
                           vmax=lim[1], aspect="auto")
            ax.contour(np.linspace(ext[0], ext[1], nx), np.linspace(ext[2], ext[3], ny),
                       geo["lane"].astype(float), levels=[0.5], colors="w", linewidths=0.6)
            ax.set_title(title)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            fig.colorbar(im, ax=ax)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(out: str | Path, seed: int = 0, calib_seeds: int = 3, window: int = 24,
        scene: str = SCENE) -> dict[str, Any]:
    """The whole report: calibration sites, the mapped site, table, layers and PNG.

    Args:
        out: Output folder (created).
        seed: Terrain seed of the mapped site.
        calib_seeds: Calibration sites (seeds ``seed + 1 ...``) that measure the inflation.
        window: Env steps per estimation window.
        scene: The two-soil scene.

    Returns:
        The report (also written to ``report.json``).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    prior = preset_prior()
    cal: list[Interaction] = []
    for k in range(calib_seeds):
        cal += site_interactions(scene, seed + 1 + k, window, prior)[0]
    inflation = measure_inflation(cal) if cal else {p: 1.0 for p in MAP_PARAMS}
    inter, truth, geo = site_interactions(scene, seed, window, prior)
    m_raw, rows_raw = build_map(inter, truth, geo, prior)
    m, rows = build_map(inter, truth, geo, prior, inflation)
    one = {p: 1.0 for p in MAP_PARAMS}
    report = {
        "scene": scene, "seed": seed, "window_steps": window, "calibration_sites": calib_seeds,
        "calibration_windows": len(cal), "site_windows": len(inter),
        "prior": {p: list(prior[p]) for p in PARAMS}, "held": list(HELD),
        "inflation": inflation,
        "coverage_calibration_raw": _coverage(cal, one) if cal else None,
        "coverage_site_raw": _coverage(inter, one) if inter else None,
        "coverage_site_inflated": _coverage(inter, inflation) if inter else None,
        "table": coverage_table(rows), "table_raw_sigma": coverage_table(rows_raw),
        "stages": rows,
    }
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float) + "\n")
    layers = {f"truth_{p}": truth[p] for p in PARAMS}
    layers["truth_material"] = truth["material"]
    layers["lane"] = geo["lane"]
    np.savez_compressed(out / "layers.npz", **layers, **m.layers())
    draw(out / "map.png", m, truth, geo)
    (out / "table.md").write_text(markdown(report))
    return report


def markdown(r: dict[str, Any]) -> str:
    """The report's tables (display units)."""
    cols = []
    for p in MAP_PARAMS:
        name, unit, _ = DISPLAY[p]
        cols += [f"RMS {name} ({unit})", f"mean std {name}", f"in 2 sigma {name}"]
    lines = [f"Site `{r['scene']}` seed {r['seed']}: {r['site_windows']} windows of "
             f"{r['window_steps']} env steps; sigma inflated by "
             + ", ".join(f"{DISPLAY[p][0]} x{r['inflation'][p]:.2f}" for p in MAP_PARAMS)
             + f" (measured on {r['calibration_windows']} windows of "
             f"{r['calibration_sites']} other seeds).", "",
             "| covered | " + " | ".join(cols) + " |", "|---" * (1 + len(cols)) + "|"]
    for row in r["table"]:
        cells = [f"{row['covered']:.0%}"]
        for p in MAP_PARAMS:
            f = DISPLAY[p][2]
            cells += [f"{row[f'rms_{p}'] * f:.3g}", f"{row[f'std_{p}'] * f:.3g}",
                      f"{row[f'in2s_{p}']:.0%}"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Calibration of the window estimates (share of true values within):", "",
              "| set | " + " | ".join(f"{DISPLAY[p][0]} +-1 sigma | {DISPLAY[p][0]} +-2 sigma"
                                      for p in MAP_PARAMS) + " |",
              "|---" * (1 + 2 * len(MAP_PARAMS)) + "|"]
    for key, label in (("coverage_calibration_raw", "calibration sites, raw sigma"),
                       ("coverage_site_raw", "mapped site, raw sigma"),
                       ("coverage_site_inflated", "mapped site, inflated sigma")):
        c = r[key]
        if c is None:
            continue
        lines.append(f"| {label} | " + " | ".join(
            f"{c['within_1_sigma'][j]:.0%} | {c['within_2_sigma'][j]:.0%}"
            for j in range(len(MAP_PARAMS))) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m soildoze.research.soilmap --out DIR [--seed S]``."""
    ap = argparse.ArgumentParser(prog="python -m soildoze.research.soilmap",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--calib-seeds", type=int, default=3)
    ap.add_argument("--window", type=int, default=24, help="env steps per estimate")
    ap.add_argument("--scene", default=SCENE)
    args = ap.parse_args(argv)
    try:
        r = run(args.out, args.seed, args.calib_seeds, args.window, args.scene)
    except soildoze.SoilDozeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(markdown(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
