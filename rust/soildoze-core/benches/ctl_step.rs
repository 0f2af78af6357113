//! Cost of one 1/60 s physics step of the compact track loader on `envs/ctl_default.toml`
//! (0.1 m cells), with its blade raised (the machine alone) and cutting, and with each
//! soil subsystem on alone: `cargo bench -p soildoze-core --bench ctl_step`. One core,
//! all in the same run, best of 5. The rapier3d rigid machine (`dynamics = "rigid"`) runs
//! the same motions beside the quasi-static one.
use std::hint::black_box;
use std::time::Instant;

use soildoze_core::config::{CtlConfig, OverrideValue, Scene};
use soildoze_core::vehicle::{CtlCommand, MachineWorld, RigidCtl};
use soildoze_core::world::SoilWorld;

fn per_step_us(label: &str, overrides: &[(String, OverrideValue)], lift: f64) -> f64 {
    let scene = Scene::load("ctl_default", overrides).unwrap();
    let dt = scene.dt_s;
    let mut best = f64::INFINITY;
    for rep in 0..5 {
        let mut m = MachineWorld::new(&scene, rep, None).unwrap();
        // Arms to `lift` with the tracks stopped, then half a second of driving.
        for _ in 0..120 {
            let rate = ((lift - m.ctl.state.lift) / (m.ctl.config.arm.max_rate_rad_s * dt)).clamp(-1.0, 1.0);
            m.step(&CtlCommand { tracks: [0.0; 2], lift: rate, pitch: 0.0 });
        }
        let cmd = CtlCommand { tracks: [0.3; 2], lift: 0.0, pitch: 0.0 };
        for _ in 0..30 {
            black_box(m.step(&cmd));
        }
        let n = 240;
        let t = Instant::now();
        for _ in 0..n {
            black_box(m.step(&cmd));
        }
        best = best.min(t.elapsed().as_secs_f64() / n as f64);
    }
    println!("{label:<48} {:>8.1} us/step", best * 1e6);
    best * 1e6
}

/// [`per_step_us`] for the rigid machine.
fn rigid_per_step_us(label: &str, overrides: &[(String, OverrideValue)], lift: f64) -> f64 {
    let scene = Scene::load("ctl_default", overrides).unwrap();
    let dt = scene.dt_s;
    let v = scene.vehicle.clone().unwrap();
    let mut best = f64::INFINITY;
    for rep in 0..5 {
        let mut soil = SoilWorld::new(&scene, rep, None).unwrap();
        let cfg = CtlConfig::load(&v.model).unwrap();
        let mut m = RigidCtl::new(cfg, &soil, v.start_x_m, v.start_y_m, v.yaw_deg.to_radians(), dt);
        for _ in 0..120 {
            let rate = ((lift - m.state.lift) / (m.config.arm.max_rate_rad_s * dt)).clamp(-1.0, 1.0);
            m.step(&mut soil, &CtlCommand { tracks: [0.0; 2], lift: rate, pitch: 0.0 });
        }
        let cmd = CtlCommand { tracks: [0.3; 2], lift: 0.0, pitch: 0.0 };
        for _ in 0..30 {
            black_box(m.step(&mut soil, &cmd));
        }
        let n = 240;
        let t = Instant::now();
        for _ in 0..n {
            black_box(m.step(&mut soil, &cmd));
        }
        best = best.min(t.elapsed().as_secs_f64() / n as f64);
    }
    println!("{label:<48} {:>8.1} us/step", best * 1e6);
    best * 1e6
}

fn main() {
    let off =
        |keys: &[&str]| keys.iter().map(|k| (k.to_string(), OverrideValue::Bool(false))).collect::<Vec<_>>();
    println!("CTL on ctl_default (20 x 6 m, 0.1 m cells), belts at 1 m/s, dt = 1/60 s (best of 5)");
    // The two run different motions (a raised blade lets the machine reach its belt speed),
    // so their difference is not the blade's share: compare like with like below.
    per_step_us("blade raised, no erosion or compaction", &off(&["erosion", "compaction"]), 0.3);
    per_step_us("blade cutting, no erosion or compaction", &off(&["erosion", "compaction"]), 0.0);
    per_step_us("blade cutting, compaction only", &off(&["erosion"]), 0.0);
    per_step_us("blade cutting, erosion only", &off(&["compaction"]), 0.0);
    per_step_us("blade cutting, erosion + compaction (the scene)", &[], 0.0);
    println!("rigid machine (rapier3d), the same motions:");
    rigid_per_step_us("rigid: blade raised, no erosion or compaction", &off(&["erosion", "compaction"]), 0.3);
    rigid_per_step_us(
        "rigid: blade cutting, no erosion or compaction",
        &off(&["erosion", "compaction"]),
        0.0,
    );
    rigid_per_step_us("rigid: blade cutting, erosion + compaction", &[], 0.0);
}
