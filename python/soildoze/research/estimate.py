"""A soil-property estimator to beat: bounded nonlinear least squares through the FEE.

``python -m soildoze.research.estimate --data DIR [DIR ...]`` fits, on windows of each dataset's
held-out episodes, the soil parameters ``phi, c, gamma, delta, c_a`` that make
:func:`soildoze.fee` reproduce the sensed blade force, and reports the error of each
parameter and of the predicted force, with the geometry (``alpha``, ``rho``, ``d``, and
the surcharge ``Q``) either sensed (fitted to the height map ahead, as the seed does) or
taken from the simulator's truth.

The model of one step (per metre of blade width, times the width):

- ``d, alpha, rho`` sensed: a line fitted by least squares, equal weights (the seed's
  D_FEE setting, ``d_cutoff = 2 m``, ``lambda = 0``), to the height map ahead at 0.1-2 m;
  ``alpha`` its slope angle, ``d = (z0 - z_edge) cos(alpha)``, ``rho = angle + alpha``.
- ``Q`` sensed: the pile seen ahead of the blade over the wedge's top ``L1 = d (cot rho +
  cot beta)``, times ``kappa gamma``; ``kappa`` (the pile's loose unit weight over the
  in-situ one) is the one quantity learned from the training episodes' truth.
- The force passes the solver's first-order force filter ``a = 0.5`` (Vortex's "FEE Force
  Filtering Factor", the same in every preset; a solver setting, not a soil property),
  started at the window's first prediction.
- ``delta`` and ``c_a`` carry the core's velocity smoothing ``tanh(C1 v_rel)`` with the
  tool's ``C1 = 100 s/m`` (a property of the tool interface, not of the soil), ``v_rel``
  the failure wedge's sliding velocity up the face relative to the blade, from the blade's
  own sensed velocity (:func:`friction_fade`).

Uncertainties are one standard deviation from the Jacobian at the solution:
``cov = s^2 (J^T J)^-1`` with ``s^2`` the residual variance; the report gives their
coverage of the truth on held-out windows and the inflation that would calibrate them.

A machine dataset (``--scene soildoze_v0``) is fitted per window of env steps with the
simulator's geometry only, ``gamma`` and ``c_a`` held (see :func:`machine_windows`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import soildoze
from soildoze.research.dataset import load
from soildoze.research.episode import DatasetError
from soildoze.research.soils import SOIL_PARAMS, preset_prior

#: Parameters in fit order, their display unit's scale and name, and bounds (SI).
PARAMS = SOIL_PARAMS
# Fit variables: the five soil parameters (rad, kPa, kN/m^3, rad, kPa), then two nuisance
# pressures (kPa) of the seed's move-down and move-up reactions on the submerged face
# (C4, C5: not soil properties, but a blade pushed into the ground feels them).
_SCALE = np.array([1.0, 1e3, 1e3, 1.0, 1e3, 1e3, 1e3])
_LOWER = np.array([math.radians(10.0), 0.0, 10e3, 0.0, 0.0, 0.0, 0.0])
_UPPER = np.array([math.radians(50.0), 100e3, 25e3, math.radians(35.0), 50e3, 500e3, 500e3])
_STARTS = (
    np.array([math.radians(25.0), 5e3, 16e3, math.radians(12.0), 1e3, 0.0, 0.0]),
    np.array([math.radians(38.0), 1e3, 18e3, math.radians(20.0), 0.0, 50e3, 5e3]),
    np.array([math.radians(20.0), 30e3, 17e3, math.radians(15.0), 8e3, 100e3, 20e3]),
)
#: Display: name, unit, factor from SI.
DISPLAY = {
    "friction_angle": ("phi", "deg", 180.0 / math.pi),
    "cohesion": ("c", "kPa", 1e-3),
    "unit_weight": ("gamma", "kN/m^3", 1e-3),
    "tool_friction_angle": ("delta", "deg", 180.0 / math.pi),
    "adhesion": ("c_a", "kPa", 1e-3),
}
TANGENT_FADE_S_PER_M = 100.0
FORCE_FILTER = 0.5
#: A fit of the ground line local to the edge: 0.1-0.6 m ahead, weights exp(-3 x / m).
#: A choice of the sensing algorithm (it is the default FEE heuristics' own fit).
LOCAL_FIT = {"start": 0.1, "cutoff": 0.6, "weight_lambda": 3.0}
#: Geometry sources of :func:`predict`.
GEOMETRIES = ("true", "sensed", "sensed_local")
#: The seed's Vortex figure for its learned estimator (thesis, D_FEE): force error.
SEED_FORCE_ERROR = "< 2 kN (13 % of the measured force), learned estimator on Vortex data"


@dataclass
class Window:
    """The steps of one estimation window (arrays of equal length)."""

    episode: int
    fx: NDArray[np.float64]
    fz: NDArray[np.float64]
    angle: NDArray[np.float64]
    vx: NDArray[np.float64]
    vz: NDArray[np.float64]
    sensed: dict[str, NDArray[np.float64]]  # depth, alpha, rho, pile_x, pile_h (2-D)
    true: dict[str, NDArray[np.float64]]  # depth, alpha, rho, surcharge (per m), params
    truth: dict[str, float]  # the soil parameters the window's force came from
    #: The force filter between two rows (``a^k`` for rows ``k`` physics steps apart).
    force_filter: float = FORCE_FILTER
    #: Blade width in contact per row, m (None: the whole blade).
    width: NDArray[np.float64] | None = None
    #: The episode's rows the window holds (machine windows).
    rows: NDArray[np.int64] | None = None
    #: ``depth, alpha, rho`` sensed by the local fit (:data:`LOCAL_FIT`).
    sensed_local: dict[str, NDArray[np.float64]] | None = None


def sensed_geometry(
    ahead_height: NDArray[np.float64], offsets: NDArray[np.float64], z_edge: NDArray[np.float64],
    angle: NDArray[np.float64], start: float = 0.1, cutoff: float = 2.0,
    weight_lambda: float = 0.0,
) -> dict[str, NDArray[np.float64]]:
    """``d, alpha, rho`` from the height map ahead, by a weighted least-squares line.

    The defaults are the seed's D_FEE fit (flat weights to 2 m); ``weight_lambda > 0``
    weights a sample ``x`` ahead by ``exp(-lambda x)``, a fit local to the edge.

    Args:
        ahead_height: Heights ahead of the edge, shape (steps, offsets), m.
        offsets: Distances ahead of the edge of the columns, m.
        z_edge: Cutting edge heights, m.
        angle: Face angles from the horizontal, rad.
        start: First distance used (the cells at the edge are being carved), m.
        cutoff: Last distance used, the seed's ``d_cutoff``, m.
        weight_lambda: Decay of the weights, 1/m (0: equal weights).

    Returns:
        ``depth`` (m, perpendicular to the surface), ``alpha`` and ``rho`` (rad).
    """
    use = (offsets >= start - 1e-9) & (offsets <= cutoff + 1e-9)
    x = offsets[use]
    h = ahead_height[:, use]
    wt = np.exp(-weight_lambda * x)
    wt = wt / wt.sum()
    xm = (wt * x).sum()
    hm = (h * wt).sum(axis=1, keepdims=True)
    slope = ((h - hm) * wt * (x - xm)).sum(axis=1) / (wt * (x - xm) ** 2).sum()
    z0 = hm[:, 0] - slope * xm
    alpha = np.arctan(slope)
    return {"depth": (z0 - z_edge) * np.cos(alpha), "alpha": alpha, "rho": angle + alpha}


def _pile_area(offsets: NDArray[np.float64], pile: NDArray[np.float64],
               l1: NDArray[np.float64]) -> NDArray[np.float64]:
    """Area of the sensed pile section over ``[0, l1]`` per step (trapezoids), m^2."""
    # The section is piecewise linear between the samples: exact trapezoids up to the
    # sample below l1, then the part of the next interval.
    dx = np.diff(offsets)
    cum = np.concatenate([np.zeros((len(pile), 1)),
                          np.cumsum(0.5 * (pile[:, 1:] + pile[:, :-1]) * dx, axis=1)], axis=1)
    reach = np.clip(l1, 0.0, offsets[-1])
    j = np.clip(np.searchsorted(offsets, reach, side="right") - 1, 0, len(offsets) - 2)
    rows = np.arange(len(pile))
    u = (reach - offsets[j]) / dx[j]
    h0, h1 = pile[rows, j], pile[rows, j + 1]
    part = (reach - offsets[j]) * (h0 + 0.5 * u * (h1 - h0))
    return cum[rows, j] + part


def friction_fade(vx: NDArray[np.float64], vz: NDArray[np.float64],
                  fee_args: dict[str, Any], delta: Any, adhesion: Any) -> NDArray[np.float64]:
    """The factor on ``delta`` and ``c_a`` of a blade moving at ``(vx, vz)``, as the core's.

    The soil-tool friction takes its direction and fade from the wedge sliding up the face
    relative to the blade (the core's ``soil::fee::moving_tool_friction``), on the wedge
    the material's own ``delta`` and ``c_a`` give (``beta = 0`` where none is admissible):
    ``v_rel = (vx sin(alpha + beta) - vz cos(alpha + beta)) / sin(rho + beta)``, with
    ``alpha`` no lower than ``-phi``, and the factor is ``tanh(C1 v_rel)``.

    Args:
        vx: The blade's velocity along travel, m/s.
        vz: Its velocity up, m/s.
        fee_args: ``depth``, ``blade_angle`` (rho), ``surface_angle``, ``friction_angle``,
            ``cohesion`` and ``unit_weight`` as :func:`soildoze.fee` takes them.
        delta: The material's soil-tool friction angle, rad.
        adhesion: The material's adhesion, Pa.

    Returns:
        The factor per step, in [-1, 1].
    """
    # The wedge without surcharge: beta depends on the loads only below phi = 5 deg, under
    # the fit's lowest friction angle (_LOWER).
    beta = soildoze.fee(**fee_args, tool_friction_angle=delta, adhesion=adhesion,
                        surcharge=0.0)["beta"]
    a = np.maximum(fee_args["surface_angle"], -fee_args["friction_angle"]) + beta
    v_rel = (vx * np.sin(a) - vz * np.cos(a)) / np.sin(fee_args["blade_angle"] + beta)
    return np.asarray(np.tanh(TANGENT_FADE_S_PER_M * v_rel))


def predict(
    theta: NDArray[np.float64], w: Window, geometry: str, width: float, kappa: float = 1.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The FEE's whole-blade force ``(fx, fz)`` for parameters ``theta`` (SI) on window ``w``.

    Args:
        theta: ``phi, c, gamma, delta, c_a`` (rad, Pa, N/m^3, rad, Pa), optionally then the
            move-down and move-up reaction pressures (Pa).
        w: The window.
        geometry: ``"true"`` (the simulator's d, alpha, rho, Q), ``"sensed"`` (the seed's
            flat 2 m fit of the height map) or ``"sensed_local"`` (:data:`LOCAL_FIT`); both
            sensed ones take Q from the pile seen ahead.
        width: Blade width, m.
        kappa: Pile to in-situ unit weight ratio for the sensed surcharge.

    Returns:
        ``fx``, ``fz`` per step, N (tool on soil).
    """
    phi, c, gamma, delta, ca = theta[:5]
    down, up = (theta[5], theta[6]) if len(theta) > 5 else (0.0, 0.0)
    g = {"true": w.true, "sensed": w.sensed, "sensed_local": w.sensed_local}[geometry]
    assert g is not None, f"window has no {geometry} geometry"
    base = dict(depth=g["depth"], blade_angle=np.clip(g["rho"], 1e-3, math.pi - 1e-3),
                surface_angle=g["alpha"], friction_angle=phi, cohesion=c, unit_weight=gamma)
    k = friction_fade(w.vx, w.vz, base, delta, ca)
    args = dict(**base, tool_friction_angle=k * delta, adhesion=k * ca)
    if geometry == "true":
        out = soildoze.fee(**args, surcharge=w.true["surcharge"])
    else:
        first = soildoze.fee(**args, surcharge=0.0)
        beta = np.where(first["beta"] > 0, first["beta"], math.pi / 4)
        rho = args["blade_angle"]
        l1 = np.maximum(g["depth"], 0.0) * (1.0 / np.tan(rho) + 1.0 / np.tan(beta))
        q = kappa * gamma * _pile_area(w.sensed["pile_x"], w.sensed["pile_h"], l1)
        out = soildoze.fee(**args, surcharge=q)
    # The move-down / move-up reactions on the submerged face, as the seed's heuristics.
    t = np.tanh(TANGENT_FADE_S_PER_M * w.vz)
    area = np.maximum(g["depth"], 0.0) / np.abs(np.sin(args["blade_angle"])).clip(1e-3)
    reaction = np.where(t < 0.0, down, up) * area * t
    fx = np.where(g["depth"] > 0, out["fx"], 0.0)
    fz = np.where(g["depth"] > 0, out["fz"] + reaction, 0.0)
    wid = width if w.width is None else w.width
    # The pile beyond the wedge's top slides on the ground (unfiltered, whole blade): the
    # simulator's own record with the true geometry, as Q is; with a sensed one, the seen
    # pile's weight beyond the wedge times tan(phi) of the fit (the loose soil's is not a
    # parameter here), while the blade advances.
    if geometry == "true":
        drag = w.true.get("pile_drag", np.zeros_like(fx))
    else:
        seen = np.full_like(l1, np.inf)
        whole = kappa * gamma * _pile_area(w.sensed["pile_x"], w.sensed["pile_h"], seen)
        drag = np.where(w.vx > 0, np.tan(phi) * np.maximum(whole - q, 0.0) * wid, 0.0)
    return _filtered(fx, w.force_filter) * wid + drag, _filtered(fz, w.force_filter) * wid


def _filtered(x: NDArray[np.float64], a: float = FORCE_FILTER) -> NDArray[np.float64]:
    """The force filter ``y_i = a y_(i-1) + (1 - a) x_i``, ``y_0 = x_0``."""
    from scipy.signal import lfilter

    y, _ = lfilter([1.0 - a], [1.0, -a], x, zi=[a * x[0]])
    return np.asarray(y)


@dataclass
class Fit:
    """One window's estimate."""

    theta: NDArray[np.float64]
    sigma: NDArray[np.float64]
    cost: float


def fit_window(w: Window, geometry: str, width: float, kappa: float = 1.0,
               fixed: dict[str, float] | None = None) -> Fit:
    """Bounded least squares (scipy ``least_squares``, trf) of ``theta`` on one window.

    Three starts across the presets' range; the lowest cost wins.

    Args:
        w: The window.
        geometry: One of :data:`GEOMETRIES`.
        width: Blade width, m.
        kappa: See :func:`predict`.
        fixed: Parameters (names of :data:`PARAMS`) held at these values (SI) instead of
            fitted; their sigma is reported as 0.

    Returns:
        The estimate and its one-sigma uncertainties (SI).
    """
    from scipy.optimize import least_squares

    scale = max(float(np.sqrt(np.mean(w.fx**2 + w.fz**2))), 100.0)
    full = np.zeros(len(_SCALE))
    free = np.ones(len(_SCALE), bool)
    for name, value in (fixed or {}).items():
        j = PARAMS.index(name)
        free[j] = False
        full[j] = value / _SCALE[j]

    def residual(u: NDArray[np.float64]) -> NDArray[np.float64]:
        x = full.copy()
        x[free] = u
        fx, fz = predict(x * _SCALE, w, geometry, width, kappa)
        return np.concatenate([(fx - w.fx) / scale, (fz - w.fz) / scale])

    best = None
    lo, hi = (_LOWER / _SCALE)[free], (_UPPER / _SCALE)[free]
    for x0 in _STARTS:
        r = least_squares(residual, (x0 / _SCALE)[free], bounds=(lo, hi),
                          method="trf", x_scale="jac", max_nfev=200)
        if best is None or r.cost < best.cost:
            best = r
    assert best is not None
    m, n = best.fun.size, best.x.size
    s2 = 2.0 * best.cost / max(m - n, 1)
    cov = np.linalg.pinv(best.jac.T @ best.jac) * s2
    theta, sigma = full.copy(), np.zeros(len(_SCALE))
    theta[free] = best.x
    sigma[free] = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return Fit(theta * _SCALE, sigma * _SCALE, float(best.cost))


def windows(manifest: dict[str, Any], tables: list[Any], length: int = 120,
            skip: int = 15, min_depth: float = 0.02) -> list[Window]:
    """Cuts every episode into non-overlapping windows of ``length`` steps in contact.

    Args:
        manifest: The dataset's manifest.
        tables: Its episodes.
        length: Steps per window.
        skip: Steps skipped at an episode's start (the pile and the force filter start up).
        min_depth: Steps whose sensed depth is below this are left out, m.

    Returns:
        The windows, in episode order.
    """
    cfg = manifest["config"]
    offsets = np.asarray(cfg["ahead_offsets_m"])
    width = cfg["blade_width_m"]
    entries = sorted(manifest["episodes"].values(), key=lambda e: e["file"])
    out = []
    for entry, table in zip(entries, tables, strict=True):
        col = {k: table.column(k).to_numpy() for k in table.column_names
               if k not in ("ahead_height", "ahead_pile")}
        ahead = np.stack(table.column("ahead_height").to_numpy(zero_copy_only=False))
        pile = np.stack(table.column("ahead_pile").to_numpy(zero_copy_only=False))
        sensed = sensed_geometry(ahead, offsets, col["z"], col["angle"])
        local = sensed_geometry(ahead, offsets, col["z"], col["angle"], **LOCAL_FIT)
        ok = np.zeros(len(col["t"]), bool)
        ok[skip:] = True
        ok &= (sensed["depth"] > min_depth) & (col["true_depth"] > min_depth)
        idx = np.flatnonzero(ok)
        mat = entry["true_material"]
        for start in range(0, len(idx) - length + 1, length):
            s = idx[start:start + length]
            truth = {
                "friction_angle": float(col["true_friction_angle"][s].mean()),
                "cohesion": float(col["true_cohesion"][s].mean()),
                "unit_weight": float(col["true_unit_weight"][s].mean()),
                # delta and c_a before the velocity smoothing: the material's own.
                "tool_friction_angle": mat["tool_friction_angle"],
                "adhesion": mat["adhesion"],
            }
            out.append(Window(
                episode=int(col["episode"][0]),
                fx=col["fx"][s], fz=col["fz"][s], angle=col["angle"][s], vx=col["vx"][s],
                vz=col["vz"][s],
                sensed={"depth": sensed["depth"][s], "alpha": sensed["alpha"][s],
                        "rho": sensed["rho"][s], "pile_x": offsets, "pile_h": pile[s]},
                sensed_local={"depth": local["depth"][s], "alpha": local["alpha"][s],
                              "rho": local["rho"][s]},
                true={"depth": col["true_depth"][s], "alpha": col["true_alpha"][s],
                      "rho": col["true_rho"][s], "surcharge": col["true_surcharge"][s] / width,
                      # Datasets written before the pile's sliding drag have none.
                      "pile_drag": col["true_pile_drag"][s] if "true_pile_drag" in col
                      else np.zeros(len(s))},
                truth=truth,
            ))
    return out


def calibrate_kappa(train: list[Window], width: float) -> float:
    """The pile's unit weight over the in-situ one, from training windows' truth (median)."""
    ratios = []
    for w in train:
        theta = np.array([w.truth[p] for p in PARAMS])
        base = dict(depth=w.sensed["depth"], blade_angle=w.sensed["rho"],
                    surface_angle=w.sensed["alpha"], friction_angle=theta[0],
                    cohesion=theta[1], unit_weight=theta[2])
        k = friction_fade(w.vx, w.vz, base, theta[3], theta[4])
        first = soildoze.fee(**base, tool_friction_angle=k * theta[3], adhesion=k * theta[4],
                             surcharge=0.0)
        beta = np.where(first["beta"] > 0, first["beta"], math.pi / 4)
        l1 = w.sensed["depth"] * (1 / np.tan(w.sensed["rho"]) + 1 / np.tan(beta))
        area = _pile_area(w.sensed["pile_x"], w.sensed["pile_h"], l1)
        good = area > 1e-4
        ratios += list(w.true["surcharge"][good] / (theta[2] * area[good]))
    return float(np.median(ratios)) if ratios else 1.0


def machine_windows(cols: dict[str, NDArray[Any]], frame_skip: int, length: int = 12,
                    skip: int = 3, min_depth: float = 0.02) -> list[Window]:
    """Windows of a grading episode's columns (``soildoze.research.dataset.MachineSource``).

    Rows are env steps, ``frame_skip`` physics steps apart, so the force filter between
    rows is ``a^frame_skip``. The geometry is the simulator's (``true`` only): the
    machine's height map does not show the surcharge pile. Rows are kept where the edge
    is at least ``min_depth`` below the ground ahead (sensed) and the FEE cut (truth);
    a window is ``length`` consecutive kept rows.

    Args:
        cols: The episode's columns.
        frame_skip: Physics steps per row.
        length: Rows per window.
        skip: Rows left out at the start.
        min_depth: See above, m.

    Returns:
        The windows, in order; ``Window.truth`` holds the mean true parameters.
    """
    n = len(cols["t"])
    ok = np.zeros(n, bool)
    ok[skip:] = True
    ok &= (cols["edge_above_ground"] < -min_depth) & (cols["true_depth"] > min_depth)
    ok &= np.isfinite(cols["true_friction_angle"])
    angle = cols["angle"]
    out: list[Window] = []
    run: list[int] = []
    for i in range(n + 1):
        if i < n and ok[i]:
            run.append(i)
            if len(run) < length:
                continue
        if len(run) == length:
            s = np.asarray(run)
            width = cols["true_cut_width"][s]
            truth = {"friction_angle": float(np.mean(cols["true_friction_angle"][s])),
                     "cohesion": float(np.mean(cols["true_cohesion"][s])),
                     "unit_weight": float(np.mean(cols["true_unit_weight"][s])),
                     "tool_friction_angle": float(np.mean(cols["true_material_delta"][s])),
                     "adhesion": float(np.mean(cols["true_material_adhesion"][s]))}
            out.append(Window(
                episode=int(cols["episode"][0]) if "episode" in cols else 0,
                fx=cols["fx"][s], fz=cols["fz"][s], angle=angle[s], vx=cols["vx"][s],
                vz=cols["vz"][s], sensed={},
                true={"depth": cols["true_depth"][s], "alpha": cols["true_alpha"][s],
                      "rho": cols["true_rho"][s],
                      "surcharge": cols["true_surcharge"][s] / np.maximum(width, 1e-9)},
                truth=truth, force_filter=FORCE_FILTER**frame_skip, width=width, rows=s,
            ))
        run = []
    return out


def calibration(errors: NDArray[np.float64], sigmas: NDArray[np.float64]) -> dict[str, Any]:
    """How honest one-sigma uncertainties are: coverage of +-1 and +-2 sigma, per column.

    A calibrated Gaussian covers 68.3 % and 95.4 %. The inflation factor is the one that
    makes +-1 sigma cover 68.3 % (the 68.3 % quantile of ``|error| / sigma``).

    Args:
        errors: Estimate minus truth, shape (n, params).
        sigmas: Reported one-sigma, same shape.

    Returns:
        ``within_1_sigma``, ``within_2_sigma`` and ``inflation`` per column (lists; nan
        for a column whose sigma is 0 everywhere, a parameter held instead of fitted).
    """
    errors, sigmas = np.asarray(errors, float), np.asarray(sigmas, float)
    held = np.all(~(sigmas > 0.0), axis=0)  # held parameters (sigma 0) are not judged
    z = np.abs(errors) / np.where(sigmas > 0.0, sigmas, 1.0)
    nan = np.full(z.shape[1], np.nan)
    return {"within_1_sigma": list(np.where(held, nan, np.mean(z <= 1.0, axis=0))),
            "within_2_sigma": list(np.where(held, nan, np.mean(z <= 2.0, axis=0))),
            "inflation": list(np.where(held, nan, np.quantile(z, 0.683, axis=0)))}


def evaluate(data: str | Path, holdout: float = 0.3, length: int | None = None,
             ) -> dict[str, Any]:
    """Fits every held-out window of a dataset with true and with sensed geometry.

    The last ``holdout`` share of the episodes (at least one) are held out; the others
    only calibrate ``kappa``. A machine dataset (``soildoze_v0``) is fitted with the true
    geometry only (see :func:`machine_windows`), ``gamma`` held at the presets' prior
    mean and ``c_a`` at 0, as :mod:`soildoze.research.soilmap` does.

    Args:
        data: The dataset folder.
        holdout: Share of episodes held out.
        length: Steps per window (120 physics steps for the rig, 24 env steps for a
            machine, if None).

    Returns:
        A report: per geometry, the mean absolute error and median one-sigma of each
        parameter (SI), the force errors (N and relative), counts and ``kappa``.
    """
    manifest, tables = load(data)
    width = manifest["config"]["blade_width_m"]
    n = len(tables)
    n_test = max(1, round(holdout * n))
    all_eps = sorted(int(k) for k in manifest["episodes"])
    test_ids = set(all_eps[-n_test:])
    machine = "map_shape" in manifest["config"]
    geometries: tuple[str, ...] = GEOMETRIES
    fixed: dict[str, float] | None = None
    if machine:
        length = length or 24
        skip = manifest["config"]["frame_skip"]
        all_w = [w for t in tables for w in machine_windows(
            {k: t.column(k).to_numpy(zero_copy_only=False) for k in t.column_names
             if k not in ("height_map", "true_slice_depth", "true_slice_material")},
            skip, length=length)]
        geometries = ("true",)
        fixed = {"unit_weight": preset_prior()["unit_weight"][0], "adhesion": 0.0}
    else:
        length = length or 120
        all_w = windows(manifest, tables, length=length)
    train = [w for w in all_w if w.episode not in test_ids] or all_w
    test = [w for w in all_w if w.episode in test_ids]
    if not test:
        raise DatasetError(
            f"{data}: no held-out window of {length} steps in contact; collect longer "
            "episodes (--duration) or pass a shorter --window"
        )
    kappa = 1.0 if machine else calibrate_kappa(train, width)
    report: dict[str, Any] = {"data": str(data), "scene": manifest["config"]["scene"],
                              "episodes": n, "test_episodes": len(test_ids),
                              "test_windows": len(test), "window_steps": length,
                              "kappa": kappa}
    for geometry in geometries:
        errs, sig, f_in, f_next, f_meas_in, f_meas_next = [], [], [], [], [], []
        fits = [fit_window(w, geometry, width, kappa, fixed) for w in test]
        for i, (w, f) in enumerate(zip(test, fits, strict=True)):
            errs.append(f.theta[:5] - np.array([w.truth[p] for p in PARAMS]))
            sig.append(f.sigma[:5])
            fx, fz = predict(f.theta, w, geometry, width, kappa)
            f_in.append(np.sqrt(np.mean((fx - w.fx) ** 2 + (fz - w.fz) ** 2)))
            f_meas_in.append(np.mean(np.hypot(w.fx, w.fz)))
            # Prediction on the episode's next window, with this window's parameters.
            if i + 1 < len(test) and test[i + 1].episode == w.episode:
                nx = test[i + 1]
                px, pz = predict(f.theta, nx, geometry, width, kappa)
                f_next.append(np.sqrt(np.mean((px - nx.fx) ** 2 + (pz - nx.fz) ** 2)))
                f_meas_next.append(np.mean(np.hypot(nx.fx, nx.fz)))
        e, s = np.array(errs), np.array(sig)
        # Honest sigmas: coverage on the held-out windows; the inflation factor measured
        # on the first half of the held-out episodes, its coverage on the second half.
        eps = np.array([w.episode for w in test])
        half = eps <= np.median(np.unique(eps)) if len(np.unique(eps)) > 1 else eps == eps
        factor = np.array(calibration(e[half], s[half])["inflation"])
        rest = ~half if (~half).any() else half
        report[geometry] = {
            "calibration": calibration(e, s),
            "inflation": {p: float(factor[j]) for j, p in enumerate(PARAMS)},
            "calibration_inflated": calibration(e[rest], s[rest] * factor),
            "mae": {p: float(np.mean(np.abs(e[:, j]))) for j, p in enumerate(PARAMS)},
            "median_abs_error": {p: float(np.median(np.abs(e[:, j]))) for j, p in
                                 enumerate(PARAMS)},
            "median_sigma": {p: float(np.median(s[:, j])) for j, p in enumerate(PARAMS)},
            "within_2_sigma": {p: float(np.mean(np.abs(e[:, j]) <= 2 * s[:, j] + 1e-12))
                               for j, p in enumerate(PARAMS)},
            "force_rms_in_window_n": float(np.mean(f_in)),
            "force_rel_in_window": float(np.sum(f_in) / np.sum(f_meas_in)),
            "force_rms_next_window_n": float(np.mean(f_next)) if f_next else float("nan"),
            "force_rel_next_window": (float(np.sum(f_next) / np.sum(f_meas_next))
                                      if f_next else float("nan")),
            "mean_measured_force_n": float(np.mean(f_meas_in)),
        }
    return report


def markdown(reports: list[dict[str, Any]]) -> str:
    """The reports as a markdown table (display units)."""
    lines = []
    nan = float("nan")
    # A geometry not fitted (the machine's sensed ones) shows as nan.
    missing = {"mae": dict.fromkeys(PARAMS, nan),
               **{f"force_{a}_{b}": nan for a in ("rms", "rel")
                  for b in ("in_window_n", "next_window_n", "in_window", "next_window")}}
    for r in reports:
        r = {"sensed": missing, "sensed_local": missing, **r}
        lines += [f"### {r['scene']} ({r['data']}): {r['test_windows']} windows of "
                  f"{r['window_steps']} steps in {r['test_episodes']} held-out episodes "
                  f"of {r['episodes']}, kappa = {r['kappa']:.3f}", "",
                  "| quantity | MAE, true geometry | MAE, sensed geometry | cost of sensing |"
                  " MAE, sensed local fit | median 1-sigma (true) | within 2 sigma (true) |",
                  "|---|---|---|---|---|---|---|"]
        for p in PARAMS:
            name, unit, f = DISPLAY[p]
            t, s = r["true"]["mae"][p] * f, r["sensed"]["mae"][p] * f
            loc = r["sensed_local"]["mae"][p] * f
            lines.append(f"| {name} ({unit}) | {t:.3g} | {s:.3g} | {s - t:+.3g} | {loc:.3g} | "
                         f"{r['true']['median_sigma'][p] * f:.3g} | "
                         f"{r['true']['within_2_sigma'][p]:.0%} |")
        for key, label in (("in_window", "force, fitted window"),
                           ("next_window", "force, next window")):
            t, s = r["true"][f"force_rms_{key}_n"], r["sensed"][f"force_rms_{key}_n"]
            tr, sr = r["true"][f"force_rel_{key}"], r["sensed"][f"force_rel_{key}"]
            lo, lr = (r["sensed_local"][f"force_rms_{key}_n"],
                      r["sensed_local"][f"force_rel_{key}"])
            lines.append(f"| {label} (kN RMS) | {t / 1e3:.3g} ({tr:.1%}) | "
                         f"{s / 1e3:.3g} ({sr:.1%}) | {(s - t) / 1e3:+.3g} | "
                         f"{lo / 1e3:.3g} ({lr:.1%}) | | |")
        lines += ["", "Calibration of the reported sigma (true geometry; share of held-out "
                  "windows whose truth lies within +-1 / +-2 sigma; a calibrated Gaussian "
                  "gives 68 % / 95 %), the inflation factor measured on the first half of "
                  "the held-out episodes and the coverage it gives on the second half:", "",
                  "| quantity | +-1 sigma | +-2 sigma | inflation | +-1 / +-2 sigma inflated |",
                  "|---|---|---|---|---|"]
        cal, inf = r["true"]["calibration"], r["true"]["calibration_inflated"]
        for j, p in enumerate(PARAMS):
            lines.append(f"| {DISPLAY[p][0]} | {cal['within_1_sigma'][j]:.0%} | "
                         f"{cal['within_2_sigma'][j]:.0%} | x{r['true']['inflation'][p]:.2f} | "
                         f"{inf['within_1_sigma'][j]:.0%} / {inf['within_2_sigma'][j]:.0%} |")
        lines += ["", f"Mean measured force {r['true']['mean_measured_force_n'] / 1e3:.3g} kN. "
                  f"Seed, for comparison: {SEED_FORCE_ERROR}.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m soildoze.research.estimate --data DIR [DIR ...] [--json FILE]``."""
    ap = argparse.ArgumentParser(prog="python -m soildoze.research.estimate",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, nargs="+", help="dataset folders")
    ap.add_argument("--window", type=int, default=None,
                    help="steps per window (120 physics steps for the rig, 24 env steps for a "
                         "machine)")
    ap.add_argument("--holdout", type=float, default=0.3, help="share of held-out episodes")
    ap.add_argument("--json", help="also write the reports here")
    args = ap.parse_args(argv)
    try:
        reports = [evaluate(d, holdout=args.holdout, length=args.window) for d in args.data]
    except soildoze.SoilDozeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(markdown(reports))
    if args.json:
        Path(args.json).write_text(json.dumps(reports, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
