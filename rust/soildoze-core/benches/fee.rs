//! FEE evaluations per second on one core, beta* solved every time.
//!
//! `cargo bench -p soildoze-core --bench fee`. Prints the solver beside a plain
//! golden-section minimisation of N_gamma (the textbook way) measured in the same run.
use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Instant;

use soildoze_core::soil::fee::{factors, fee, FeeInput, SingularFallback};

/// Deterministic inputs spread over the physical domain (a 64-bit LCG, no RNG crate).
fn inputs(n: usize) -> Vec<FeeInput> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut u = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let phi = (5.0 + 50.0 * u()).to_radians();
            FeeInput {
                depth: 0.01 + 0.5 * u(),
                blade_angle: (45.0 + 90.0 * u()).to_radians(),
                surface_angle: (-20.0 + 40.0 * u()).to_radians().max(-phi),
                friction_angle: phi,
                cohesion: 50_000.0 * u(),
                unit_weight: 12_000.0 + 12_000.0 * u(),
                tool_friction_angle: (30.0 * u()).to_radians(),
                adhesion: 5_000.0 * u(),
                surcharge: 2_000.0 * u(),
            }
        })
        .collect()
}

fn golden_force(i: &FeeInput) -> f64 {
    let (rho, alpha, phi, delta) = (i.blade_angle, i.surface_angle, i.friction_angle, i.tool_friction_angle);
    let ng = |b: f64| factors(b, rho, alpha, phi, delta).n_gamma;
    let (mut a, mut b) = (1e-9, (PI - (delta + rho + phi)).min(PI - rho) - 1e-9);
    if b <= a {
        return 0.0;
    }
    let r = (5f64.sqrt() - 1.0) / 2.0;
    // 50 iterations: the bracket shrinks to 1e-10 of its width.
    for _ in 0..50 {
        let (x1, x2) = (b - r * (b - a), a + r * (b - a));
        if ng(x1) < ng(x2) {
            b = x2;
        } else {
            a = x1;
        }
    }
    let w = factors(0.5 * (a + b), rho, alpha, phi, delta);
    let d = i.depth;
    i.unit_weight * d * d * w.n_gamma + i.cohesion * d * w.n_c + i.surcharge * w.n_q + i.adhesion * d * w.n_ca
}

fn rate(label: &str, n: usize, reps: usize, mut f: impl FnMut() -> f64) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        black_box(f());
        best = best.min(t.elapsed().as_secs_f64());
    }
    let per_s = n as f64 / best;
    println!(
        "{label:<44} {:>8.2} M evaluations/s  ({:.1} ns each, best of {reps})",
        per_s / 1e6,
        1e9 / per_s
    );
    per_s
}

fn main() {
    let n = 1_000_000;
    let xs = inputs(n);
    let fb = SingularFallback::default();
    println!("FEE on one core, {n} inputs over the physical domain, beta* solved each time");
    let ours = rate("soildoze fee (closed form + safeguarded Newton)", n, 7, || {
        xs.iter().map(|i| fee(black_box(i), &fb).force).sum()
    });
    let peer = rate("peer: golden-section on N_gamma (50 iters)", n / 10, 3, || {
        xs[..n / 10].iter().map(|i| golden_force(black_box(i))).sum()
    });
    println!("speed-up over golden section: {:.1}x", ours / peer);
}
