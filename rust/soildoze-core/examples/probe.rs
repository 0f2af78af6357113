use soildoze_core::scene::Scene;
use soildoze_core::vehicle::{CtlCommand, MachineWorld};
fn main() {
    let scene = Scene::load("ctl_default", &[]).unwrap();
    let mut m = MachineWorld::new(&scene, 0, None).unwrap();
    let prof = |m: &MachineWorld| (0..20).map(|i| format!("{:.3}", m.soil.grid.sample(1.5 + 0.1 * i as f64, 0.75))).collect::<Vec<_>>().join(" ");
    println!("t0   {}", prof(&m));
    for i in 0..40 {
        m.step(&CtlCommand { tracks: [0.3, 0.3], lift: 0.0, pitch: 0.0 });
        if i % 10 == 9 { println!("t{:.2} {}", (i + 1) as f64 / 60.0, prof(&m)); }
    }
}
