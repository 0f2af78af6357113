//! Drives the compact track loader and prints its state:
//! `cargo run --release -p soildoze-core --example drive [rest|lift|drive|slam] [dt]`.
use soildoze_core::scene::{OverrideValue, Scene};
use soildoze_core::vehicle::{CtlCommand, MachineWorld};

fn main() {
    let mode = std::env::args().nth(1).unwrap_or_else(|| "drive".into());
    let dt: f64 = std::env::args().nth(2).map_or(1.0 / 60.0, |s| 1.0 / s.parse::<f64>().expect("a step rate in Hz"));
    let scene = Scene::load("ctl_default", &[("dt_s".into(), OverrideValue::Float(dt))]).expect("the scene loads");
    let mut m = MachineWorld::new(&scene, 0, None).expect("the machine builds");
    let steps = (8.0 / scene.dt_s) as usize;
    for i in 0..steps {
        let t = i as f64 * scene.dt_s;
        let cmd = match mode.as_str() {
            "rest" => CtlCommand::default(),
            "lift" => CtlCommand { tracks: [0.0; 2], lift: if t < 2.0 { 1.0 } else { -1.0 }, pitch: 0.0 },
            "roll" => CtlCommand { tracks: [0.3, 0.3], lift: 0.0, pitch: 0.0 },
            "slam" => CtlCommand { tracks: [0.0; 2], lift: if t < 3.5 { 1.0 } else { -1.0 }, pitch: 0.0 },
            _ => CtlCommand { tracks: [0.3, 0.3], lift: if t < 1.0 { -1.0 } else { 0.0 }, pitch: 0.0 },
        };
        m.step(&cmd);
        if i % (0.25 / scene.dt_s) as usize == 0 || std::env::var("DBG_ALL").is_ok() {
            let s = &m.ctl.state;
            println!(
                "t {t:5.2} rates {:?} pitch {:.3} x {:6.3} z {:6.3} cp {:6.3} v {:5.2} lift {:6.3} slip {:5.2} sink {:6.3} edge_z {:6.3} fx {:7.0} fz {:7.0} trac {:7.0} load {:7.0} E {:9.0} drift {:.1e} builds {}",
                s.rates, s.pitch, s.position[0], s.position[2], s.chassis_pitch, s.speed, s.lift, s.slip[0], s.sinkage,
                s.blade_pose.edge[2], s.blade_force[0], s.blade_force[2], s.traction, s.track_load,
                m.ctl.energy(), 0.0, m.ctl.patch_builds()
            );
        }
    }
}
