use super::*;

const DEG: f64 = PI / 180.0;

fn input(d: f64, rho: f64, alpha: f64, phi: f64, delta: f64) -> FeeInput {
    FeeInput {
        depth: d,
        blade_angle: rho,
        surface_angle: alpha,
        friction_angle: phi,
        cohesion: 0.0,
        unit_weight: 17_000.0,
        tool_friction_angle: delta,
        adhesion: 0.0,
        surcharge: 0.0,
    }
}

/// The seed's eq. FEE_dN_dbeta numerator, written as the seed writes it (not through the
/// product-to-sum form the solver uses), for an independent reference.
fn seed_derivative_sign(beta: f64, rho: f64, alpha: f64, phi: f64, delta: f64) -> f64 {
    (1.0 / rho.tan() + 1.0 / beta.tan()) * (delta + rho - alpha).sin()
        - (alpha + phi + beta).sin() * (delta + rho + phi + beta).sin() / beta.sin().powi(2)
}

/// Plain bisection on the seed's derivative, 200 halvings: the reference beta*.
fn reference_beta(rho: f64, alpha: f64, phi: f64, delta: f64) -> f64 {
    let (mut lo, mut hi) = (1e-12, PI - (delta + rho + phi) - 1e-12);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if seed_derivative_sign(mid, rho, alpha, phi, delta) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The minimiser of a unimodal `f` on `[a, b]` by golden-section search (200 steps).
fn golden_min(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (x1, x2) = (b - r * (b - a), a + r * (b - a));
        if f(x1) < f(x2) {
            b = x2;
        } else {
            a = x1;
        }
    }
    0.5 * (a + b)
}

#[test]
fn smooth_vertical_blade_in_flat_sand_fails_at_miedema_angle() {
    // Miedema (2019) 2.10: delta = 0, rho = 90 deg, alpha = 0, c = 0 gives beta = pi/4 - phi/2.
    for phi_deg in [5.0, 20.0, 30.0, 37.5, 45.0, 60.0] {
        let phi = phi_deg * DEG;
        let w = failure_wedge(PI / 2.0, 0.0, phi, 0.0).unwrap();
        let expected = PI / 4.0 - phi / 2.0;
        assert!((w.beta - expected).abs() < 1e-10, "phi={phi_deg}: {} vs {expected}", w.beta);
    }
}

#[test]
fn smooth_vertical_blade_gives_rankine_passive_pressure() {
    // Rankine passive thrust on a smooth vertical wall: P = gamma d^2 Kp / 2 + 2 c d sqrt(Kp)
    // + q d Kp, Kp = tan^2(45 + phi/2). The FEE's surcharge is a force Q = q L1 with L1 the
    // wedge's top length d cot(beta).
    for phi_deg in [10.0, 25.0, 35.0, 50.0] {
        let phi = phi_deg * DEG;
        let kp = (PI / 4.0 + phi / 2.0).tan().powi(2);
        let (d, gamma, c, q) = (0.3, 18_000.0, 12_000.0, 4_000.0);
        let beta = PI / 4.0 - phi / 2.0;
        let mut i = input(d, PI / 2.0, 0.0, phi, 0.0);
        i.unit_weight = gamma;
        i.cohesion = c;
        i.surcharge = q * d / beta.tan();
        let out = fee(&i, &SingularFallback::default());
        let rankine = 0.5 * gamma * d * d * kp + 2.0 * c * d * kp.sqrt() + q * d * kp;
        assert!((out.force - rankine).abs() < 1e-9 * rankine, "phi={phi_deg}: {} vs {rankine}", out.force);
        assert!((out.n_gamma - kp / 2.0).abs() < 1e-12 * kp);
        assert!(!out.singular);
        // Smooth vertical wall: the thrust is horizontal.
        assert!((out.fx - out.force).abs() < 1e-9 * rankine && out.fz.abs() < 1e-9 * rankine);
    }
}

#[test]
fn flat_terrain_reduces_to_mckyes() {
    // McKyes (1989) eqs. 6.29-6.32, the flat-terrain factors, written out independently, and
    // beta* from a golden-section search on that N_gamma.
    let mckyes = |beta: f64, rho: f64, phi: f64, delta: f64| {
        let den = (delta + rho + phi + beta).sin();
        (
            (1.0 / rho.tan() + 1.0 / beta.tan()) * (phi + beta).sin() / (2.0 * den),
            (phi + beta).sin() / den,
            phi.cos() / (beta.sin() * den),
            -(rho + phi + beta).cos() / (rho.sin() * den),
        )
    };
    for (rho_deg, phi_deg, delta_deg) in
        [(90.0, 30.0, 20.0), (80.0, 35.0, 15.0), (60.0, 25.0, 10.0), (45.0, 40.0, 25.0), (110.0, 20.0, 5.0)]
    {
        let (rho, phi, delta) = (rho_deg * DEG, phi_deg * DEG, delta_deg * DEG);
        let w = failure_wedge(rho, 0.0, phi, delta).unwrap();
        let (g, q, c, ca) = mckyes(w.beta, rho, phi, delta);
        for (ours, theirs) in [(w.n_gamma, g), (w.n_q, q), (w.n_c, c), (w.n_ca, ca)] {
            assert!((ours - theirs).abs() < 1e-12 * theirs.abs().max(1.0));
        }
        // Golden-section search on McKyes' N_gamma: accurate to ~1e-8 (N_gamma is flat at
        // its minimum), an independent check of the closed form.
        let f = |b: f64| mckyes(b, rho, phi, delta).0;
        let found = golden_min(f, 1e-6, PI - (delta + rho + phi) - 1e-6);
        assert!((w.beta - found).abs() < 1e-6, "rho={rho_deg}: {} vs {found}", w.beta);
        assert!(w.n_gamma <= f(w.beta + 1e-4) && w.n_gamma <= f(w.beta - 1e-4));
    }
}

#[test]
fn cohesion_factor_is_least_at_miedemas_cohesive_angle() {
    // Miedema (2019) eq. 8-108: for a purely cohesive cut the force is least at
    // beta = pi/2 - (rho + delta + phi)/2. Minimising our N_c by golden section finds it:
    // a check of the N_c formula independent of the N_gamma solver.
    for (rho_deg, phi_deg, delta_deg) in [(90.0, 0.0, 0.0), (60.0, 20.0, 10.0), (80.0, 30.0, 15.0)] {
        let (rho, phi, delta) = (rho_deg * DEG, phi_deg * DEG, delta_deg * DEG);
        let f = |b: f64| factors(b, rho, 0.0, phi, delta).n_c;
        let expected = PI / 2.0 - (rho + delta + phi) / 2.0;
        assert!((golden_min(f, 1e-6, PI - (delta + rho + phi) - 1e-6) - expected).abs() < 1e-6);
    }
}

#[test]
fn beta_matches_bisection_on_the_seeds_derivative_over_the_domain() {
    let mut worst: f64 = 0.0;
    for rho_deg in (20..=150).step_by(10) {
        for alpha_deg in (-30..=30).step_by(10) {
            for phi_deg in (5..=60).step_by(5) {
                for delta_deg in [0.0, 5.0, 15.0, 30.0] {
                    let (rho, alpha, phi, delta) =
                        (rho_deg as f64 * DEG, alpha_deg as f64 * DEG, phi_deg as f64 * DEG, delta_deg * DEG);
                    // The physical domain: alpha >= -phi, rho > alpha (the blade meets the
                    // surface ahead of its edge, d' > 0), short of the singular boundary.
                    if alpha < -phi || rho <= alpha || delta + rho + phi >= PI - 1e-3 {
                        continue;
                    }
                    let w = failure_wedge(rho, alpha, phi, delta).unwrap();
                    if seed_derivative_sign(1e-9, rho, alpha, phi, delta) >= 0.0 {
                        continue; // boundary minimum, checked elsewhere
                    }
                    let r = reference_beta(rho, alpha, phi, delta);
                    worst = worst.max((w.beta - r).abs());
                }
            }
        }
    }
    assert!(worst < 1e-10, "worst beta error {worst:e} rad");
}

#[test]
fn vortex_fee_scene_blade_has_no_vertical_force_at_equal_angles() {
    // Seed: blade fixed 10 deg from vertical (rho = 80 deg) with delta = 10 deg gives fz = 0.
    let out = fee(&input(0.1, 80.0 * DEG, 0.0, 30.0 * DEG, 10.0 * DEG), &SingularFallback::default());
    assert!(out.fz.abs() < 1e-9 * out.force && out.fx > 0.0);
    // delta = 15 deg (the seed's D_FEE setting) tilts the force down into the soil.
    let out = fee(&input(0.1, 80.0 * DEG, 0.0, 30.0 * DEG, 15.0 * DEG), &SingularFallback::default());
    assert!(out.fz < 0.0 && (out.fz / out.force + (5.0 * DEG).sin()).abs() < 1e-12);
}

#[test]
fn singular_case_uses_the_fallback_and_joins_it_continuously() {
    let fb = SingularFallback { force_per_depth: 2.0e5, depth_offset: 0.05 };
    let (phi, delta, d) = (40.0 * DEG, 30.0 * DEG, 0.2);
    let boundary = PI - phi - delta; // rho at which delta + rho + phi = pi
    let out = fee(&input(d, boundary + 0.01, 0.0, phi, delta), &fb);
    assert!(out.singular && (out.force - 2.0e5 * 0.25).abs() < 1e-9);
    // Walking rho up to the boundary, F grows to the cap and stays there; no jump.
    let mut prev = fee(&input(d, boundary - 0.2, 0.0, phi, delta), &fb).force;
    let n = 20_000;
    for k in 1..=n {
        let rho = boundary - 0.2 + 0.3 * k as f64 / n as f64;
        let f = fee(&input(d, rho, 0.0, phi, delta), &fb).force;
        assert!(f.is_finite() && f >= prev - 1e-9 * prev, "F fell at rho={rho}");
        assert!(f - prev < 0.01 * fb.force_per_depth * 0.25, "jump at rho={rho}: {prev} -> {f}");
        prev = f;
    }
    for eps in [1e-6, 1e-9, 1e-13] {
        let below = fee(&input(d, boundary - eps, 0.0, phi, delta), &fb).force;
        let above = fee(&input(d, boundary + eps, 0.0, phi, delta), &fb).force;
        assert_eq!(below, above, "eps={eps}");
    }
}

#[test]
fn no_contact_gives_no_force() {
    for d in [0.0, -0.1, f64::NEG_INFINITY] {
        let out = fee(&input(d, 80.0 * DEG, 0.0, 30.0 * DEG, 15.0 * DEG), &SingularFallback::default());
        assert_eq!((out.force, out.fx, out.fz, out.singular), (0.0, 0.0, 0.0, false));
    }
}

#[test]
fn steep_falling_surface_is_evaluated_at_minus_phi() {
    let fb = SingularFallback::default();
    let phi = 30.0 * DEG;
    let at = |alpha: f64| fee(&input(0.2, 80.0 * DEG, alpha, phi, 10.0 * DEG), &fb);
    let edge = at(-phi);
    assert!(edge.force.is_finite() && edge.force >= 0.0);
    assert_eq!(at(-phi - 0.2).force, edge.force);
    assert!((at(-phi + 1e-9).force - edge.force).abs() < 1e-3 * edge.force.max(1.0));
}

#[test]
fn tool_friction_changes_sign_with_the_sliding_direction() {
    let (d, ca) = smooth_tool_friction(0.2, 1000.0, -1.0, 50.0);
    assert!((d - 0.2).abs() < 1e-12 && (ca - 1000.0).abs() < 1e-9);
    let (d, ca) = smooth_tool_friction(0.2, 1000.0, 1.0, 50.0);
    assert!((d + 0.2).abs() < 1e-12 && (ca + 1000.0).abs() < 1e-9);
    assert_eq!(smooth_tool_friction(0.2, 1000.0, 0.0, 50.0), (0.0, 0.0));
    // Smooth: a small velocity gives a proportionally small friction.
    let (d, _) = smooth_tool_friction(0.2, 0.0, -1e-4, 50.0);
    assert!((d - 0.2 * (50.0f64 * 1e-4).tanh()).abs() < 1e-15);
}

#[test]
fn heuristics_scale_cap_and_resist_vertical_motion() {
    let out = fee(&input(0.2, 80.0 * DEG, 0.0, 30.0 * DEG, 15.0 * DEG), &SingularFallback::default());
    let rho = 80.0 * DEG;
    let area = 0.2 / rho.sin() * 0.5;
    let plain = FeeHeuristics::default();
    let (fx, fz) = plain.slice_force(&out, 0.2, rho, 0.5, 0.6, 0.0);
    assert!((fx - 0.5 * out.fx).abs() < 1e-9 && (fz - 0.5 * out.fz).abs() < 1e-9);

    let scaled = FeeHeuristics {
        force_scale: PiecewiseLinear::new(&[[0.5, 2.0], [0.9, 1.0]]).unwrap(),
        ..plain.clone()
    };
    let (fx, _) = scaled.slice_force(&out, 0.2, rho, 0.5, 0.7, 0.0);
    assert!((fx - 1.5 * 0.5 * out.fx).abs() < 1e-9);

    // Cap: |F| <= C6 A_s, direction kept.
    let cap = 0.25 * out.force * 0.5 / area;
    let capped = FeeHeuristics { max_pressure: cap, ..plain.clone() };
    let (fx, fz) = capped.slice_force(&out, 0.2, rho, 0.5, 0.6, 0.0);
    assert!((fx.hypot(fz) - cap * area).abs() < 1e-9 * cap * area);
    assert!((fx / fz - out.fx / out.fz).abs() < 1e-9);

    // Moving down pushes the soil down (blade up); moving up pulls it up.
    let react = FeeHeuristics { move_down_pressure: 1e5, move_up_pressure: 2e4, ..plain };
    let (_, fz_down) = react.slice_force(&out, 0.2, rho, 0.5, 0.6, -1.0);
    let (_, fz_up) = react.slice_force(&out, 0.2, rho, 0.5, 0.6, 1.0);
    assert!((fz_down - 0.5 * out.fz + 1e5 * area).abs() < 1e-6);
    assert!((fz_up - 0.5 * out.fz - 2e4 * area).abs() < 1e-6);
}

#[test]
fn force_filter_is_first_order() {
    let mut f = ForceFilter::new(0.5);
    assert_eq!(f.update(10.0, -2.0), [10.0, -2.0]);
    assert_eq!(f.update(0.0, 0.0), [5.0, -1.0]);
    assert_eq!(f.update(0.0, 0.0), [2.5, -0.5]);
    f.reset();
    assert_eq!(f.update(1.0, 1.0), [1.0, 1.0]);
}

#[test]
fn root_at_the_interval_end_gives_finite_factors() {
    // Found by the property test: delta below -phi (clamped to it) puts the root of the
    // stationarity quadratic at u = +inf, i.e. beta = 0.
    let w = failure_wedge(0.8594376095872386, 0.2548150150071317, 0.34984728112134394, -0.435753773918854)
        .unwrap();
    assert!([w.beta, w.n_gamma, w.n_c, w.n_q, w.n_ca].iter().all(|v| v.is_finite()), "{w:?}");
}

/// The seed's total force at failure angle `beta`, from [`factors`] (the seed's
/// FEE_coeff), for an independent minimisation.
fn force_at(beta: f64, i: &FeeInput) -> f64 {
    let w = factors(beta, i.blade_angle, i.surface_angle, i.friction_angle, i.tool_friction_angle);
    let d = i.depth;
    i.unit_weight * d * d * w.n_gamma + i.cohesion * d * w.n_c + i.surcharge * w.n_q + i.adhesion * d * w.n_ca
}

#[test]
fn smooth_vertical_wall_in_purely_cohesive_soil_gives_tresca() {
    // phi = 0, delta = 0, rho = 90 deg, alpha = 0, q = 0: P = gamma d^2 / 2 + 2 c d on a
    // failure plane at 45 deg. The seed's argmin N_gamma is degenerate here (N_gamma = 1/2
    // for every beta) and used to run to beta = 0 and the cap.
    for (d, c, gamma) in [(0.2, 50e3, 18e3), (0.1, 30e3, 17e3), (0.5, 5e3, 20e3), (0.05, 200e3, 15e3)] {
        let mut i = input(d, PI / 2.0, 0.0, 0.0, 0.0);
        i.cohesion = c;
        i.unit_weight = gamma;
        let out = fee(&i, &SingularFallback::default());
        let tresca = 0.5 * gamma * d * d + 2.0 * c * d;
        assert!(!out.singular, "d={d}: {out:?}");
        assert!((out.force - tresca).abs() < 0.01 * tresca, "d={d}: {} vs Tresca {tresca}", out.force);
        assert!((out.beta - PI / 4.0).abs() < 1e-9, "beta {}", out.beta);
    }
}

#[test]
fn rough_blade_in_frictionless_soil_is_regular_and_least_resistance() {
    // phi = 0 with delta > 0: N_gamma rises from beta = 0, so the seed's beta* was 1e-12
    // and the force the 750 kN/m cap, flagged singular with delta + rho + phi = 95 deg.
    let (d, c, gamma) = (0.2, 50e3, 18e3);
    let tresca = 0.5 * gamma * d * d + 2.0 * c * d;
    for (rho_deg, delta_deg, alpha_deg, ca, q) in [
        (80.0, 15.0, 0.0, 0.0, 0.0),
        (80.0, 15.0, 0.0, 20e3, 3e3),
        (60.0, 10.0, 5.0, 5e3, 0.0),
        (110.0, 20.0, 0.0, 0.0, 1e3),
        (70.0, 20.0, 8.0, 0.0, 0.0),
        (90.0, 30.0, 10.0, 10e3, 0.0),
    ] {
        let mut i = input(d, rho_deg * DEG, alpha_deg * DEG, 0.0, delta_deg * DEG);
        i.cohesion = c;
        i.unit_weight = gamma;
        i.adhesion = ca;
        i.surcharge = q;
        let out = fee(&i, &SingularFallback::default());
        assert!(!out.singular && out.force.is_finite(), "rho={rho_deg}: {out:?}");
        // The upper-bound principle: the least force over every admissible failure plane,
        // found here by golden section on the seed's factors.
        let hi = PI - (delta_deg + rho_deg) * DEG;
        let best = golden_min(|b| force_at(b, &i), 1e-6, hi - 1e-6);
        let least = force_at(best, &i);
        assert!((out.force - least).abs() < 1e-9 * least, "rho={rho_deg}: {} vs {least}", out.force);
        assert!((out.beta - best).abs() < 1e-5, "rho={rho_deg}: beta {} vs {best}", out.beta);
    }
    // The right order: a rough wall leaning back 10 deg resists a little more than a smooth
    // vertical one.
    let mut i = input(d, 80.0 * DEG, 0.0, 0.0, 15.0 * DEG);
    i.cohesion = c;
    i.unit_weight = gamma;
    let f = fee(&i, &SingularFallback::default()).force;
    assert!(f > tresca && f < 1.25 * tresca, "{f} vs Tresca {tresca}");
}

#[test]
fn force_is_continuous_in_phi_from_zero_to_ten_degrees() {
    // rho = 80 deg, delta = 15 deg: from the least-force wedge at phi = 0 to the seed's at 5
    // deg, no singular flag and no step of more than 10 % per 0.5 deg (nor 1 % per 0.01 deg).
    // (Without cohesion both wedges are argmin N_gamma, whose minimum rises like sqrt(phi)
    // from phi = 0: 85.3 to 94.0 N/m over the first half degree, the seed's own FEE.)
    let fb = SingularFallback::default();
    for (c, ca, gamma, q) in
        [(30e3, 10e3, 18e3, 0.0), (2e3, 0.0, 17e3, 0.0), (50e3, 0.0, 18e3, 0.0), (15e3, 2e3, 18e3, 2e3)]
    {
        let at = |phi_deg: f64| {
            let mut i = input(0.1, 80.0 * DEG, 0.0, phi_deg * DEG, 15.0 * DEG);
            (i.cohesion, i.adhesion, i.unit_weight, i.surcharge) = (c, ca, gamma, q);
            fee(&i, &fb)
        };
        for (step, tol) in [(0.5, 0.10), (0.01, 0.01)] {
            let n = (10.0 / step) as usize;
            let mut prev = at(0.0);
            for k in 1..=n {
                let now = at(k as f64 * step);
                assert!(!prev.singular && !now.singular, "c={c} phi={}: singular", k as f64 * step);
                let jump = (now.force - prev.force).abs() / prev.force.min(now.force);
                assert!(jump < tol, "c={c} phi={}: {} -> {}", k as f64 * step, prev.force, now.force);
                prev = now;
            }
        }
    }
}

#[test]
fn fee_keeps_the_seeds_failure_angle_from_five_degrees() {
    // Where argmin N_gamma is well posed (phi and alpha + phi from 5 deg) the FEE is the
    // seed's, whatever the loads.
    for phi_deg in [5.0, 5.5, 7.0, 10.0, 30.0, 45.0] {
        for (rho_deg, alpha_deg, delta_deg) in [(80.0, 0.0, 15.0), (60.0, 3.0, 5.0), (100.0, -2.0, 20.0)] {
            if phi_deg + alpha_deg < 5.0 {
                continue;
            }
            let mut i = input(0.3, rho_deg * DEG, alpha_deg * DEG, phi_deg * DEG, delta_deg * DEG);
            (i.cohesion, i.adhesion, i.surcharge) = (50e3, 10e3, 5e3);
            let seed = failure_wedge(i.blade_angle, i.surface_angle, i.friction_angle, i.tool_friction_angle);
            assert_eq!(fee_wedge(&i), seed, "phi={phi_deg} rho={rho_deg}");
            assert_eq!(fee(&i, &SingularFallback::default()).beta, seed.unwrap().beta);
        }
    }
}

#[test]
fn singular_force_goes_to_zero_with_depth() {
    let fb = SingularFallback::default();
    // delta + rho + phi = 190 deg: no wedge is admissible.
    let singular = |d: f64| fee(&input(d, 130.0 * DEG, 0.0, 40.0 * DEG, 20.0 * DEG), &fb);
    let shallow = singular(1e-4);
    assert!(shallow.singular && shallow.force > 0.0 && shallow.force < 2_000.0, "{shallow:?}");
    // Continuous at D0, the seed's C2 (d + D0) from there on.
    let d0 = fb.depth_offset;
    assert!((singular(d0 * (1.0 - 1e-12)).force - singular(d0).force).abs() < 1e-3);
    assert!((singular(0.3).force - fb.force_per_depth * (0.3 + d0)).abs() < 1e-6);
    // F -> 0 as d -> 0 in every regime: singular, regular with a surcharge on the wedge
    // (Q N_Q > 0 at d = 0+), frictionless cohesive soil.
    let mut surcharged = input(0.0, 80.0 * DEG, 0.0, 30.0 * DEG, 15.0 * DEG);
    surcharged.surcharge = 2e4;
    let mut cohesive = input(0.0, 80.0 * DEG, 0.0, 0.0, 15.0 * DEG);
    cohesive.cohesion = 50e3;
    for base in [input(0.0, 130.0 * DEG, 0.0, 40.0 * DEG, 20.0 * DEG), surcharged, cohesive] {
        let mut prev = f64::INFINITY;
        for d in [1e-2, 1e-3, 1e-4, 1e-6, 1e-9, 1e-12] {
            let f = fee(&FeeInput { depth: d, ..base }, &fb).force;
            assert!(f <= 2.0 * fb.force_per_depth * d + 1e-12 && f <= prev, "{base:?} d={d}: {f}");
            prev = f;
        }
    }
}

#[test]
fn wedge_slides_up_the_face_whatever_the_face_angle() {
    let (sand, v) = (input(0.1, 0.0, 0.0, 36.0 * DEG, 20.0 * DEG), 0.5);
    for face_deg in [60.0, 85.0, 89.0, 90.0, 91.0, 106.0, 120.0] {
        let i = FeeInput { blade_angle: face_deg * DEG, ..sand };
        let beta = fee_wedge(&i).unwrap().beta;
        let v_rel = wedge_sliding_velocity([v, 0.0], 0.0, i.blade_angle, beta);
        assert!((v_rel - v * beta.sin() / (i.blade_angle + beta).sin()).abs() < 1e-12 && v_rel > 0.0);
        // Pushed forward the friction keeps its sign through vertical (the seed's v.i_b
        // flips it at 90 deg).
        // (Far forward the wedge thins and its sliding slows into the tanh's fade.)
        let (delta, _) = moving_tool_friction(&i, [v, 0.0], 100.0);
        let tol = if face_deg <= 91.0 { 1e-9 } else { 0.05 };
        assert!((delta / (20.0 * DEG) - 1.0).abs() < tol, "face {face_deg}: delta {delta}");
    }
    // A vertical blade pushed down: the soil slides up the face; pulled up: down it.
    let i = FeeInput { blade_angle: PI / 2.0, ..sand };
    assert!(moving_tool_friction(&i, [0.0, -0.5], 100.0).0 > 0.19 * 20.0 * DEG);
    assert!(moving_tool_friction(&i, [0.0, 0.5], 100.0).0 < -0.19 * 20.0 * DEG);
    // The blade's own velocity along the face agrees where the face leans back and the
    // soil barely moves (a thin wedge on a blade pushed down).
    let w = [0.0, -1.0];
    let beta = fee_wedge(&FeeInput { blade_angle: 70.0 * DEG, ..sand }).unwrap().beta;
    let v_rel = wedge_sliding_velocity(w, 0.0, 70.0 * DEG, beta);
    assert!((v_rel - beta.cos() / (70.0 * DEG + beta).sin()).abs() < 1e-12);
}

#[test]
fn face_angle_sweep_force_rises_for_every_preset() {
    // Each preset at its relative density, 0.1 m deep, pushed forward at 0.5 m/s, the face
    // from 70 to 110 deg: the FEE with the friction of the sliding wedge never falls (the
    // seed's v.i_b halved it past vertical).
    use crate::soil::material::SoilMaterial;
    for name in SoilMaterial::preset_names() {
        let m = SoilMaterial::preset(name).unwrap();
        let h = m.fee_heuristics();
        let p = m.properties(m.void_ratio_at(m.density.relative_density));
        let mut prev = 0.0;
        for k in 0..=80 {
            let rho = (70.0 + 0.5 * k as f64) * DEG;
            let mut i = FeeInput {
                depth: 0.1,
                blade_angle: rho,
                surface_angle: 0.0,
                friction_angle: p.friction_angle,
                cohesion: p.cohesion,
                unit_weight: p.unit_weight,
                tool_friction_angle: p.tool_friction_angle,
                adhesion: p.adhesion,
                surcharge: 0.0,
            };
            (i.tool_friction_angle, i.adhesion) = moving_tool_friction(&i, [0.5, 0.0], h.tangent_fade);
            let out = fee(&i, &h.singular);
            // The blade's path: the same force from the wedge moving_wedge solved.
            let (moving, wedge) = moving_wedge(
                &FeeInput { tool_friction_angle: p.tool_friction_angle, adhesion: p.adhesion, ..i },
                [0.5, 0.0],
                h.tangent_fade,
            );
            let by_parts = fee_at(&moving, wedge, &h.singular);
            assert_eq!((moving, by_parts.force, by_parts.beta), (i, out.force, out.beta));
            assert!(out.force >= 0.99 * prev, "{name} at {} deg: {prev} -> {}", rho / DEG, out.force);
            prev = out.force;
        }
    }
}

#[test]
fn a_surface_falling_towards_minus_phi_stays_bounded_and_continuous() {
    // The far flank of a dumped pile: loose loam (phi 26 deg, c 3 kPa), the blade at 34-60
    // deg to the surface, 0.2 m deep, the surface falling from phi - 10 deg to past phi.
    // argmin N_gamma ran to beta = 0 there (N_c -> inf, 5e14 N/m of cohesion term). Now:
    // no singular flag, the force far below the fallback's cap the degenerate wedge ran
    // into, and continuous: no step over 1 % per 0.01 deg. Per 0.5 deg the steepest step
    // is 10.5 % (rho 34, alpha + phi 3.5 deg), where the blend sheds the seed's force as it
    // rises towards the degenerate limit: under 15 %.
    let fb = SingularFallback::default();
    let phi = 26.0;
    let cap = fb.force(0.2);
    for rho in [34.0, 45.0, 60.0] {
        for delta in [18.0, -18.0] {
            let at = |alpha_deg: f64| {
                let mut i = input(0.2, rho * DEG, alpha_deg * DEG, phi * DEG, delta * DEG);
                (i.cohesion, i.adhesion, i.unit_weight) = (3e3, 0.0, 15e3);
                fee(&i, &fb)
            };
            for (step, tol) in [(0.5, 0.15), (0.01, 0.01)] {
                let n = (15.0 / step) as usize;
                let mut prev = at(-phi + 10.0);
                for k in 1..=n {
                    let alpha = -phi + 10.0 - step * k as f64;
                    let now = at(alpha);
                    assert!(!now.singular, "rho={rho} delta={delta} alpha={alpha}: singular");
                    assert!(
                        now.force < 0.05 * cap,
                        "rho={rho} alpha={alpha}: {} N/m, the cap {cap}",
                        now.force
                    );
                    let jump = (now.force - prev.force).abs() / prev.force.min(now.force);
                    assert!(
                        jump < tol,
                        "rho={rho} delta={delta} alpha={alpha}: {} -> {}",
                        prev.force,
                        now.force
                    );
                    prev = now;
                }
            }
        }
    }
}
