//! Cost of one 1/60 s physics step of a 2 m blade cutting on 0.05 m cells.
//!
//! `cargo bench -p soildoze-core --bench blade_step`. Prints the default-physics scene
//! (erosion and compaction on) beside the FEE-only scene (neither) and with each subsystem
//! alone, all measured in the same run; one core. The last lines put the steps with
//! erosion beside the same steps without it.
use std::hint::black_box;
use std::time::Instant;

use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::tool::blade::BladePose;
use soildoze_core::world::SoilWorld;

fn per_step_us(label: &str, scene: &str, overrides: &[(String, OverrideValue)]) -> f64 {
    let scene = Scene::load(scene, overrides).unwrap();
    let dt = scene.dt_s;
    let mut best = f64::INFINITY;
    for rep in 0..5 {
        let mut world = SoilWorld::new(&scene, rep, None).unwrap();
        let speed = 0.5;
        let mut pose = BladePose { edge: [1.0, 0.0, -0.15], yaw: 0.0, angle: 80f64.to_radians() };
        // Warm up: let the pile and the windrows form before timing.
        for _ in 0..120 {
            pose.edge[0] += speed * dt;
            black_box(world.step(pose, [speed, 0.0, 0.0]));
        }
        let n = 480;
        let t = Instant::now();
        for _ in 0..n {
            pose.edge[0] += speed * dt;
            black_box(world.step(pose, [speed, 0.0, 0.0]));
        }
        best = best.min(t.elapsed().as_secs_f64() / n as f64);
    }
    println!("{label:<52} {:>8.1} us/step", best * 1e6);
    best * 1e6
}

fn main() {
    let ov = |k: &str, v: bool| vec![(k.to_owned(), OverrideValue::Bool(v))];
    println!("2 m blade, 10 slices, 0.15 m cut at 0.5 m/s, 0.05 m cells, dt = 1/60 s (best of 5)");
    let both = per_step_us("blade_default: erosion + compaction", "blade_default", &[]);
    let erosion = per_step_us("blade_default, erosion only", "blade_default", &ov("compaction", false));
    let compaction = per_step_us("blade_default, compaction only", "blade_default", &ov("erosion", false));
    let neither = per_step_us(
        "blade_default, neither",
        "blade_default",
        &[("erosion".into(), OverrideValue::Bool(false)), ("compaction".into(), OverrideValue::Bool(false))],
    );
    per_step_us("blade_fee (FEE only, d_cutoff 2 m)", "blade_fee", &[]);
    // The scene relaxes 80 % of a cell's excess per visit (rate 0.4); settling it whole
    // costs fewer visits.
    let settle = per_step_us(
        "blade_default, erosion only, rate 0.5",
        "blade_default",
        &[
            ("compaction".into(), OverrideValue::Bool(false)),
            ("erosion.rate".into(), OverrideValue::Float(0.5)),
        ],
    );
    // Erosion's cost as a multiple of the step without it, both measured in this run.
    println!(
        "erosion on / off, compaction on:  {both:>8.1} / {compaction:>6.1} us = {:>5.2}x",
        both / compaction
    );
    println!(
        "erosion on / off, compaction off: {erosion:>8.1} / {neither:>6.1} us = {:>5.2}x",
        erosion / neither
    );
    println!(
        "erosion on / off, rate 0.5:       {settle:>8.1} / {neither:>6.1} us = {:>5.2}x",
        settle / neither
    );
}
