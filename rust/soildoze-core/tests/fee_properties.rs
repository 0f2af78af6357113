//! Property tests of the FEE over the whole physical domain: finite everywhere, continuous
//! (also through the singular boundary), monotone where the equations say so.
use std::f64::consts::{FRAC_PI_2, PI};

use proptest::prelude::*;
use soildoze_core::assets;
use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::env::rig::{BladeRig, RigCommand, RigProfile};
use soildoze_core::soil::fee::{
    factors, fee, FeeInput, FeeOutput, SingularFallback, SEED_WEDGE_MIN_FRICTION,
};
use soildoze_core::soil::material::SoilMaterial;
use soildoze_core::tool::blade::{BladePose, KEEP_ALIVE_MAX_STEPS};
use soildoze_core::world::SoilWorld;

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
        // The seed's argmin N_gamma where it is well posed: phi and alpha + phi from 5 deg
        // (below, the FEE blends towards the least-force wedge: soil::fee's module docs).
        let seed = i.friction_angle.min(i.surface_angle + i.friction_angle) >= SEED_WEDGE_MIN_FRICTION;
        if seed && !o.singular && o.beta > 1e-3 {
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

/// blade_fee with `extra` lines appended to its `[fee]` table (its last) and surcharge off.
fn blade_fee_with(extra: &str, layers: Option<&str>) -> Scene {
    let mut text = assets::get("blade_fee.toml").unwrap().to_owned();
    assert!(text.trim_end().ends_with("move_up_pressure_pa = 0.0"), "blade_fee's [fee] is no longer last");
    if let Some(layers) = layers {
        let one = "[[soil.layers]]\nmaterial = \"sand\"\n";
        assert!(text.contains(one));
        text = text.replace(one, layers);
    }
    text.push_str(extra);
    let off = [("surcharge_factor".to_owned(), OverrideValue::Float(0.0))];
    Scene::from_toml(&text, "blade_fee (test)", &off).unwrap()
}

fn profile(parts: &[(usize, f64)]) -> RigProfile {
    let mut p = RigProfile::default();
    for &(n, depth) in parts {
        p.depth.extend(std::iter::repeat(depth).take(n));
        p.speed.extend(std::iter::repeat(0.5).take(n));
        p.blade_angle.extend(std::iter::repeat(80f64.to_radians()).take(n));
    }
    p
}

#[test]
fn keep_alive_holds_the_last_force_for_a_bounded_time() {
    // Cut 0.1 m deep for 1 s, then hover 5 cm above the ground, inside the separation limit,
    // for 2 s: the last force is held for KEEP_ALIVE_MAX_STEPS steps, then fades.
    let scene = blade_fee_with("keep_alive = true\nkeep_alive_separation_m = 0.2\n", None);
    let mut rig = BladeRig::new(&scene, 0, None).unwrap();
    let (s, _, _) = rig.run_profile(&profile(&[(60, 0.1), (120, -0.05)])).unwrap();
    // The FEE's share of the force: the carved pile's sliding friction is not held.
    let fee: Vec<f64> = s.fx.iter().zip(&s.pile_drag).map(|(f, p)| f - p).collect();
    let cut = fee[59];
    assert!(cut > 1000.0, "{cut}");
    let held = KEEP_ALIVE_MAX_STEPS as usize;
    assert!(fee[60..60 + held].iter().all(|&f| (f - cut).abs() <= 1e-12 * cut), "{:?}", &fee[55..60 + held]);
    assert!(fee[60 + held] < 0.75 * cut && fee[179].abs() < 1e-9 * cut, "{:?}", &fee[60 + held..]);
}

#[test]
fn each_slice_filters_with_the_material_it_cuts() {
    // A 2 cm sand crust (material 0, filter 0.5) over sand without a filter: the 0.2 m cut
    // is in the lower material, so a change of depth passes at once.
    let sand = assets::get("soils/sand.toml").unwrap();
    assert!(sand.contains("force_filter = 0.5"));
    let dir = std::env::temp_dir().join(format!("soildoze-fee-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("unfiltered_sand.toml");
    std::fs::write(&path, sand.replace("force_filter = 0.5", "force_filter = 0.0")).unwrap();
    let layers = |lower: &str| {
        format!("[[soil.layers]]\nmaterial = \"sand\"\nthickness_m = 0.02\n\n[[soil.layers]]\nmaterial = {lower:?}\n")
    };
    // Step 60 lifts the edge 5 cm in one step (3 m/s up: the wedge slides down the face);
    // from step 61 the cut is steady again.
    let run = |lower: &str| {
        let mut rig = BladeRig::new(&blade_fee_with("", Some(&layers(lower))), 0, None).unwrap();
        // The FEE's share of the force (the carved pile's sliding friction grows with it).
        let s = rig.run_profile(&profile(&[(60, 0.25), (60, 0.2)])).unwrap().0;
        s.fx.iter().zip(&s.pile_drag).map(|(f, p)| f - p).collect::<Vec<_>>()
    };
    let fx = run(&path.to_string_lossy());
    assert!((fx[61] - fx[62]).abs() < 1e-9 * fx[62], "{:?}", &fx[59..63]);
    // The control: the same cut in filtered sand settles over several steps.
    let fx = run("sand");
    assert!((fx[61] - fx[62]).abs() > 0.01 * fx[62], "{:?}", &fx[59..63]);
}

#[test]
fn vertical_motion_counts_towards_the_resampling_distance() {
    // Resampled only after moving 5 cm: a blade pushed 10 cm straight down must resample.
    let scene = blade_fee_with("min_sampling_distance_m = 0.05\n", None);
    let mut world = SoilWorld::new(&scene, 0, None).unwrap();
    let mut pose = BladePose { edge: [1.0, 0.0, -0.1], yaw: 0.0, angle: 80f64.to_radians() };
    let at_01 = world.step(pose, [0.0, 0.0, 0.0]).wrench.force[0];
    pose.edge[2] = -0.2;
    let at_02 = world.step(pose, [0.0, 0.0, -6.0]).wrench.force[0];
    assert!(world.blade.slices.iter().all(|k| (k.diag.depth - 0.2).abs() < 1e-9));
    assert!(at_02 > 1.5 * at_01, "{at_01} -> {at_02}");
}

#[test]
fn lever_arm_is_bounded_by_the_face() {
    // Face 160 deg from the horizontal, 0.3 m deep: d / sin(rho) = 0.88 m, more than the
    // 0.6 m face. The soil's pitch moment about the edge is at most |F| h / 3.
    let scene = blade_fee_with("", None);
    let mut world = SoilWorld::new(&scene, 0, None).unwrap();
    let pose = BladePose { edge: [1.0, 0.0, -0.3], yaw: 0.0, angle: 160f64.to_radians() };
    let w = world.step(pose, [0.5, 0.0, 0.0]).wrench;
    let f = w.force[0].hypot(w.force[2]);
    let h = world.blade.height;
    assert!(f > 0.0 && w.torque[1].abs() <= f * h / 3.0 * (1.0 + 1e-12), "{w:?}");
}
