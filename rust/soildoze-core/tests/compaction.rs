//! Compaction under the blade does not depend on how the strata were declared: the same
//! clay, one 0.35 m stratum or seventeen 2 cm ones, ends at the same void ratio on the
//! floor of the same descending cut.

use soildoze_core::config::{LayerConfig, Scene, SoilConfig};
use soildoze_core::env::rig::{BladeRig, RigProfile};

/// blade_default's ground (no erosion, compaction on) with clay strata of `tops` m over
/// the rest of the column, all at the same relative density.
fn clay_scene(tops: &[f64]) -> Scene {
    let mut s = Scene::load("blade_default", &[]).unwrap();
    s.erosion = None;
    let layer =
        |t: Option<f64>| LayerConfig { material: "clay".into(), thickness_m: t, relative_density: Some(0.2) };
    let mut layers: Vec<LayerConfig> = tops.iter().map(|&t| layer(Some(t))).collect();
    layers.push(layer(None));
    s.soil = SoilConfig { layers };
    s.validate("test").unwrap();
    s
}

/// The mean void ratio of the top layer along the floor of a cut that descends to 0.12 m
/// over the first half metre and holds it, 2 m long, sampled in the trench's last metre.
fn floor_void_ratio(scene: &Scene) -> f64 {
    let mut rig = BladeRig::new(scene, 0, None).unwrap();
    let dt = scene.dt_s;
    let n = (4.0 / dt) as usize;
    let speed = 0.5;
    let depth: Vec<f64> = (0..n).map(|i| (0.12 * (i as f64 * dt * speed) / 0.5).min(0.12)).collect();
    let angle = scene.blade.angle_deg.to_radians();
    let profile = RigProfile { depth, speed: vec![speed; n], blade_angle: vec![angle; n] };
    let (series, _, _) = rig.run_profile(&profile).unwrap();
    let g = &rig.world.grid;
    let y = rig.start()[1];
    let x_end = *series.x.last().unwrap();
    let xs: Vec<f64> = (0..10).map(|k| x_end - 1.5 + 0.1 * k as f64).collect();
    let floor: Vec<f64> = xs
        .iter()
        .map(|&x| {
            let (ix, iy) = g.cell_at(x, y).unwrap();
            g.top(g.index(ix, iy)).unwrap().void_ratio
        })
        .collect();
    floor.iter().sum::<f64>() / floor.len() as f64
}

#[test]
fn the_floor_of_a_cut_compacts_alike_whatever_the_strata_split() {
    let thick = floor_void_ratio(&clay_scene(&[0.35]));
    let thin = floor_void_ratio(&clay_scene(&[[0.02; 17].as_slice(), &[0.01]].concat()));
    let untouched = clay_scene(&[0.35]);
    let loose = {
        let m = soildoze_core::soil::SoilMaterial::preset("clay").unwrap();
        m.void_ratio_at(untouched.soil.layers[0].relative_density.unwrap())
    };
    eprintln!("floor void ratio: 0.35 m strata {thick:.4}, 2 cm strata {thin:.4}, in situ {loose:.4}");
    // The cut compacts its floor measurably in both, and alike.
    assert!(thick < loose - 0.03 && thin < loose - 0.03, "{thick} {thin} vs {loose}");
    assert!((thick - thin).abs() < 0.03, "0.35 m strata {thick} vs 2 cm strata {thin}");
}
