//! Drives the compact track loader of `envs/ctl_default.toml` and prints its state every
//! quarter second: `cargo run --release -p soildoze-core --example drive [MODE] [RATE_HZ]`,
//! MODE one of rest, lift, slam, roll, drive (blade down at 1 m/s), turn.
use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::vehicle::{CtlCommand, MachineWorld};

fn main() {
    let mode = std::env::args().nth(1).unwrap_or_else(|| "drive".into());
    let dt: f64 =
        std::env::args().nth(2).map_or(1.0 / 60.0, |s| 1.0 / s.parse::<f64>().expect("a step rate in Hz"));
    let scene =
        Scene::load("ctl_default", &[("dt_s".into(), OverrideValue::Float(dt))]).expect("the scene loads");
    let mut m = MachineWorld::new(&scene, 0, None).expect("the machine builds");
    let steps = (8.0 / scene.dt_s) as usize;
    let every = ((0.25 / scene.dt_s) as usize).max(1);
    for i in 0..steps {
        let t = i as f64 * scene.dt_s;
        let cmd = match mode.as_str() {
            "rest" => CtlCommand::default(),
            "lift" => CtlCommand { tracks: [0.0; 2], lift: if t < 2.0 { 1.0 } else { -1.0 }, pitch: 0.0 },
            "roll" => CtlCommand { tracks: [0.3, 0.3], lift: 0.5, pitch: 0.0 },
            "slam" => CtlCommand { tracks: [0.0; 2], lift: if t < 3.5 { 1.0 } else { -1.0 }, pitch: 0.0 },
            "turn" => CtlCommand { tracks: [0.3, -0.3], lift: 0.5, pitch: 0.0 },
            _ => CtlCommand { tracks: [0.3, 0.3], lift: if t < 1.0 { -1.0 } else { 0.0 }, pitch: 0.0 },
        };
        m.step(&cmd);
        if i % every == 0 {
            let s = &m.ctl.state;
            println!(
                "t {t:5.2} x {:6.3} z {:6.3} yaw {:6.3} pitch {:6.3} v {:5.2} lift {:6.3} slip {:5.2} sink {:.4} edge_z {:6.3} fx {:7.0} fz {:7.0} trac {:7.0} lim {:7.0} load {:7.0} E {:9.0}",
                s.position[0], s.position[2], s.yaw, s.chassis_pitch, s.speed, s.lift, s.slip[0], s.sinkage[0],
                s.blade_pose.edge[2], s.blade_force[0], s.blade_force[2], s.traction[0] + s.traction[1],
                s.traction_limit, s.track_load[0] + s.track_load[1], m.ctl.energy()
            );
        }
    }
}
