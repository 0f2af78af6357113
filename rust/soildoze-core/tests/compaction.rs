//! Compaction against closed forms: a load-unload-reload cycle on one column follows the
//! virgin line, then `kappa` back, then `kappa` again up to the preconsolidation and the
//! virgin line beyond; the lines are read at the mean effective stress `(1 + 2 K0) / 3`
//! times the vertical; the result does not depend on how the strata were declared (one
//! column, and the floor of a blade's cut); a parked track loads its footprint with its
//! weight over length times width.

use soildoze_core::config::{LayerConfig, OverrideValue, Scene, SoilConfig};
use soildoze_core::env::rig::{BladeRig, RigProfile};
use soildoze_core::soil::state::moist_unit_weight;
use soildoze_core::soil::SoilMaterial;
use soildoze_core::terrain::compaction::{compact_cell, loaded_void_ratios, CompactionModel, Footprint};
use soildoze_core::terrain::{Grid, Layer};
use soildoze_core::vehicle::ctl::bekker_sinkage;
use soildoze_core::vehicle::{CtlCommand, MachineWorld};

/// The clay preset with its virgin line moved so that its loosest state lies on it at
/// its stress floor (`e_N = 1.20 + 0.16 ln 10`): normally consolidated loose clay, which
/// any load past the floor compacts. The preset's own loose clay (`e_N = 1.76`) is
/// preconsolidated to 68 kPa of mean stress and takes more than the blade or the tracks
/// give. Returns the file's path. Written once per process: the tests run in parallel
/// threads, and one rewriting the file while another read it gave a truncated file.
fn loose_clay_file() -> String {
    static PATH: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    PATH.get_or_init(|| {
        let text = soildoze_core::assets::get("soils/clay.toml").unwrap();
        let e_n = 1.20 + 0.16 * 10f64.ln();
        let text = text
            .replace("virgin_compression_intercept = 1.76", &format!("virgin_compression_intercept = {e_n}"));
        let path = std::env::temp_dir().join(format!("soildoze_loose_clay_{}.toml", std::process::id()));
        std::fs::write(&path, text).unwrap();
        path.to_string_lossy().into_owned()
    })
    .clone()
}

fn clay() -> (Vec<SoilMaterial>, Vec<CompactionModel>) {
    let m = vec![SoilMaterial::preset("clay").unwrap()];
    let c = m.iter().map(CompactionModel::from_material).collect();
    (m, c)
}

/// One cell with layers of clay given top first as (thickness, void ratio).
fn column(top_first: &[(f64, f64)]) -> Grid {
    let mut g = Grid::new(1, 1, 0.1, [0.0, 0.0], vec![-3.0]);
    for (k, &(thickness, void_ratio)) in top_first.iter().rev().enumerate() {
        g.push_layer(0, Layer { thickness, void_ratio, material: 0, disturbed: k % 2 == 1 });
    }
    g
}

#[test]
fn a_load_unload_reload_cycle_follows_lambda_then_kappa_then_the_virgin_line() {
    let (mats, models) = clay();
    let m = &models[0];
    let (e_n, lambda, kappa) = (1.76, 0.16, 0.06);
    // 0.1 m of loose clay (e_max = 1.2) under uniform loads: no spread, so the closed form
    // needs no depth. Half its weight bears on its middle (kept through compaction).
    let (t0, e0) = (0.1, 1.2);
    let solid = t0 / (1.0 + e0);
    let half = moist_unit_weight(2720.0, 0.25, e0) * t0 / 2.0;
    let f = m.mean_stress_factor;
    let p = |sigma: f64| (f * (sigma + half)).max(10e3);
    let p0 = p(0.0);
    let vcl = |p: f64| e_n - lambda * (p / 1000.0).ln();
    let mut g = column(&[(t0, e0)]);
    let loaded =
        |g: &Grid, sigma: f64| loaded_void_ratios(g, 0, sigma, Footprint::UNIFORM, &models, &mats)[0];
    let close = |a: f64, b: f64, what: &str| assert!((a - b).abs() < 1e-9, "{what}: {a} vs {b}");

    // Before any load: its reloading line from (10 kPa, 1.2) meets the VCL at 67.9 kPa.
    let pc0 = m.preconsolidation(e0, p0);
    close(pc0, 1000.0 * ((e_n - e0 - kappa * (p0 / 1000.0).ln()) / (lambda - kappa)).exp(), "p_c");
    assert!((pc0 - 67.9e3).abs() < 0.1e3, "{pc0}");
    // Up to it, kappa: 60 kPa of sigma_v is 47.7 kPa of p'.
    close(loaded(&g, 60e3), e0 - kappa * (p(60e3) / p0).ln(), "kappa below p_c");

    // Load 1: 200 kPa, past p_c: on the VCL under it; at rest, kappa back up to p0.
    let p1 = p(200e3);
    compact_cell(&mut g, 0, 200e3, Footprint::UNIFORM, &models, &mats);
    close(loaded(&g, 200e3), vcl(p1), "on the VCL under load 1");
    let e1 = vcl(p1) + kappa * (p1 / p0).ln();
    close(g.column(0)[0].void_ratio, e1, "rebound at rest");
    close(g.column(0)[0].thickness, solid * (1.0 + e1), "thickness at rest");
    close(m.preconsolidation(e1, p0) / p1, 1.0, "the load is the new p_c");
    // The permanent change is (lambda - kappa) ln(p1 / p_c0).
    close(e0 - e1, (lambda - kappa) * (p1 / pc0).ln(), "permanent change");

    // Unload to 50 kPa: kappa, the grid unchanged.
    let p2 = p(50e3);
    let rest = g.clone();
    assert_eq!(compact_cell(&mut g, 0, 50e3, Footprint::UNIFORM, &models, &mats), 0.0);
    assert_eq!(g, rest);
    close(loaded(&g, 50e3), vcl(p1) + kappa * (p1 / p2).ln(), "kappa on unloading");
    // Reload to 200 kPa: back along kappa to the VCL, the grid still unchanged.
    assert_eq!(compact_cell(&mut g, 0, 200e3, Footprint::UNIFORM, &models, &mats), 0.0);
    close(loaded(&g, 200e3), vcl(p1), "kappa back to the VCL");
    // Beyond: the virgin line again.
    for sigma in [300e3, 500e3] {
        close(loaded(&g, sigma), vcl(p(sigma)), "the VCL past p_c");
    }
    let p3 = p(500e3);
    compact_cell(&mut g, 0, 500e3, Footprint::UNIFORM, &models, &mats);
    close(g.column(0)[0].void_ratio, vcl(p3) + kappa * (p3 / p0).ln(), "rest after load 2");
    close(loaded(&g, 200e3), vcl(p3) + kappa * (p3 / p(200e3)).ln(), "kappa after load 2");
}

#[test]
fn the_lines_are_read_at_the_mean_effective_stress() {
    for name in SoilMaterial::preset_names() {
        let mat = SoilMaterial::preset(name).unwrap();
        let m = CompactionModel::from_material(&mat);
        // Jaky's K0 from the friction angle at e_max, p' = (1 + 2 K0) sigma_v / 3.
        let phi = mat.properties(mat.density.void_ratio_max).friction_angle;
        let k0 = 1.0 - phi.sin();
        assert!((m.mean_stress_factor - (1.0 + 2.0 * k0) / 3.0).abs() < 1e-15, "{name}");
        assert!(
            m.mean_stress_factor > 0.6 && m.mean_stress_factor < 0.85,
            "{name}: {}",
            m.mean_stress_factor
        );
        assert_eq!(m.floored(300e3), m.mean_stress_factor * 300e3, "{name}");
    }
    // Clay: phi(e_max) = atan 0.3249 = 18.0 deg, K0 = 0.691, p' / sigma_v = 0.794. Loaded
    // onto the VCL, it ends lambda ln(1 / 0.794) = 0.037 looser than on sigma_v.
    let (mats, models) = clay();
    let m = &models[0];
    assert!((m.mean_stress_factor - 0.7940).abs() < 1e-4);
    let g = column(&[(0.1, 1.2)]);
    let half = moist_unit_weight(2720.0, 0.25, 1.2) * 0.05;
    let e = loaded_void_ratios(&g, 0, 300e3, Footprint::UNIFORM, &models, &mats)[0];
    let on_sigma_v = m.virgin_void_ratio(300e3 + half);
    assert!((e - m.virgin_void_ratio(m.mean_stress_factor * (300e3 + half))).abs() < 1e-12);
    assert!((e - on_sigma_v - 0.16 * (1.0 / m.mean_stress_factor).ln()).abs() < 1e-12);
}

#[test]
fn a_column_compacts_alike_whatever_its_strata_split() {
    let (mats, models) = clay();
    // A blade's wedge-sized footprint, 0.15 m by 2 m, at 250 kPa on loose clay: one 0.35 m
    // stratum, or seventeen 2 cm ones and 1 cm.
    let fp = Footprint::rectangle(0.15, 2.0);
    let thick_then_rest = [(0.35, 1.2), (1.0, 1.2)];
    let mut thin_then_rest = vec![(0.02, 1.2); 17];
    thin_then_rest.extend([(0.01, 1.2), (1.0, 1.2)]);
    let mut a = column(&thick_then_rest);
    let mut b = column(&thin_then_rest);
    let da = compact_cell(&mut a, 0, 250e3, fp, &models, &mats);
    let db = compact_cell(&mut b, 0, 250e3, fp, &models, &mats);
    let (ta, tb) = (a.column(0).last().unwrap().void_ratio, b.column(0).last().unwrap().void_ratio);
    eprintln!("settlement {da:.5} / {db:.5} m, top void ratio {ta:.4} / {tb:.4}");
    assert!(da < -1e-3, "it compacts: {da}");
    assert!((da - db).abs() < 0.03 * da.abs(), "settlement {da} vs {db}");
    assert!((ta - tb).abs() < 0.005, "top void ratio {ta} vs {tb}");
}

/// blade_default's ground (no erosion, compaction on) with strata of `tops` m of
/// `material` over the rest of the column, all at relative density `rd`.
fn clay_scene(material: &str, tops: &[f64], rd: f64) -> Scene {
    let mut s = Scene::load("blade_default", &[]).unwrap();
    s.erosion = None;
    let layer = |t: Option<f64>| LayerConfig {
        material: material.into(),
        thickness_m: t,
        relative_density: Some(rd),
    };
    let mut layers: Vec<LayerConfig> = tops.iter().map(|&t| layer(Some(t))).collect();
    layers.push(layer(None));
    s.soil = SoilConfig { layers };
    s.validate("test").unwrap();
    s
}

/// The mean void ratio of the top layer along the floor of a cut that descends to 0.12 m
/// over its 2 m (the blade pressing down all the way), sampled over its last metre.
fn floor_void_ratio(scene: &Scene) -> f64 {
    let mut rig = BladeRig::new(scene, 0, None).unwrap();
    let dt = scene.dt_s;
    let n = (4.0 / dt) as usize;
    let speed = 0.5;
    let depth: Vec<f64> = (0..n).map(|i| 0.12 * (i as f64 * dt * speed) / 2.0).collect();
    let angle = scene.blade.angle_deg.to_radians();
    let profile = RigProfile { depth, speed: vec![speed; n], blade_angle: vec![angle; n] };
    let (series, _, _) = rig.run_profile(&profile).unwrap();
    let g = &rig.world.grid;
    let y = rig.start()[1];
    let x_end = *series.x.last().unwrap();
    let xs: Vec<f64> = (0..10).map(|k| x_end - 1.1 + 0.1 * k as f64).collect();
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
    // The preset clay is preconsolidated past the blade's wedge pressure: its floor stays
    // as it was. Normally consolidated loose clay compacts under it.
    let loose = loose_clay_file();
    let preset = floor_void_ratio(&clay_scene("clay", &[0.35], 0.0));
    let thick = floor_void_ratio(&clay_scene(&loose, &[0.35], 0.0));
    let thin = floor_void_ratio(&clay_scene(&loose, &[[0.02; 17].as_slice(), &[0.01]].concat(), 0.0));
    eprintln!("floor void ratio: preset clay {preset:.4}; loose clay 0.35 m strata {thick:.4}, 2 cm strata {thin:.4}, in situ 1.2");
    assert!((preset - 1.2).abs() < 1e-12, "{preset}");
    assert!(thick < 1.2 - 0.01 && thin < 1.2 - 0.01, "{thick} {thin}");
    assert!((thick - thin).abs() < 0.03, "0.35 m strata {thick} vs 2 cm strata {thin}");
}

#[test]
fn a_parked_track_loads_its_footprint_with_its_share_of_the_weight() {
    let loose = loose_clay_file();
    let mut scene =
        Scene::load("ctl_default", &[("erosion".to_owned(), OverrideValue::Bool(false))]).unwrap();
    scene.terrain.noise = None;
    scene.terrain.mounds = None;
    scene.terrain.slope_x = 0.0;
    scene.terrain.slope_y = 0.0;
    for l in &mut scene.soil.layers {
        l.material = loose.clone();
        l.relative_density = Some(0.0);
    }
    scene.validate("test").unwrap();
    let mut m = MachineWorld::new(&scene, 0, None).unwrap();
    let parked = CtlCommand { tracks: [0.0; 2], lift: 0.0, pitch: 0.0 };
    // The soil keeps the most it was loaded with: the first step's, while the chassis
    // settles onto its tracks, is 1.3 % above the static load.
    let mut peak: f64 = 0.0;
    for _ in 0..120 {
        m.step(&parked);
        peak = peak.max(m.ctl.state.track_load[0]).max(m.ctl.state.track_load[1]);
    }
    let cfg = &m.ctl.config;
    let (b, l) = (cfg.tracks.width_m, cfg.tracks.contact_length_m);
    let weight = m.ctl.mass() * 9.81;
    let s = m.ctl.state;
    // The blade rests clear of the ground: each track carries half the weight.
    for k in 0..2 {
        assert!((s.track_load[k] / (0.5 * weight) - 1.0).abs() < 1e-6, "track {k}: {} N", s.track_load[k]);
    }
    let q = 0.5 * weight / (b * l);
    assert!((q - 41.9e3).abs() < 0.1e3, "{q}");
    // The static sinkage: Bekker's at that pressure.
    let mat = SoilMaterial::from_file(&loose).unwrap();
    let z = bekker_sinkage(q, b, &mat.terramechanics);
    assert!((s.sinkage[0] - z).abs() < 1e-6 * z, "{} vs {z}", s.sinkage[0]);
    // The soil under the footprint: its top 2 cm piece on the VCL at the footprint's
    // stress at its middle, rebounded to its rest stress.
    let model = CompactionModel::from_material(&mat);
    // The tracks' cells: within 1 m of the machine's centre along x (the blade's wedge,
    // resting on the ground 2 m ahead, compacts its own strip).
    let g = &m.soil.grid;
    let x0 = s.position[0];
    let under: Vec<usize> = (0..g.nx() * g.ny())
        .filter(|&i| {
            let [x, _] = g.cell_center(i % g.nx(), i / g.nx());
            (x - x0).abs() < 1.0 && g.top(i).unwrap().void_ratio < 1.2 - 1e-9
        })
        .collect();
    let cell = g.cell_size();
    let expected_cells = 2.0 * (b / cell).round() * (l / cell).round();
    assert!((under.len() as f64 - expected_cells).abs() <= 0.1 * expected_cells, "{} cells", under.len());
    let densest = g.top(under[0]).unwrap().void_ratio;
    for &i in &under {
        assert_eq!(g.top(i).unwrap().void_ratio, densest, "cell {i}");
    }
    let fp = Footprint::rectangle(b, l);
    let top = *g.top(under[0]).unwrap();
    let solid = top.solid_thickness();
    let half = moist_unit_weight(2720.0, 0.25, top.void_ratio) * top.thickness / 2.0;
    let q_peak = peak / (b * l);
    assert!(q_peak > q && q_peak < 1.02 * q, "{q_peak} vs {q}");
    let mut e = densest;
    for _ in 0..50 {
        let p = model.floored(half + fp.stress(q_peak, 0.5 * solid * (1.0 + e)));
        e = model.virgin_void_ratio(p) + model.recompression_slope * (p / model.floored(half)).ln();
    }
    assert!((densest - e).abs() < 1e-9, "top {densest} vs closed form {e}");
    assert!(densest < 1.2 - 0.01, "measurable: {densest}");
}
