//! Property tests of the FEE over the whole physical domain: finite everywhere, continuous
//! (also through the singular boundary), monotone where the equations say so.
use std::f64::consts::{FRAC_PI_2, PI};

use proptest::prelude::*;
use soildoze_core::assets;
use soildoze_core::rig::{BladeRig, RigCommand};
use soildoze_core::scene::{OverrideValue, Scene};
use soildoze_core::soil::fee::{factors, fee, FeeInput, FeeOutput, SingularFallback};
use soildoze_core::soil::material::SoilMaterial;

const FB: SingularFallback = SingularFallback { force_per_depth: 5.0e6, depth_offset: 0.05 };

/// Any input the Python API accepts (angles strictly inside their ranges).
fn any_input() -> impl Strategy<Value = FeeInput> {
    (
        -0.2f64..3.0,
        0.01f64..PI - 0.01,
        -FRAC_PI_2 + 0.01..FRAC_PI_2 - 0.01,
        0.0f64..FRAC_PI_2 - 0.01,
        0.0f64..3e5,
        0.0f64..3e4,
        -FRAC_PI_2 + 0.01..FRAC_PI_2 - 0.01,
        -3e5f64..3e5,
        0.0f64..2e5,
    )
        .prop_map(|(depth, rho, alpha, phi, c, gamma, delta, c_a, q)| FeeInput {
            depth,
            blade_angle: rho,
            surface_angle: alpha,
            friction_angle: phi,
            cohesion: c,
            unit_weight: gamma,
            tool_friction_angle: delta,
            adhesion: c_a,
            surcharge: q,
        })
}

/// The physical domain of a soil-cutting blade: phi 5-60 deg, c 0-200 kPa, gamma 12-24
/// kN/m^3, 0 <= c_a <= c, 0 <= delta <= phi, blade 30-150 deg, surface within +-phi and
/// below the blade.
fn physical_input() -> impl Strategy<Value = FeeInput> {
    (
        0.001f64..1.5,
        30f64..150.0,
        -1.0f64..1.0,
        5f64..60.0,
        0.0f64..2e5,
        12e3f64..24e3,
        0.0f64..1.0,
        0.0f64..1.0,
        0.0f64..5e4,
    )
        .prop_map(|(depth, rho_deg, alpha_frac, phi_deg, c, gamma, delta_frac, ca_frac, q)| {
            let phi = phi_deg.to_radians();
            let rho = rho_deg.to_radians();
            FeeInput {
                depth,
                blade_angle: rho,
                surface_angle: (alpha_frac * phi).min(rho - 0.05),
                friction_angle: phi,
                cohesion: c,
                unit_weight: gamma,
                tool_friction_angle: delta_frac * phi,
                adhesion: ca_frac * c,
                surcharge: q,
            }
        })
}

fn all_finite(o: &FeeOutput) -> bool {
    [o.force, o.fx, o.fz, o.beta, o.n_gamma, o.n_c, o.n_q, o.n_ca].iter().all(|v| v.is_finite())
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4000, ..ProptestConfig::default() })]

    #[test]
    fn finite_for_every_accepted_input(i in any_input()) {
        let o = fee(&i, &FB);
        prop_assert!(all_finite(&o), "{i:?} -> {o:?}");
        prop_assert!(o.force <= FB.force_per_depth * (i.depth.max(0.0) + FB.depth_offset));
    }

    #[test]
    fn nonnegative_and_at_the_least_resistance_angle(i in physical_input()) {
        let o = fee(&i, &FB);
        prop_assert!(all_finite(&o) && o.force >= 0.0, "{i:?} -> {o:?}");
        if !o.singular && o.beta > 1e-3 {
            let at = |b: f64| factors(b, i.blade_angle, i.surface_angle, i.friction_angle, i.tool_friction_angle).n_gamma;
            let b_hi = PI - (i.tool_friction_angle + i.blade_angle + i.friction_angle);
            if o.beta + 1e-3 < b_hi {
                prop_assert!(o.n_gamma <= at(o.beta - 1e-3) && o.n_gamma <= at(o.beta + 1e-3));
            }
        }
    }

    #[test]
    fn continuous_in_every_angle(i in any_input(), which in 0usize..4) {
        let o = fee(&i, &FB);
        let mut j = i;
        let h = 1e-9;
        match which {
            0 => j.blade_angle += h,
            1 => j.surface_angle += h,
            2 => j.friction_angle += h,
            _ => j.tool_friction_angle += h,
        }
        let p = fee(&j, &FB);
        prop_assert!(close(o.force, p.force, 1e-4), "{i:?}: {} -> {}", o.force, p.force);
    }

    #[test]
    fn continuous_through_the_singular_boundary(i in physical_input(), eps_exp in 6i32..14) {
        // Put rho on either side of delta + rho + phi = pi.
        let rho_star = PI - i.friction_angle - i.tool_friction_angle;
        let eps = 10f64.powi(-eps_exp);
        let at = |rho: f64| fee(&FeeInput { blade_angle: rho, surface_angle: i.surface_angle.min(rho - 0.05), ..i }, &FB);
        let (below, above) = (at(rho_star - eps), at(rho_star + eps));
        prop_assert!(above.singular && all_finite(&below) && all_finite(&above));
        prop_assert!(close(below.force, above.force, 1e-3), "{} vs {}", below.force, above.force);
    }

    #[test]
    fn monotone_in_depth_where_the_linear_terms_are(i in physical_input(), extra in 0.0f64..1.0) {
        let o = fee(&i, &FB);
        // dF/dd = 2 gamma d N_gamma + c N_c + c_a N_ca >= 0 when the linear terms are.
        prop_assume!(i.cohesion * o.n_c + i.adhesion * o.n_ca >= 0.0);
        let deeper = fee(&FeeInput { depth: i.depth + extra, ..i }, &FB);
        prop_assert!(deeper.force >= o.force * (1.0 - 1e-12), "{} -> {}", o.force, deeper.force);
    }

    #[test]
    fn monotone_in_cohesion_unit_weight_and_surcharge(i in physical_input(), k in 1.0f64..3.0) {
        let o = fee(&i, &FB).force;
        for j in [
            FeeInput { cohesion: i.cohesion * k, ..i },
            FeeInput { unit_weight: i.unit_weight * k, ..i },
            FeeInput { surcharge: i.surcharge * k, ..i },
        ] {
            prop_assert!(fee(&j, &FB).force >= o * (1.0 - 1e-12));
        }
    }
}

/// The blade rig's FEE force per unit width, N/m, at the end of a 1 s cut `depth` deep at
/// 0.5 m/s with the face at `face_deg`.
fn rig_force(rig: &mut BladeRig, depth: f64, face_deg: f64) -> f64 {
    rig.reset().unwrap();
    let cmd = RigCommand { depth, speed: 0.5, duration: 1.0, blade_angle: Some(face_deg.to_radians()) };
    let (s, _, _) = rig.run(&cmd).unwrap();
    let n = s.fx.len() - 1;
    s.fx[n].hypot(s.fz[n]) / rig.world.blade.width
}

#[test]
fn rig_force_rises_with_the_face_angle_through_vertical_for_every_preset() {
    // The seed's D_FEE rig (blade_fee, surcharge off) on each preset, 0.1 m deep, moving
    // forward, the face from 70 to 110 deg: the wedge slides up the face throughout, so the
    // friction keeps its sign and the force never falls (with the seed's v.i_b it halved
    // between 89 and 91 deg in sand).
    let text = assets::get("blade_fee.toml").unwrap();
    let off = [("surcharge_factor".to_owned(), OverrideValue::Float(0.0))];
    for name in SoilMaterial::preset_names() {
        let scene_text = text.replace("material = \"sand\"", &format!("material = \"{name}\""));
        assert!(text.contains("material = \"sand\""), "blade_fee no longer names its material");
        let scene = Scene::from_toml(&scene_text, &format!("blade_fee ({name})"), &off).unwrap();
        let mut rig = BladeRig::new(&scene, 0, None).unwrap();
        let mut prev = 0.0;
        for k in 0..=40 {
            let face = 70.0 + k as f64;
            let f = rig_force(&mut rig, 0.1, face);
            assert!(f > 0.0 && f >= 0.99 * prev, "{name} at {face} deg: {prev} -> {f} N/m");
            prev = f;
        }
    }
}
