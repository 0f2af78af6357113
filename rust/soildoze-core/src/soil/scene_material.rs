//! A scene's material: a soil material with the scene's FEE settings applied and the
//! constants a physics step needs, computed once.

use crate::config::Scene;
use crate::error::{SimError, SimResult};
use crate::soil::fee::FeeHeuristics;
use crate::soil::state::GRAVITY;
use crate::soil::SoilMaterial;

/// A scene's material with the scene's FEE settings applied and the constants the step
/// needs, computed once.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneMaterial {
    /// The material as loaded.
    pub material: SoilMaterial,
    /// Its FEE heuristics with the scene's overrides.
    pub heuristics: FeeHeuristics,
    /// Soil-tool friction angle, rad (the scene's override or the material's).
    pub tool_friction_angle: f64,
    /// tan(angle of repose).
    pub tan_repose: f64,
    /// Void ratio of loose (moved) soil: the material's loosest, `e_max`.
    pub loose_void_ratio: f64,
    /// tan(friction angle) of the loose soil (at `loose_void_ratio`): the sliding friction
    /// of a pushed pile on the ground (`tool::pile`).
    pub tan_loose_friction: f64,
    /// Weight per solid volume, water included: `rho_p (1 + w) g`, N/m^3.
    pub solid_unit_weight: f64,
}

impl SceneMaterial {
    /// `material` with `scene`'s FEE overrides.
    pub fn new(material: SoilMaterial, scene: &Scene) -> Self {
        let mut h = material.fee_heuristics();
        let f = &scene.fee;
        if let Some(v) = f.surcharge_factor {
            h.surcharge_factor = v;
        }
        if let Some(v) = f.move_down_pressure_pa {
            h.move_down_pressure = v;
        }
        if let Some(v) = f.move_up_pressure_pa {
            h.move_up_pressure = v;
        }
        if let Some(v) = f.force_filter {
            h.filter = v;
        }
        if let Some(v) = f.tangent_fade_s_per_m {
            h.tangent_fade = v;
        }
        let d = &material.density;
        Self {
            tool_friction_angle: f
                .tool_friction_angle_deg
                .unwrap_or(material.strength.tool_friction_angle_deg)
                .to_radians(),
            tan_repose: material.erosion.angle_of_repose_deg.to_radians().tan(),
            loose_void_ratio: d.void_ratio_max,
            tan_loose_friction: material.properties(d.void_ratio_max).friction_angle.tan(),
            solid_unit_weight: d.particle_density_kg_m3 * (1.0 + d.water_content) * GRAVITY,
            heuristics: h,
            material,
        }
    }
}

/// The soil materials of `scene`'s strata, in order, loaded from presets or files (a
/// relative path is taken from `base_dir`, the scene file's folder, when given).
pub fn strata_materials(scene: &Scene, base_dir: Option<&std::path::Path>) -> SimResult<Vec<SoilMaterial>> {
    scene
        .soil
        .layers
        .iter()
        .map(|l| {
            if SoilMaterial::preset_names().contains(&l.material.to_ascii_lowercase().as_str()) {
                SoilMaterial::preset(&l.material)
            } else {
                let path = material_path(&l.material, base_dir);
                if !path.exists() {
                    // Neither form matched: say what the two forms are.
                    return Err(SimError::Material {
                        source_name: l.material.clone(),
                        field: "material".into(),
                        message: neither_form(&path),
                    });
                }
                SoilMaterial::from_file(&path.to_string_lossy())
            }
        })
        .collect()
}

/// Where a material named by path is looked for: relative paths from `base_dir`.
fn material_path(name: &str, base_dir: Option<&std::path::Path>) -> std::path::PathBuf {
    match base_dir {
        Some(dir) if std::path::Path::new(name).is_relative() => dir.join(name),
        _ => std::path::PathBuf::from(name),
    }
}

fn neither_form(path: &std::path::Path) -> String {
    format!(
        "expected a soil preset ({}) or the path of a material TOML file (such as \
         envs/soils/sand.toml), got neither (no file at {})",
        SoilMaterial::preset_names().join(", "),
        path.display()
    )
}

/// Checks that `name` is a preset or an existing material file (without reading it), the
/// error naming `field`: for lists of soils drawn later, such as `task.random_soils`.
pub fn check_material_name(name: &str, base_dir: Option<&std::path::Path>, field: &str) -> SimResult<()> {
    if SoilMaterial::preset_names().contains(&name.to_ascii_lowercase().as_str()) {
        return Ok(());
    }
    let path = material_path(name, base_dir);
    if path.exists() {
        Ok(())
    } else {
        Err(SimError::Scene {
            source_name: name.to_owned(),
            field: field.to_owned(),
            message: neither_form(&path),
        })
    }
}
