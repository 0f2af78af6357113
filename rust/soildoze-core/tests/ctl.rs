//! The compact track loader under stiff and extreme cases: released controls, the blade
//! slammed and pressed, full speed into a mound, a 30 degree slope, very soft and very
//! stiff soils, time steps from 1/240 to 1/20 s; and its tractive behaviour.

use soildoze_core::config::CtlConfig;
use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::vehicle::tractive::{cut_at, drawbar_curve, level_scene};
use soildoze_core::vehicle::{CtlCommand, MachineWorld};

#[path = "common/soft_soil.rs"]
mod soft_soil;
use soft_soil::soft_soil;

fn scene(overrides: &[(&str, OverrideValue)]) -> Scene {
    let o: Vec<(String, OverrideValue)> = overrides.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
    Scene::load("ctl_default", &o).expect("the scene loads")
}

/// Runs `secs` of `cmd(t)` and checks every step: finite state, the soil ledger, the
/// tracks on (not under) the ground. Returns the largest energy seen over the first.
fn run(m: &mut MachineWorld, secs: f64, cmd: impl Fn(f64) -> CtlCommand) -> f64 {
    let dt = m.ctl.dt();
    let total0 = m.soil.ledger().total();
    let e0 = m.ctl.energy();
    let mut e_max = e0;
    for i in 0..(secs / dt).round() as usize {
        let t = i as f64 * dt;
        m.step(&cmd(t));
        let s = m.ctl.state;
        let values = [s.position[0], s.position[1], s.position[2], s.speed, s.yaw_rate, s.lift, s.pitch];
        assert!(
            values.iter().chain(s.blade_force.iter()).all(|v| v.is_finite()),
            "non-finite state at t = {t}: {s:?}"
        );
        let drift = (m.soil.ledger().total() - total0).abs();
        assert!(drift < 1e-9 * total0.max(1.0), "soil ledger drifted by {drift} m^3 at t = {t}");
        // Below the surface by no more than the Bekker sinkage (plus a cell's interpolation).
        let deepest = m.ctl.deepest_track_point(&m.soil);
        assert!(
            deepest <= s.sinkage[0].max(s.sinkage[1]) + 0.02,
            "tracks {deepest} m into the ground at t = {t}"
        );
        let [lo, hi] = m.ctl.config.arm.limits_rad;
        assert!(s.lift >= lo - 1e-12 && s.lift <= hi + 1e-12, "lift {} outside its travel", s.lift);
        e_max = e_max.max(m.ctl.energy());
    }
    e_max - e0
}

const RELEASED: CtlCommand = CtlCommand { tracks: [0.0; 2], lift: 0.0, pitch: 0.0 };

#[test]
fn released_controls_gain_no_energy_and_do_not_creep() {
    let mut m = MachineWorld::new(&scene(&[]), 3, None).unwrap();
    let p0 = m.ctl.state.position;
    let gained = run(&mut m, 10.0, |_| RELEASED);
    assert!(gained < 1.0, "gained {gained} J at rest");
    let p = m.ctl.state.position;
    assert!((p[0] - p0[0]).abs() < 1e-3 && (p[1] - p0[1]).abs() < 1e-3, "crept from {p0:?} to {p:?}");
}

#[test]
fn blade_slammed_from_full_height_and_pressed_with_full_force() {
    for rate in [60.0, 240.0] {
        let mut m =
            MachineWorld::new(&scene(&[("dt_s", OverrideValue::Float(1.0 / rate))]), 1, None).unwrap();
        let z0 = m.ctl.state.position[2];
        // Up to the stop, then full down and held there (the cylinder presses at its limit).
        run(&mut m, 10.0, |t| CtlCommand {
            tracks: [0.0; 2],
            lift: if t < 3.5 { 1.0 } else { -1.0 },
            pitch: 0.0,
        });
        let s = m.ctl.state;
        assert!((s.position[2] - z0).abs() < 0.05, "chassis moved {} m vertically", s.position[2] - z0);
        assert!(s.speed.abs() < 1e-3, "the machine moves at {} m/s with its tracks stopped", s.speed);
        assert!(s.track_load.iter().all(|&n| n >= 0.0));
    }
}

#[test]
fn full_speed_into_mounds_at_every_time_step() {
    for rate in [20.0, 30.0, 60.0, 240.0] {
        let mut m =
            MachineWorld::new(&scene(&[("dt_s", OverrideValue::Float(1.0 / rate))]), 2, None).unwrap();
        let top = m.ctl.config.tracks.max_speed_m_s;
        run(&mut m, 6.0, |_| CtlCommand { tracks: [1.0; 2], lift: 0.3, pitch: 0.0 });
        let s = m.ctl.state;
        assert!(s.speed <= top + 1e-9 && s.speed > 0.5 * top, "speed {} at {rate} Hz", s.speed);
        assert!(s.position[0] > 10.0, "travelled only to x = {} at {rate} Hz", s.position[0]);
    }
}

#[test]
fn the_same_commands_give_the_same_trajectory() {
    let go = || {
        let mut m = MachineWorld::new(&scene(&[]), 7, None).unwrap();
        let mut states = Vec::new();
        for i in 0..300 {
            let t = i as f64 / 60.0;
            m.step(&CtlCommand { tracks: [0.4, 0.35], lift: (t * 2.0).sin(), pitch: (t * 3.0).cos() });
            states.push(m.ctl.state);
        }
        states
    };
    let (a, b) = (go(), go());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(format!("{x:?}"), format!("{y:?}"));
    }
}

#[test]
fn thirty_degree_slope_holds_with_the_drive_and_climbs_slower() {
    let slope = 30f64.to_radians().tan();
    let sloped = scene(&[
        ("terrain.slope_x", OverrideValue::Float(slope)),
        ("terrain.mounds.count", OverrideValue::Int(0)),
    ]);
    let mut m = MachineWorld::new(&sloped, 0, None).unwrap();
    assert!(
        (m.ctl.state.chassis_pitch - 30f64.to_radians()).abs() < 0.03,
        "pitch {}",
        m.ctl.state.chassis_pitch
    );
    let x0 = m.ctl.state.position[0];
    let gained = run(&mut m, 5.0, |_| CtlCommand { tracks: [0.0; 2], lift: 0.5, pitch: 0.0 });
    assert!(gained < 1.0, "gained {gained} J parked on the slope");
    // The stopped drive holds it: a slow creep at most.
    assert!((m.ctl.state.position[0] - x0).abs() < 0.05, "slid {} m", m.ctl.state.position[0] - x0);
    run(&mut m, 3.0, |_| CtlCommand { tracks: [0.5; 2], lift: 0.0, pitch: 0.0 });
    let climbing = m.ctl.state.speed;
    let flat = scene(&[("terrain.mounds.count", OverrideValue::Int(0))]);
    let mut f = MachineWorld::new(&flat, 0, None).unwrap();
    run(&mut f, 0.5, |_| CtlCommand { tracks: [0.0; 2], lift: 1.0, pitch: 0.0 });
    run(&mut f, 3.0, |_| CtlCommand { tracks: [0.5; 2], lift: 0.0, pitch: 0.0 });
    assert!(
        climbing > 0.0 && climbing < f.ctl.state.speed,
        "climbing {climbing} m/s, flat {} m/s",
        f.ctl.state.speed
    );
    assert!(
        m.ctl.state.slip[0] > f.ctl.state.slip[0],
        "slip on the slope {:?} vs flat {:?}",
        m.ctl.state.slip,
        f.ctl.state.slip
    );
}

#[test]
fn very_soft_soil_sinks_deep_and_resists_rolling() {
    let dir = std::env::temp_dir().join(format!("soildoze_ctl_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let soft = soft_soil(&dir);
    let firm = drawbar_curve("loam", 0.3, &[0.0], 2.0, None).unwrap()[0];
    let mushy = drawbar_curve(&soft, 0.3, &[0.0], 2.0, None).unwrap()[0];
    let mut m = MachineWorld::new(&level_scene(&soft, 1.0 / 60.0).unwrap(), 0, None).unwrap();
    run(&mut m, 3.0, |_| CtlCommand { tracks: [0.3; 2], lift: 0.5, pitch: 0.0 });
    let sink = m.ctl.state.sinkage[0];
    assert!(sink > 0.1, "sank only {sink} m into the soft soil");
    // The rut's compaction resistance slows it at the same belt speed.
    assert!(mushy.speed < firm.speed && mushy.slip > firm.slip, "soft {mushy:?} vs firm {firm:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn drawbar_pull_grows_with_slip_until_the_tracks_spin() {
    let pulls: Vec<f64> = (0..=9).map(|k| 5000.0 * k as f64).collect();
    for soil in ["sand", "loam", "clay"] {
        let curve = drawbar_curve(soil, 0.3, &pulls, 3.0, None).unwrap();
        for w in curve.windows(2) {
            assert!(w[1].slip >= w[0].slip - 1e-6, "{soil}: slip fell from {:?} to {:?}", w[0], w[1]);
        }
        let last = curve.last().unwrap();
        // 45 kN exceeds both drives' 40 kN: the tracks spin, the machine stops.
        assert!(last.slip > 0.95 && last.speed.abs() < 0.02, "{soil}: {last:?}");
        assert!(curve[1].slip < 0.05, "{soil}: 5 kN already slips {:?}", curve[1]);
    }
}

#[test]
fn at_full_speed_the_drive_s_power_bounds_the_pull_times_the_speed() {
    // Clay's strength (45 kN) is above the drive's 40 kN, so the drive sets the pull: its
    // 40 kN at low speed and, above 1.1 m/s, its 44 kW over the speed. At the belts' top
    // speed a pull of 10 kN leaves the machine near the belt speed; 20 and 30 kN slow it to
    // where the tracks' force times the speed is the power.
    let cfg = CtlConfig::load("ctl").unwrap();
    let power = cfg.tracks.max_drive_power_w;
    let top = cfg.tracks.max_speed_m_s;
    let pulls = [10_000.0, 20_000.0, 30_000.0];
    let curve = drawbar_curve("clay", 1.0, &pulls, 4.0, None).unwrap();
    println!("{curve:?}");
    assert!(curve[0].speed > 0.9 * top && curve[0].speed < top, "10 kN: {:?}", curve[0]);
    for p in &curve[1..] {
        let drawn = p.pull * p.speed / power;
        assert!(drawn < 1.0 + 1e-3 && drawn > 0.93, "{:?}: {:.3} of the power at the drawbar", p, drawn);
    }
}

#[test]
fn a_deep_cut_in_stiff_clay_stalls_the_machine_and_the_tracks_slip() {
    let low = MachineWorld::new(&level_scene("clay", 1.0 / 60.0).unwrap(), 0, None)
        .unwrap()
        .ctl
        .config
        .arm
        .limits_rad[0];
    let (depth, speed) = cut_at("clay", 0.3, low, 4.0, None).unwrap();
    assert!(depth > 0.15, "cut only {depth} m deep");
    assert!(speed < 0.1, "still moving at {speed} m/s through a {depth} m cut in clay");
    // Level with the tracks' ground line the blade only skims.
    let (shallow_depth, shallow_speed) = cut_at("clay", 0.3, 0.02, 4.0, None).unwrap();
    assert!(
        shallow_depth < depth && shallow_speed > 0.8,
        "a {shallow_depth} m skim moves at {shallow_speed} m/s"
    );
}
