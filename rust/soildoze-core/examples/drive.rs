//! Drives the compact track loader and prints its state: `cargo run --release --example drive [mode]`.
use soildoze_core::scene::Scene;
use soildoze_core::vehicle::{CtlCommand, MachineWorld};

fn main() {
    let mode = std::env::args().nth(1).unwrap_or_else(|| "drive".into());
    let ov: Vec<(String, soildoze_core::scene::OverrideValue)> = std::env::args().skip(2).map(|a| (a, soildoze_core::scene::OverrideValue::Bool(false))).collect();
    let scene = Scene::load("ctl_default", &ov).unwrap();
    let mut m = MachineWorld::new(&scene, 0, None).unwrap();
    let steps = (6.0 / scene.dt_s) as usize;
    for i in 0..steps {
        let t = i as f64 * scene.dt_s;
        let cmd = match mode.as_str() {
            "rest" => CtlCommand::default(),
            "lift" => CtlCommand { tracks: [0.0; 2], lift: if t < 2.0 { 1.0 } else { -1.0 }, pitch: 0.0 },
            _ => CtlCommand { tracks: [0.3, 0.3], lift: 0.0, pitch: 0.0 },
        };
        m.step(&cmd);
        if i % 15 == 0 || i < 30 {
            let s = &m.ctl.state;
            println!(
                "t {t:5.2} x {:6.3} z {:6.3} cp {:6.3} v {:5.2} lift {:6.3} pitch {:6.3} slip {:5.2} sink {:6.4} edge_z {:6.3} fx {:8.0} fz {:8.0} E {:10.0} drift {:.2e}",
                s.position[0], s.position[2], s.chassis_pitch, s.speed, s.lift, s.pitch, s.slip[0], s.sinkage, s.blade_pose.edge[2], s.blade_force[0], s.blade_force[2], m.ctl.energy(), m.ctl.joint_drift()
            );
        }
    }
}
