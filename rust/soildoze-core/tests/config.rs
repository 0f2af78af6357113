//! Hostile configuration values are refused at load, before anything is allocated, with
//! the key named: sizes past the state budget, unbounded tools, cliffs, non-finite starts,
//! oversized tables and files that are not small regular files.

use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::env::TaskBatch;
use soildoze_core::soil::SoilMaterial;
use soildoze_core::SimError;

fn refused(scene: &str, key: &str, value: OverrideValue) -> (String, String) {
    match Scene::load(scene, &[(key.to_string(), value.clone())]) {
        Err(SimError::Scene { field, message, .. }) => (field, message),
        other => panic!("{scene} {key} = {value:?}: expected a scene error, got {other:?}"),
    }
}

#[test]
fn sizes_past_the_state_budget_are_refused_with_an_estimate() {
    // 3.6e7 cells: under the old cell cap, 7.9 GB when it was accepted.
    let (field, message) = refused("soildoze_v0", "cell_size_m", OverrideValue::Float(0.0016));
    assert_eq!(field, "grid.cell_size_m");
    assert!(message.contains("GiB"), "{message}");
    let big = [
        ("grid.length_m".to_string(), OverrideValue::Float(2000.0)),
        ("grid.width_m".to_string(), OverrideValue::Float(200.0)),
    ];
    match Scene::load("soildoze_v0", &big) {
        Err(SimError::Scene { field, .. }) => assert_eq!(field, "grid.cell_size_m"),
        other => panic!("a 2000 x 200 m grid: expected a scene error, got {other:?}"),
    }
    // The task scenes themselves are far inside it.
    for name in Scene::names() {
        let s = Scene::load(name, &[]).unwrap();
        assert!(s.state_bytes_estimate() < 0.01 * soildoze_core::config::scene::STATE_BUDGET_BYTES, "{name}");
    }
}

#[test]
fn unbounded_tools_cliffs_and_non_finite_starts_are_refused() {
    let cases = [
        ("soildoze_blade_v0", "blade.width_m", OverrideValue::Float(1e12), "blade.width_m"),
        ("soildoze_v0", "fee.cutoff_distance_m", OverrideValue::Float(1e6), "fee.cutoff_distance_m"),
        ("soildoze_v0", "vehicle.start_x_m", OverrideValue::Float(f64::NAN), "vehicle.start_x_m"),
        ("soildoze_v0", "vehicle.yaw_deg", OverrideValue::Float(f64::INFINITY), "vehicle.yaw_deg"),
        ("soildoze_v0", "task.map_ahead", OverrideValue::Int(i64::MAX), "task.map_ahead"),
    ];
    for (scene, key, value, named) in cases {
        let (field, message) = refused(scene, key, value);
        assert_eq!(field, named, "{key}: {message}");
    }
    let (field, message) = refused("soildoze_blade_v0", "terrain.slope_y", OverrideValue::Float(9.2e18));
    assert_eq!(field, "terrain");
    assert!(message.contains("terrain.slope_y"), "{message}");
}

#[test]
fn materials_with_tables_too_long_or_values_out_of_physics_are_refused() {
    let sand = soildoze_core::assets::get("soils/sand.toml").unwrap();
    let rows: Vec<String> = (0..1000).map(|i| format!("[{}, 0.7]", 0.3 + i as f64 * 1e-4)).collect();
    let long = sand.replacen("friction_table = [", &format!("friction_table = [{}, ", rows.join(", ")), 1);
    let err = SoilMaterial::from_toml(&long, "long.toml").unwrap_err().to_string();
    assert!(err.contains("friction_table") && err.contains("at most"), "{err}");
    let flat = sand.replace("angle_of_repose_deg = ", "angle_of_repose_deg = 1e-10 # ");
    let err = SoilMaterial::from_toml(&flat, "flat.toml").unwrap_err().to_string();
    assert!(err.contains("angle_of_repose_deg"), "{err}");
}

#[test]
fn batches_past_their_limits_are_refused() {
    let scene = Scene::load("soildoze_blade_v0", &[]).unwrap();
    let err = TaskBatch::new(&scene, 2, 0, 100_000, None).unwrap_err().to_string();
    assert!(err.contains("num_threads"), "{err}");
    let err = TaskBatch::new(&scene, 0, 0, 1, None).unwrap_err().to_string();
    assert!(err.contains("num_envs"), "{err}");
}

#[test]
fn scene_files_must_be_small_regular_files() {
    match Scene::load("/dev/zero", &[]) {
        Err(SimError::Io { message, .. }) => assert!(message.contains("regular file"), "{message}"),
        other => panic!("expected an I/O error, got {other:?}"),
    }
}

#[test]
fn an_override_of_the_wrong_kind_names_its_key() {
    // -1 for a count: the type check fails after the overrides merge, and still names it.
    let ov = [
        ("task.speed_m_s".to_string(), OverrideValue::Float(0.5)),
        ("task.map_ahead".to_string(), OverrideValue::Int(-1)),
    ];
    match Scene::load("soildoze_v0", &ov) {
        Err(SimError::Scene { field, message, .. }) => {
            assert_eq!(field, "task.map_ahead", "{message}");
            assert!(message.contains("-1"), "{message}");
        }
        other => panic!("expected a scene error, got {other:?}"),
    }
}
