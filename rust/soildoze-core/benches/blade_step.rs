//! Cost of one 1/60 s physics step of a 2 m blade cutting on 0.05 m cells.
//!
//! `cargo bench -p soildoze-core --bench blade_step`. Prints the default-physics scene
//! (erosion and compaction on) beside the FEE-only scene (neither) and with each subsystem
//! alone, all measured in the same run; one core. The last lines put the steps with
//! erosion beside the same steps without it. The scenes take turns, one run each per
//! round, every round on the same terrain; each run is timed in slices of 20 steps and
//! each slice keeps its fastest round. On a shared machine a run as long as erosion's is
//! otherwise preempted in every round while the light scenes' short runs slip through,
//! which inflates the ratio by the machine's load.
use std::hint::black_box;
use std::time::Instant;

use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::tool::blade::BladePose;
use soildoze_core::world::SoilWorld;

const ROUNDS: usize = 7;
/// Timed steps per run, and the slices they are timed in.
const STEPS: usize = 480;
const SLICE: usize = 20;

/// One run of `scene` (terrain seed 0, so every round does the same work): the time of
/// each slice of `SLICE` steps, s.
fn run_slices(scene: &Scene) -> Vec<f64> {
    let dt = scene.dt_s;
    let mut world = SoilWorld::new(scene, 0, None).unwrap();
    let speed = 0.5;
    let mut pose = BladePose { edge: [1.0, 0.0, -0.15], yaw: 0.0, angle: 80f64.to_radians() };
    // Warm up: let the pile and the windrows form before timing.
    for _ in 0..120 {
        pose.edge[0] += speed * dt;
        black_box(world.step(pose, [speed, 0.0, 0.0]));
    }
    (0..STEPS / SLICE)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..SLICE {
                pose.edge[0] += speed * dt;
                black_box(world.step(pose, [speed, 0.0, 0.0]));
            }
            t.elapsed().as_secs_f64()
        })
        .collect()
}

fn main() {
    let off =
        |keys: &[&str]| keys.iter().map(|k| (k.to_string(), OverrideValue::Bool(false))).collect::<Vec<_>>();
    let mut settle = off(&["compaction"]);
    // The scene relaxes 80 % of a cell's excess per visit (rate 0.4); settling it whole
    // costs fewer visits.
    settle.push(("erosion.rate".into(), OverrideValue::Float(0.5)));
    let cases: Vec<(&str, Scene)> = [
        ("blade_default: erosion + compaction", "blade_default", vec![]),
        ("blade_default, erosion only", "blade_default", off(&["compaction"])),
        ("blade_default, compaction only", "blade_default", off(&["erosion"])),
        ("blade_default, neither", "blade_default", off(&["erosion", "compaction"])),
        ("blade_fee (FEE only, d_cutoff 2 m)", "blade_fee", vec![]),
        ("blade_default, erosion only, rate 0.5", "blade_default", settle),
    ]
    .into_iter()
    .map(|(label, name, overrides)| (label, Scene::load(name, &overrides).unwrap()))
    .collect();
    // Per scene and slice, the fastest of the rounds; a scene's step is their sum over
    // the steps. The slices are short (well under a scheduler's time slice for the
    // lighter scenes, a few for erosion), so each escapes the other jobs in some round.
    let mut fastest = vec![vec![f64::INFINITY; STEPS / SLICE]; cases.len()];
    for _ in 0..ROUNDS {
        for (f, (_, scene)) in fastest.iter_mut().zip(&cases) {
            for (a, b) in f.iter_mut().zip(run_slices(scene)) {
                *a = a.min(b);
            }
        }
    }
    let best: Vec<f64> = fastest.iter().map(|f| f.iter().sum::<f64>() / STEPS as f64 * 1e6).collect();
    println!("2 m blade, 10 slices, 0.15 m cut at 0.5 m/s, 0.05 m cells, dt = 1/60 s (best of {ROUNDS})");
    for ((label, _), b) in cases.iter().zip(&best) {
        println!("{label:<52} {b:>8.1} us/step");
    }
    // Erosion's cost as a multiple of the step without it, both measured in this run.
    let ratio = |label: &str, on: f64, off: f64| {
        println!("{label:<34}{on:>8.1} / {off:>6.1} us = {:>5.2}x", on / off)
    };
    ratio("erosion on / off, compaction on:", best[0], best[2]);
    ratio("erosion on / off, compaction off:", best[1], best[3]);
    ratio("erosion on / off, rate 0.5:", best[5], best[3]);
}
