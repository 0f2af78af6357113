//! The rigid machine's rollers per track (`[tracks] points`) as a fidelity knob:
//! `cargo run --release -p soildoze-core --example rollers`. For each count it prints the
//! angles at which a slowly tilted machine gives way against their static limits (as
//! `tests/rigid.rs` measures them at the default 8) and the cost of a 1/60 s step on
//! `envs/ctl_default.toml` with the blade cutting (best of 5), as a Markdown table.
use std::hint::black_box;
use std::time::Instant;

use soildoze_core::config::{CtlConfig, Scene};
use soildoze_core::soil::state::GRAVITY;
use soildoze_core::vehicle::tractive::{level_scene, sliding_angle};
use soildoze_core::vehicle::{CtlCommand, RigidCtl};
use soildoze_core::world::SoilWorld;

const DT: f64 = 1.0 / 60.0;
const RELEASED: CtlCommand = CtlCommand { tracks: [0.0; 2], lift: 0.0, pitch: 0.0 };
/// The tilt table's rate, rad/s (0.5 deg/s, as the tests).
const TILT_RATE: f64 = 0.5 * std::f64::consts::PI / 180.0;

fn machine(soil: &str, points: usize, lift: f64) -> (SoilWorld, RigidCtl) {
    let w = SoilWorld::new(&level_scene(soil, DT).unwrap(), 0, None).unwrap();
    let mut cfg = CtlConfig::load("ctl").unwrap();
    cfg.tracks.points = points;
    let mut m = RigidCtl::new(cfg, &w, 8.0, 0.0, 0.0, DT);
    m.set_arms(&w, lift, 0.0);
    (w, m)
}

/// The slope (rad) at which the tilted machine first meets `gave_way`, tilting from
/// `start` about its heading (`cross`) or its y axis (nose down), or None by 60 s.
fn tilt(
    w: &mut SoilWorld,
    m: &mut RigidCtl,
    start: f64,
    cross: bool,
    gave_way: impl Fn(&RigidCtl) -> bool,
) -> Option<f64> {
    for i in 0..(60.0 / DT) as usize {
        let a = start + TILT_RATE * i as f64 * DT;
        let (s, c) = (GRAVITY * a.sin(), -GRAVITY * a.cos());
        m.set_gravity(if cross { [0.0, -s, c] } else { [s, 0.0, c] });
        m.step(w, &RELEASED);
        if gave_way(m) {
            return Some(a);
        }
    }
    None
}

/// (slid at, Mohr-Coulomb limit) on sand, rad.
fn sand_slide(points: usize) -> (Option<f64>, f64) {
    let (mut w, mut m) = machine("sand", points, 0.3);
    let t = &m.config.tracks;
    let area = 2.0 * t.width_m * t.contact_length_m;
    let (_, soil) = w.soil_at(8.0, 0.0).unwrap();
    let limit = sliding_angle(area, soil.cohesion, soil.friction_angle.tan(), m.mass() * GRAVITY);
    let start = 25f64.to_radians();
    (tilt(&mut w, &mut m, start, true, |m| m.velocity()[1] < -0.1), limit)
}

/// (gave way at, static tipping limit) across firm clay, rad: tipping, or sliding as it
/// tips (the downhill track alone holds less than the pull down the slope).
fn clay_tip(points: usize) -> (Option<f64>, f64) {
    let (mut w, mut m) = machine("clay", points, 0.3);
    let limit = (0.5 * m.config.tracks.gauge_m / m.com_height()).atan();
    let gave_way = |m: &RigidCtl| m.state.chassis_roll.abs() > 10f64.to_radians() || m.velocity()[1] < -0.1;
    (tilt(&mut w, &mut m, 35f64.to_radians(), true, gave_way), limit)
}

/// (tipped forward at, static limit) nose down on firm clay with the arms raised, rad.
fn forward_tip(points: usize) -> (Option<f64>, f64) {
    let (mut w, mut m) = machine("clay", points, 1.0);
    for _ in 0..60 {
        m.step(&mut w, &RELEASED);
    }
    let ahead = m.com()[0] - 8.0;
    let limit = ((0.5 * m.config.tracks.contact_length_m - ahead) / m.com_height()).atan();
    let start = limit - 8f64.to_radians();
    (tilt(&mut w, &mut m, start, false, |m| m.state.chassis_pitch < -10f64.to_radians()), limit)
}

/// us per 1/60 s step driving with the blade cutting on `ctl_default` (best of 5).
fn cost_us(points: usize) -> f64 {
    let scene = Scene::load("ctl_default", &[]).unwrap();
    let v = scene.vehicle.clone().unwrap();
    let mut best = f64::INFINITY;
    for rep in 0..5 {
        let mut soil = SoilWorld::new(&scene, rep, None).unwrap();
        let mut cfg = CtlConfig::load(&v.model).unwrap();
        cfg.tracks.points = points;
        let mut m = RigidCtl::new(cfg, &soil, v.start_x_m, v.start_y_m, v.yaw_deg.to_radians(), scene.dt_s);
        let cmd = CtlCommand { tracks: [0.3; 2], lift: 0.0, pitch: 0.0 };
        for _ in 0..30 {
            m.step(&mut soil, &cmd);
        }
        let n = 240;
        let t = Instant::now();
        for _ in 0..n {
            black_box(m.step(&mut soil, &cmd));
        }
        best = best.min(t.elapsed().as_secs_f64() / n as f64);
    }
    best * 1e6
}

fn main() {
    println!("| rollers per track | sand: slides at (limit) | clay: gives way at (tipping limit) | nose down: tips at (limit) | worst error | us per step |");
    println!("|---|---|---|---|---|---|");
    for points in [4, 6, 8, 12, 16] {
        let cases = [sand_slide(points), clay_tip(points), forward_tip(points)];
        let mut cells = Vec::new();
        let mut worst: f64 = 0.0;
        for (got, limit) in cases {
            match got {
                Some(a) => {
                    worst = worst.max((a - limit).abs() / limit);
                    cells.push(format!("{:.1} ({:.1}) deg", a.to_degrees(), limit.to_degrees()));
                }
                None => {
                    worst = f64::INFINITY;
                    cells.push(format!("held by 60 s ({:.1}) deg", limit.to_degrees()));
                }
            }
        }
        let default = if points == 8 { " (default)" } else { "" };
        println!(
            "| {points}{default} | {} | {} | {} | {:.1} % | {:.1} |",
            cells[0],
            cells[1],
            cells[2],
            100.0 * worst,
            cost_us(points)
        );
    }
}
