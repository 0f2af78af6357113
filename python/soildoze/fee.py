"""The Fundamental Equation of Earthmoving, vectorised over numpy arrays.

The computation runs in Rust (``soildoze._core.fee_batch``) with the GIL released; this
module only checks types and broadcasts. Sign convention (the seed's): ``force`` is the
force of the tool on the soil per metre of blade width, ``fx = F sin(rho + delta - alpha)``
along travel and ``fz = F cos(rho + delta - alpha)`` up; the force on the blade is the
negative.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from soildoze import _core

#: Keys of the dict :func:`fee` returns.
#: Most evaluations one call broadcasts to: the nine inputs and nine outputs take about
#: 1.4 GB at this size, so a mistaken outer product is refused before it is copied.
MAX_EVALUATIONS = 10_000_000

FEE_OUTPUT_KEYS = ("force", "fx", "fz", "beta", "n_gamma", "n_c", "n_q", "n_ca", "singular")

_ARGUMENTS = (
    "depth",
    "blade_angle",
    "surface_angle",
    "friction_angle",
    "cohesion",
    "unit_weight",
    "tool_friction_angle",
    "adhesion",
    "surcharge",
)


def _as_float_array(name: str, value: Any) -> NDArray[np.float64]:
    """Converts one argument to a float64 array, refusing non-numeric input by name."""
    if isinstance(value, (str, bytes)) or value is None:
        raise _core.InvalidArgument(
            f"{name}: expected a real number or array of real numbers, got {type(value).__name__}"
        )
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise _core.InvalidArgument(
            f"{name}: expected a real number or array of real numbers, got {value!r}"
        ) from exc
    if arr.dtype.kind not in "iuf":
        raise _core.InvalidArgument(
            f"{name}: expected a real number or array of real numbers, got dtype {arr.dtype}"
        )
    return arr.astype(np.float64, copy=False)


def fee(
    *,
    depth: ArrayLike,
    blade_angle: ArrayLike,
    surface_angle: ArrayLike,
    friction_angle: ArrayLike,
    cohesion: ArrayLike,
    unit_weight: ArrayLike,
    tool_friction_angle: ArrayLike,
    adhesion: ArrayLike,
    surcharge: ArrayLike,
    singular_force_per_depth: float = 5.0e6,
    singular_depth_offset: float = 0.05,
) -> dict[str, NDArray[Any]]:
    """Evaluates the FEE for a flat blade in sloped terrain, per metre of blade width.

    Every argument is a scalar or an array; they broadcast together. The failure angle
    ``beta*`` (argmin of ``N_gamma``) is solved for every element.

    Args:
        depth: Cut depth perpendicular to the surface, m. ``<= 0`` is no contact (zero force).
        blade_angle: Blade angle to the surface ``rho``, rad, in (0, pi), and greater than
            ``surface_angle``.
        surface_angle: Surface inclination ``alpha``, rad, in (-pi/2, pi/2), positive rising
            ahead of the blade.
        friction_angle: Soil internal friction angle ``phi``, rad, in [0, pi/2).
        cohesion: Soil cohesion ``c``, Pa, >= 0.
        unit_weight: Soil moist unit weight ``gamma``, N/m^3, >= 0.
        tool_friction_angle: Soil-tool friction angle ``delta``, rad, in (-pi/2, pi/2).
        adhesion: Soil-tool adhesion ``c_a``, Pa.
        surcharge: Surcharge force on the wedge ``Q``, N per metre of width, >= 0.
        singular_force_per_depth: ``C2`` of the singular fallback ``C2 (d + D0)``, N/m^2;
            also the cap of the regular branch, which keeps the force continuous.
        singular_depth_offset: ``D0`` of the fallback, m.

    Returns:
        A dict of arrays of the broadcast shape: ``force``, ``fx``, ``fz`` (N/m), ``beta``
        (rad), ``n_gamma``, ``n_c``, ``n_q``, ``n_ca`` and ``singular`` (bool, the fallback
        gives the force).

    Raises:
        soildoze.InvalidArgument: (a ``ValueError``) for non-numeric, NaN or infinite values,
            angles outside their range, or shapes that do not broadcast. The message names the
            argument, what was expected and what arrived.
    """
    values = dict(zip(_ARGUMENTS, (depth, blade_angle, surface_angle, friction_angle, cohesion,
                                   unit_weight, tool_friction_angle, adhesion, surcharge),
                      strict=True))
    arrays = {name: _as_float_array(name, v) for name, v in values.items()}
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError as exc:
        shapes = ", ".join(f"{k}{a.shape}" for k, a in arrays.items() if a.ndim)
        raise _core.InvalidArgument(
            f"arguments: expected shapes that broadcast together, got {shapes}"
        ) from exc
    size = math.prod(shape)
    if size > MAX_EVALUATIONS:
        shapes = ", ".join(f"{k}{a.shape}" for k, a in arrays.items() if a.ndim)
        raise _core.InvalidArgument(
            f"arguments: expected at most {MAX_EVALUATIONS:,} evaluations in one call, got "
            f"{size:,} from the broadcast of {shapes}"
        )
    for name, v in (("singular_force_per_depth", singular_force_per_depth),
                    ("singular_depth_offset", singular_depth_offset)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise _core.InvalidArgument(f"{name}: expected a real number, got {v!r}")
    flat = [np.ascontiguousarray(np.broadcast_to(a, shape)).reshape(-1) for a in arrays.values()]
    out = _core.fee_batch(*flat, float(singular_force_per_depth), float(singular_depth_offset))
    return {k: out[k].reshape(shape) for k in FEE_OUTPUT_KEYS}
