"""Hypothesis over every numeric scene key: a hostile value either builds an env that
steps finite within its observation space, or is refused with a ``SoilDozeError``; never a
crash, a panic or a NaN."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import soildoze


def _numeric_leaves(table: dict, prefix: str = "") -> list[str]:
    out: list[str] = []
    for k, v in table.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            out += _numeric_leaves(v, path + ".")
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append(path)
    return out


SCENES = ("soildoze_blade_v0", "soildoze_v0")
KEYS = {s: sorted(_numeric_leaves(soildoze.Sim(s).scene_config)) for s in SCENES}
HOSTILE = st.sampled_from(
    [math.nan, math.inf, -math.inf, 0, 0.0, -1, -1.0, 1e300, -1e300, 1e-300, 2**63 - 1, -(2**63)]
)
FINITE = st.floats(allow_nan=False, allow_infinity=False)
VALUES = HOSTILE | FINITE | st.integers(-(2**63), 2**63 - 1)


# Derandomized, with no example database: the same examples every run, nothing written.
@settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(scene=st.sampled_from(SCENES), data=st.data(), value=VALUES)
def test_any_value_of_any_key_is_refused_or_steps_finite(scene: str, data, value) -> None:
    key = data.draw(st.sampled_from(KEYS[scene]), label="key")
    try:
        sim = soildoze.Sim(scene, **{key: value})
    except soildoze.SoilDozeError as e:
        assert str(e), key
        return
    obs, _ = sim.reset(0)
    bound = sim.obs_bound
    for _ in range(3):
        assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= bound), (key, value)
        obs, reward, terminated, info = sim.step([0.5, -0.5])
        assert math.isfinite(reward), (key, value)
        # The ground truth under an edge past the grid's end is NaN by design (README, Info).
        numbers = [v for k, v in info.items() if isinstance(v, float) and not k.startswith("soil_")]
        assert np.all(np.isfinite(numbers)), (key, value)
        if terminated:
            break


def test_the_fuzz_covers_the_task_the_grid_the_blade_and_the_machine() -> None:
    keys = set(KEYS["soildoze_v0"])
    for k in ("task.frame_skip", "grid.cell_size_m", "blade.slices", "vehicle.start_x_m",
              "fee.weight_lambda"):
        assert k in keys
