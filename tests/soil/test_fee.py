"""soildoze.fee: closed forms, broadcasting, bad input, and properties over the domain."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import soildoze

FLAT_SAND = dict(
    surface_angle=0.0,
    friction_angle=math.radians(35.0),
    cohesion=0.0,
    unit_weight=17_000.0,
    tool_friction_angle=0.0,
    adhesion=0.0,
    surcharge=0.0,
)


def test_smooth_vertical_blade_matches_rankine_and_miedema():
    phi = np.radians([10.0, 20.0, 30.0, 40.0, 50.0])
    d = 0.25
    out = soildoze.fee(**{**FLAT_SAND, "friction_angle": phi}, depth=d, blade_angle=math.pi / 2)
    kp = np.tan(np.pi / 4 + phi / 2) ** 2
    np.testing.assert_allclose(out["force"], 0.5 * 17_000.0 * d * d * kp, rtol=1e-10)
    np.testing.assert_allclose(out["beta"], np.pi / 4 - phi / 2, atol=1e-10)
    np.testing.assert_allclose(out["n_gamma"], kp / 2, rtol=1e-10)
    assert not out["singular"].any()


def test_returns_every_key_with_the_broadcast_shape():
    out = soildoze.fee(**{**FLAT_SAND, "friction_angle": np.radians([[30.0], [35.0]])},
                       depth=np.array([0.05, 0.1, 0.2]), blade_angle=math.radians(80.0))
    assert set(out) == set(soildoze.FEE_OUTPUT_KEYS)
    for key, value in out.items():
        assert value.shape == (2, 3), key
    assert out["singular"].dtype == np.bool_
    assert out["force"].dtype == np.float64
    # Scalars give 0-d arrays.
    scalar = soildoze.fee(**FLAT_SAND, depth=0.1, blade_angle=1.4)
    assert scalar["force"].shape == ()


def test_no_contact_means_no_force():
    out = soildoze.fee(**FLAT_SAND, depth=np.array([-0.1, 0.0, 1e-3]), blade_angle=1.4)
    assert out["force"][0] == 0.0 and out["force"][1] == 0.0 and out["force"][2] > 0.0
    assert (out["fx"][:2] == 0.0).all() and (out["fz"][:2] == 0.0).all()


def test_cartesian_split_uses_the_seeds_signs():
    rho, delta, alpha = math.radians(80.0), math.radians(15.0), math.radians(5.0)
    out = soildoze.fee(**{**FLAT_SAND, "tool_friction_angle": delta, "surface_angle": alpha},
                       depth=0.1, blade_angle=rho)
    f = float(out["force"])
    assert float(out["fx"]) == pytest.approx(f * math.sin(rho + delta - alpha), rel=1e-12)
    assert float(out["fz"]) == pytest.approx(f * math.cos(rho + delta - alpha), rel=1e-12)


def test_singular_case_uses_fallback():
    phi, delta = math.radians(40.0), math.radians(30.0)
    out = soildoze.fee(**{**FLAT_SAND, "friction_angle": phi, "tool_friction_angle": delta},
                       depth=0.2, blade_angle=math.pi - phi - delta + 0.05,
                       singular_force_per_depth=1e6, singular_depth_offset=0.1)
    assert bool(out["singular"])
    assert float(out["force"]) == pytest.approx(1e6 * 0.3)


@pytest.mark.parametrize(
    ("name", "value", "needle"),
    [
        ("depth", float("nan"), "depth: expected a finite depth"),
        ("blade_angle", 4.0, "blade_angle: expected an angle in (0, pi)"),
        ("friction_angle", -0.1, "friction_angle: expected an angle in [0, pi/2)"),
        ("cohesion", -5.0, "cohesion: expected a finite cohesion >= 0"),
        ("unit_weight", float("inf"), "unit_weight"),
        ("tool_friction_angle", 2.0, "tool_friction_angle"),
        ("surcharge", -1.0, "surcharge"),
        ("adhesion", "strong", "adhesion: expected a real number"),
        ("cohesion", None, "cohesion: expected a real number"),
        ("unit_weight", [1.0, "a"], "unit_weight: expected a real number"),
        ("depth", np.array([1 + 2j]), "depth: expected a real number"),
    ],
)
def test_bad_input_names_the_argument(name, value, needle):
    kwargs = {**FLAT_SAND, "depth": 0.1, "blade_angle": 1.4, name: value}
    with pytest.raises(ValueError, match=None) as info:
        soildoze.fee(**kwargs)
    assert needle in str(info.value)
    assert isinstance(info.value, soildoze.InvalidArgument)
    assert isinstance(info.value, soildoze.SoilDozeError)


def test_bad_element_is_reported_with_its_value_and_index():
    with pytest.raises(soildoze.InvalidArgument, match=r"cohesion.*got -1 at index 2"):
        soildoze.fee(**{**FLAT_SAND, "cohesion": np.array([0.0, 1.0, -1.0])},
                     depth=0.1, blade_angle=1.4)


def test_shapes_that_do_not_broadcast_are_refused():
    with pytest.raises(soildoze.InvalidArgument, match=r"broadcast.*depth\(3,\).*cohesion\(2,\)"):
        soildoze.fee(**{**FLAT_SAND, "cohesion": np.zeros(2)}, depth=np.ones(3), blade_angle=1.4)


def test_blade_must_meet_the_surface_ahead_of_its_edge():
    with pytest.raises(soildoze.InvalidArgument, match="blade_angle: expected an angle greater"):
        soildoze.fee(**{**FLAT_SAND, "surface_angle": 0.5}, depth=0.1, blade_angle=0.4)


def test_missing_keyword_is_a_type_error():
    with pytest.raises(TypeError):
        soildoze.fee(depth=0.1)  # type: ignore[call-arg]


def test_large_batch_matches_elementwise():
    rng = np.random.default_rng(0)
    n = 10_000
    phi = rng.uniform(0.1, 1.0, n)
    kwargs = dict(depth=rng.uniform(0.01, 0.5, n), blade_angle=rng.uniform(0.8, 2.2, n),
                  surface_angle=rng.uniform(-0.1, 0.1, n), friction_angle=phi,
                  cohesion=rng.uniform(0, 5e4, n), unit_weight=rng.uniform(1.2e4, 2.4e4, n),
                  tool_friction_angle=rng.uniform(0, 0.4, n), adhesion=rng.uniform(0, 1e3, n),
                  surcharge=rng.uniform(0, 1e3, n))
    batch = soildoze.fee(**kwargs)
    for i in rng.choice(n, 20, replace=False):
        one = soildoze.fee(**{k: v[i] for k, v in kwargs.items()})
        for key in soildoze.FEE_OUTPUT_KEYS:
            assert one[key] == batch[key][i], key
    assert np.isfinite(batch["force"]).all()


angle = st.floats(min_value=math.radians(5), max_value=math.radians(60))


@settings(max_examples=300, deadline=None)
@given(
    depth=st.floats(0.001, 1.5),
    rho=st.floats(math.radians(30), math.radians(150)),
    phi=angle,
    c=st.floats(0, 2e5),
    gamma=st.floats(1.2e4, 2.4e4),
    delta_frac=st.floats(0, 1),
    k=st.floats(1.0, 3.0),
)
def test_force_grows_with_cohesion_weight_and_depth(depth, rho, phi, c, gamma, delta_frac, k):
    base = dict(depth=depth, blade_angle=rho, surface_angle=0.0, friction_angle=phi, cohesion=c,
                unit_weight=gamma, tool_friction_angle=delta_frac * phi, adhesion=0.0,
                surcharge=0.0)
    f = float(soildoze.fee(**base)["force"])
    assert math.isfinite(f) and f >= 0.0
    for key in ("cohesion", "unit_weight", "depth"):
        bigger = float(soildoze.fee(**{**base, key: base[key] * k})["force"])
        assert bigger >= f * (1 - 1e-12), key


@settings(max_examples=300, deadline=None)
@given(phi=angle, delta=st.floats(0, math.radians(40)), eps=st.floats(1e-12, 1e-6))
def test_continuous_through_the_singular_boundary(phi, delta, eps):
    boundary = math.pi - phi - delta
    kwargs = dict(depth=0.3, surface_angle=0.0, friction_angle=phi, cohesion=1e4,
                  unit_weight=1.8e4, tool_friction_angle=delta, adhesion=0.0, surcharge=0.0)
    below = float(soildoze.fee(**kwargs, blade_angle=boundary - eps)["force"])
    above = float(soildoze.fee(**kwargs, blade_angle=boundary + eps)["force"])
    assert math.isfinite(below) and math.isfinite(above)
    assert below == pytest.approx(above, rel=1e-6)
