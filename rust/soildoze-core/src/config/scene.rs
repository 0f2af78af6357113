//! Scenes: declarative TOML (`envs/*.toml`) naming the grid, the terrain, the soil strata,
//! the blade and the subsystems in use. A subsystem is on when its table is present
//! (`[erosion]`, `[compaction]`) and costs nothing when absent.
//!
//! Any value can be overridden by its key (`cell_size_m = 0.1`) or dotted path
//! (`blade.slices = 4`); a table key takes a bool to switch a subsystem on (with its
//! defaults) or off (`erosion = false`; `vehicle = false` carries a task's blade on the
//! point-mass machine instead of the scene's vehicle).

use serde::{Deserialize, Serialize};

use crate::assets;
use std::ops::Bound;

use crate::config::{ensure, FieldError, Validate};
use crate::error::{SimError, SimResult};

/// The grid: extent, resolution and bedrock.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    /// Extent along x (forward), m.
    pub length_m: f64,
    /// Extent along y (left), m.
    pub width_m: f64,
    /// Cell size, m.
    pub cell_size_m: f64,
    /// World (x, y) of the grid's corner, m.
    pub origin_m: [f64; 2],
    /// Bedrock lies this far below the lowest point of the generated surface, m.
    pub bedrock_depth_m: f64,
}

/// One stratum of the soil, from the top down.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerConfig {
    /// A preset name (`sand`) or a path to a soil TOML file.
    pub material: String,
    /// Thickness, m; omitted on the last stratum, which reaches bedrock.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness_m: Option<f64>,
    /// Relative density in [0, 1]; omitted: the material's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative_density: Option<f64>,
}

/// The soil: strata from the top down.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoilConfig {
    /// Strata, top first; at least one.
    pub layers: Vec<LayerConfig>,
}

/// The flat blade.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BladeConfig {
    /// Width across travel, m.
    pub width_m: f64,
    /// Face length from the cutting edge to the top, m.
    pub height_m: f64,
    /// Plate thickness at the cutting edge, m.
    pub thickness_m: f64,
    /// Face angle from the horizontal, degrees, leaning back (90 is vertical; the seed's
    /// D_FEE blade is 10 deg from vertical, 80).
    pub angle_deg: f64,
    /// Slices across the width, each with its own profile and FEE.
    pub slices: usize,
    /// Where the blade rig starts: x of the cutting edge, m.
    pub start_x_m: f64,
}

/// How the FEE geometry is sampled and the FEE heuristics that a scene may set over the
/// material's (seed, "FEE Geometric Parameters" and "FEE Hyperparameters").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeeConfig {
    /// `d_cutoff`: the profile reaches this far ahead of the edge, m.
    pub cutoff_distance_m: f64,
    /// `lambda`: profile weights `exp(-lambda s)`, 1/m; 0 weighs every point alike.
    pub weight_lambda: f64,
    /// Spacing of profile samples, m; 0 means the cell size.
    #[serde(default)]
    pub sample_spacing_m: f64,
    /// The first profile sample lies this far ahead of the edge, m; 0 means 1.5 cells,
    /// far enough that bilinear sampling never reads the cells the blade has carved.
    #[serde(default)]
    pub profile_start_m: f64,
    /// Vortex "FEE Sampling Resolution": the FEE is recomputed every this many steps.
    #[serde(default = "one")]
    pub sampling_steps: usize,
    /// Vortex "FEE Min Sampling Distance": recomputed only after the blade moved this
    /// far, m (0: every time).
    #[serde(default)]
    pub min_sampling_distance_m: f64,
    /// Vortex "FEE Enable Force Keep Alive": keep the last force while the edge is within
    /// `keep_alive_separation_m` above the surface.
    #[serde(default)]
    pub keep_alive: bool,
    /// Vortex "FEE Maximum Deformer Soil Separation for Force Keep Alive", m.
    #[serde(default)]
    pub keep_alive_separation_m: f64,
    /// Overrides the material's soil-tool friction angle, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_friction_angle_deg: Option<f64>,
    /// Overrides the material's surcharge factor `s_Q`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surcharge_factor: Option<f64>,
    /// Overrides the material's move-down reaction `C4`, Pa.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub move_down_pressure_pa: Option<f64>,
    /// Overrides the material's move-up reaction `C5`, Pa.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub move_up_pressure_pa: Option<f64>,
    /// Overrides the material's force filter factor `a`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_filter: Option<f64>,
    /// Overrides the material's tangent fade `C1`, s/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangent_fade_s_per_m: Option<f64>,
}

fn one() -> usize {
    1
}

/// The surcharge pile that carved soil joins when the scene has no particles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PileConfig {
    /// Fraction of the difference in pile section between neighbouring slices that
    /// evens out per step, in [0, 0.5].
    #[serde(default = "lateral_default")]
    pub lateral_exchange: f64,
    /// Spreading: a blade advancing with its edge above the ground strikes off the load
    /// it carries at the edge's height, the pile filling the strip it passed up to the
    /// edge (as long as the pile lasts). Off, the pile rides over such ground until the
    /// gap passes its height and is then left as a windrow. On in `SoilDozeLevel-v0`,
    /// whose task is spreading; off in the lane scenes, whose trained figures are of it.
    #[serde(default)]
    pub spread_under_edge: bool,
}

fn lateral_default() -> f64 {
    0.25
}

impl Default for PileConfig {
    fn default() -> Self {
        Self { lateral_exchange: lateral_default(), spread_under_edge: false }
    }
}

/// Erosion (`terrain/erosion.rs`): loose soil steeper than its repose and undisturbed
/// faces past their cohesive limit relax.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErosionConfig {
    /// Rounds over the work list of cells to settle, per step at most (what is left waits
    /// for the next step).
    #[serde(default = "erosion_iterations")]
    pub max_iterations: usize,
    /// A visit moves `2 rate` of what would bring a cell and its neighbours to their limit,
    /// in (0, 0.5].
    #[serde(default = "erosion_rate")]
    pub rate: f64,
}

fn erosion_iterations() -> usize {
    4
}

fn erosion_rate() -> f64 {
    0.25
}

impl Default for ErosionConfig {
    fn default() -> Self {
        Self { max_iterations: erosion_iterations(), rate: erosion_rate() }
    }
}

/// The machine that carries the blade (`[vehicle]`); without it the blade is kinematic
/// (the blade rig).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSceneConfig {
    /// An embedded vehicle (`ctl`, from `envs/vehicles/`) or a path to a vehicle file.
    pub model: String,
    /// Start: chassis centre x, m.
    pub start_x_m: f64,
    /// Start: chassis centre y, m.
    pub start_y_m: f64,
    /// Start: heading, degrees from +x.
    #[serde(default)]
    pub yaw_deg: f64,
    /// The machine's dynamics (`dynamics = "quasi_static"`, the default, or `"rigid"`).
    #[serde(default, skip_serializing_if = "VehicleDynamics::is_quasi_static")]
    pub dynamics: VehicleDynamics,
}

/// How the compact track loader moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", try_from = "String")]
pub enum VehicleDynamics {
    /// Heave, pitch and roll posed on the ground under the tracks; travel and turning
    /// solved implicitly (`vehicle::Ctl`). Cannot tip over.
    #[default]
    QuasiStatic,
    /// A rapier3d rigid body with all six degrees of freedom
    /// (`vehicle::RigidCtl`): it side-slips and tips over.
    Rigid,
}

impl TryFrom<String> for VehicleDynamics {
    type Error = String;

    fn try_from(v: String) -> Result<Self, String> {
        match v.as_str() {
            "quasi_static" => Ok(Self::QuasiStatic),
            "rigid" => Ok(Self::Rigid),
            _ => Err(format!("vehicle.dynamics: expected \"quasi_static\" or \"rigid\", got {v:?}")),
        }
    }
}

impl VehicleDynamics {
    /// The default (kept out of a serialised scene, so existing scenes' bytes stay).
    pub fn is_quasi_static(&self) -> bool {
        *self == VehicleDynamics::QuasiStatic
    }
}

/// Compaction under the blade's vertical load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CompactionConfig {}

/// A scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The scene's name.
    pub name: String,
    /// What the scene is for.
    #[serde(default)]
    pub description: String,
    /// Physics time step, s.
    pub dt_s: f64,
    /// Grid extent and resolution.
    pub grid: GridConfig,
    /// Procedural terrain of the surface.
    pub terrain: crate::config::TerrainSpec,
    /// Soil strata.
    pub soil: SoilConfig,
    /// The blade.
    pub blade: BladeConfig,
    /// FEE sampling and heuristics.
    pub fee: FeeConfig,
    /// The surcharge pile (used when there are no particles).
    #[serde(default)]
    pub pile: PileConfig,
    /// Erosion, on when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub erosion: Option<ErosionConfig>,
    /// Compaction, on when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compaction: Option<CompactionConfig>,
    /// Soil particles, on when present: carved soil becomes particles instead of the pile.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particles: Option<crate::config::ParticlesConfig>,
    /// The machine, when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<VehicleSceneConfig>,
    /// The grading task (`SoilDoze-v0`), when the scene is one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<crate::config::TaskConfig>,
}

/// The most state one episode may hold, bytes (2 GiB): far above any task scene (the
/// 23 x 4 m lane at 0.1 m holds about 1 MB), low enough that a wrong cell size is refused
/// before it allocates. A reset rebuilds the episode in place (`GradingTask::reset`,
/// `SoilWorld::rebuild`): the old world's subsystems are freed and its grid's storage
/// reused before the new terrain is laid, so an env's peak is one state plus the new
/// terrain's heights (8 bytes a cell), not two states.
pub const STATE_BUDGET_BYTES: f64 = 2.0 * GIB;
const GIB: f64 = 1024.0 * 1024.0 * 1024.0;
/// Bytes per cell besides its layers: bedrock, surface and solids (f64 each), the column's
/// vector, the allocator's share.
const BYTES_PER_CELL: f64 = 64.0;
/// Bytes per layer of a column.
const BYTES_PER_LAYER: f64 = 32.0;
/// Bytes per particle: positions, velocities, previous positions, material, solids, ages,
/// hash entries.
const BYTES_PER_PARTICLE: f64 = 160.0;
/// Largest blade dimension and FEE profile reach, m.
const MAX_TOOL_M: f64 = 20.0;

/// An override's value, as Python or a command line gives it.
#[derive(Clone, Debug, PartialEq)]
pub enum OverrideValue {
    /// A number.
    Float(f64),
    /// An integer.
    Int(i64),
    /// A switch.
    Bool(bool),
    /// A string.
    Str(String),
}

impl OverrideValue {
    fn to_toml(&self) -> toml::Value {
        match self {
            OverrideValue::Float(v) => toml::Value::Float(*v),
            OverrideValue::Int(v) => toml::Value::Integer(*v),
            OverrideValue::Bool(v) => toml::Value::Boolean(*v),
            OverrideValue::Str(v) => toml::Value::String(v.clone()),
        }
    }
}

impl Scene {
    /// Loads a scene by name (an embedded `envs/<name>.toml`) or by path, applies
    /// `overrides` and validates it.
    pub fn load(name_or_path: &str, overrides: &[(String, OverrideValue)]) -> SimResult<Self> {
        let (text, source) = Self::read(name_or_path)?;
        Self::from_toml(&text, &source, overrides)
    }

    fn read(name_or_path: &str) -> SimResult<(String, String)> {
        if let Some(text) = assets::get(&format!("{name_or_path}.toml")) {
            return Ok((text.to_owned(), format!("envs/{name_or_path}.toml")));
        }
        let looks_like_path = name_or_path.ends_with(".toml") || name_or_path.contains('/');
        if looks_like_path {
            let text = assets::read_file(name_or_path)?;
            return Ok((text, name_or_path.to_owned()));
        }
        Err(SimError::NotFound {
            kind: "scene".into(),
            name: name_or_path.to_owned(),
            available: Self::names().join(", ") + " (or a path to a .toml file)",
        })
    }

    /// The names of the embedded scenes.
    pub fn names() -> Vec<&'static str> {
        assets::names_in("").into_iter().collect()
    }

    /// Parses, overrides and validates a scene from TOML text; `source` names it in errors.
    pub fn from_toml(text: &str, source: &str, overrides: &[(String, OverrideValue)]) -> SimResult<Self> {
        let scene_err = |field: String, message: String| SimError::Scene {
            source_name: source.to_owned(),
            field,
            message,
        };
        let located =
            |e: toml::de::Error| scene_err(crate::error::toml_location(text, &e), e.message().to_owned());
        let raw: toml::Table = toml::from_str(text).map_err(located)?;
        let parsed: Scene = if raw.contains_key("extends") {
            let merged = resolve_extends(raw, source, 0)?;
            merged
                .try_into()
                .map_err(|e: toml::de::Error| scene_err("extends".into(), e.message().to_owned()))?
        } else {
            toml::from_str(text).map_err(located)?
        };
        if overrides.is_empty() {
            parsed.validate(source)?;
            return Ok(parsed);
        }
        // Round-trip through a table holding every key with its default, so an override
        // can name a key the file leaves out.
        let base = toml::Table::try_from(&parsed).map_err(|e| scene_err("scene".into(), e.to_string()))?;
        let mut table = base.clone();
        for (key, value) in overrides {
            apply_override(&mut table, key, value).map_err(|m| scene_err(key.clone(), m))?;
        }
        let scene: Scene = table.try_into().map_err(|e: toml::de::Error| {
            // Name the override that does not fit its key (`-1` for a count): the first
            // that fails alone over the scene.
            let culprit = overrides.iter().find(|(key, value)| {
                let mut one = base.clone();
                apply_override(&mut one, key, value).is_ok() && one.try_into::<Scene>().is_err()
            });
            let field = culprit.map_or_else(|| "overrides".to_owned(), |(k, _)| k.clone());
            let got = culprit.map_or_else(String::new, |(_, v)| format!(" (got {})", v.to_toml()));
            scene_err(field, format!("{}{got}", e.message()))
        })?;
        scene.validate(source)?;
        Ok(scene)
    }

    /// Checks every value against its range.
    pub fn validate(&self, source: &str) -> SimResult<()> {
        let err = |field: &str, message: String| SimError::Scene {
            source_name: source.to_owned(),
            field: field.to_owned(),
            message,
        };
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(err(field, format!("expected a finite value > 0, got {v}")))
            }
        };
        let nonneg = |field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(err(field, format!("expected a finite value >= 0, got {v}")))
            }
        };
        if !(self.dt_s > 0.0 && self.dt_s <= 0.1) {
            return Err(err("dt_s", format!("expected a time step in (0, 0.1] s, got {}", self.dt_s)));
        }
        let g = &self.grid;
        positive("grid.cell_size_m", g.cell_size_m)?;
        positive("grid.length_m", g.length_m)?;
        positive("grid.width_m", g.width_m)?;
        positive("grid.bedrock_depth_m", g.bedrock_depth_m)?;
        // Within 1,000 km of the world's origin: f64 cell centres stay exact to a micrometre.
        if !(g.origin_m[0].abs() <= 1e6 && g.origin_m[1].abs() <= 1e6) {
            return Err(err(
                "grid.origin_m",
                format!("expected coordinates within 1e6 m, got {:?}", g.origin_m),
            ));
        }
        let cells = (g.length_m / g.cell_size_m).round() * (g.width_m / g.cell_size_m).round();
        if !(4.0..=4.0e7).contains(&cells) {
            return Err(err(
                "grid.cell_size_m",
                format!(
                    "expected between 2x2 and 4e7 cells, got {cells} ({} m cells over {} x {} m)",
                    g.cell_size_m, g.length_m, g.width_m
                ),
            ));
        }
        let estimate = self.state_bytes_estimate();
        if estimate > STATE_BUDGET_BYTES {
            return Err(err(
                "grid.cell_size_m",
                format!(
                    "expected a scene whose state fits in {:.0} GiB, got an estimated {:.1} GiB ({cells} cells of {} strata{})",
                    STATE_BUDGET_BYTES / GIB,
                    estimate / GIB,
                    self.soil.layers.len(),
                    if self.particles.is_some() { ", with particles" } else { "" }
                ),
            ));
        }
        self.terrain.validate().map_err(|m| err("terrain", m))?;
        if self.soil.layers.is_empty() {
            return Err(err("soil.layers", "expected at least one stratum, got none".into()));
        }
        for (k, l) in self.soil.layers.iter().enumerate() {
            let last = k + 1 == self.soil.layers.len();
            match (l.thickness_m, last) {
                (Some(t), _) => positive(&format!("soil.layers[{k}].thickness_m"), t)?,
                (None, false) => {
                    return Err(err(
                        &format!("soil.layers[{k}].thickness_m"),
                        "expected a thickness on every stratum but the last".into(),
                    ))
                }
                (None, true) => {}
            }
            if let Some(rd) = l.relative_density {
                if !(0.0..=1.0).contains(&rd) {
                    return Err(err(
                        &format!("soil.layers[{k}].relative_density"),
                        format!("expected a fraction in [0, 1], got {rd}"),
                    ));
                }
            }
        }
        let b = &self.blade;
        // Far beyond any earthmoving blade, low enough that a typo cannot ask for a blade
        // wider than any grid's run time allows.
        let within =
            |field: &str, v: f64, hi: f64| ensure(field, v, (Bound::Excluded(0.0), Bound::Included(hi)));
        let bound = |r: Result<(), FieldError>| r.map_err(|e| err(&e.field, e.message));
        bound(within("blade.width_m", b.width_m, MAX_TOOL_M))?;
        bound(within("blade.height_m", b.height_m, MAX_TOOL_M))?;
        bound(within("blade.thickness_m", b.thickness_m, 1.0))?;
        if !(b.angle_deg > 20.0 && b.angle_deg < 160.0) {
            return Err(err(
                "blade.angle_deg",
                format!("expected an angle in (20, 160) degrees, got {}", b.angle_deg),
            ));
        }
        if !(1..=256).contains(&b.slices) {
            return Err(err("blade.slices", format!("expected 1 to 256 slices, got {}", b.slices)));
        }
        if !b.start_x_m.is_finite() {
            return Err(err("blade.start_x_m", format!("expected a finite x, got {}", b.start_x_m)));
        }
        let f = &self.fee;
        // The profile ahead is sampled every cell up to the cutoff: bounded like the blade.
        bound(within("fee.cutoff_distance_m", f.cutoff_distance_m, MAX_TOOL_M))?;
        nonneg("fee.weight_lambda", f.weight_lambda)?;
        nonneg("fee.sample_spacing_m", f.sample_spacing_m)?;
        nonneg("fee.profile_start_m", f.profile_start_m)?;
        nonneg("fee.min_sampling_distance_m", f.min_sampling_distance_m)?;
        nonneg("fee.keep_alive_separation_m", f.keep_alive_separation_m)?;
        if f.sampling_steps == 0 {
            return Err(err("fee.sampling_steps", "expected at least 1, got 0".into()));
        }
        if let Some(d) = f.tool_friction_angle_deg {
            if !(0.0..90.0).contains(&d) {
                return Err(err(
                    "fee.tool_friction_angle_deg",
                    format!("expected an angle in [0, 90) degrees, got {d}"),
                ));
            }
        }
        if let Some(s) = f.surcharge_factor {
            if !(0.0..=1.0).contains(&s) {
                return Err(err("fee.surcharge_factor", format!("expected a factor in [0, 1], got {s}")));
            }
        }
        for (name, v) in [
            ("fee.move_down_pressure_pa", f.move_down_pressure_pa),
            ("fee.move_up_pressure_pa", f.move_up_pressure_pa),
        ] {
            if let Some(v) = v {
                nonneg(name, v)?;
            }
        }
        if let Some(a) = f.force_filter {
            if !(0.0..1.0).contains(&a) {
                return Err(err("fee.force_filter", format!("expected a factor in [0, 1), got {a}")));
            }
        }
        if let Some(c1) = f.tangent_fade_s_per_m {
            positive("fee.tangent_fade_s_per_m", c1)?;
        }
        if !(0.0..=0.5).contains(&self.pile.lateral_exchange) {
            return Err(err(
                "pile.lateral_exchange",
                format!("expected a fraction in [0, 0.5], got {}", self.pile.lateral_exchange),
            ));
        }
        if let Some(e) = &self.erosion {
            if !(e.rate > 0.0 && e.rate <= 0.5) {
                return Err(err("erosion.rate", format!("expected a fraction in (0, 0.5], got {}", e.rate)));
            }
            if !(1..=1000).contains(&e.max_iterations) {
                return Err(err(
                    "erosion.max_iterations",
                    format!("expected 1 to 1000, got {}", e.max_iterations),
                ));
            }
        }
        if let Some(p) = &self.particles {
            p.validate().map_err(|e| err(&e.field, e.message))?;
        }
        if let Some(v) = &self.vehicle {
            for (field, x) in [
                ("vehicle.start_x_m", v.start_x_m),
                ("vehicle.start_y_m", v.start_y_m),
                ("vehicle.yaw_deg", v.yaw_deg),
            ] {
                bound(ensure(field, x, ..))?;
            }
        }
        if let Some(t) = &self.task {
            t.validate().map_err(|e| err(&e.field, e.message))?;
            // The lane lies on the grid: its reward and observation are of the grid's soil.
            let (x0, x1) = (g.origin_m[0], g.origin_m[0] + g.length_m);
            bound(ensure("task.lane_start_x_m", t.lane_start_x_m, x0..=x1))?;
            bound(ensure("task.lane_end_x_m", t.lane_end_x_m, x0..=x1))?;
            if let Some(site) = &t.site {
                // The site lies on the grid: its grade is the grid's.
                let (y0, y1) = (g.origin_m[1], g.origin_m[1] + g.width_m);
                for v in site.site_x_m {
                    bound(ensure("task.site.site_x_m", v, x0..=x1))?;
                }
                for v in site.site_y_m {
                    bound(ensure("task.site.site_y_m", v, y0..=y1))?;
                }
            }
        }
        Ok(())
    }

    /// Puts `material` (a preset name or a material file) in every stratum.
    pub fn replace_soil(&mut self, material: &str) {
        for l in &mut self.soil.layers {
            l.material = material.to_owned();
        }
    }

    /// The scene as a TOML table (every key, defaults filled in, overrides applied).
    pub fn to_table(&self) -> SimResult<toml::Table> {
        toml::Table::try_from(self).map_err(|e| SimError::Scene {
            source_name: self.name.clone(),
            field: "scene".into(),
            message: e.to_string(),
        })
    }

    /// An upper estimate of the memory an episode of the scene holds, bytes: the grid's
    /// per-cell arrays and layer columns (one layer per stratum, and as many again for
    /// deposits and cuts), erosion's buffers and the particles at their limit.
    pub fn state_bytes_estimate(&self) -> f64 {
        let g = &self.grid;
        let cells = (g.length_m / g.cell_size_m).round() * (g.width_m / g.cell_size_m).round();
        let layers = 2.0 * self.soil.layers.len() as f64;
        let per_cell =
            BYTES_PER_CELL + BYTES_PER_LAYER * layers + if self.erosion.is_some() { 24.0 } else { 0.0 };
        let particles = self.particles.as_ref().map_or(0.0, |p| p.max_particles as f64 * BYTES_PER_PARTICLE);
        cells * per_cell + particles
    }

    /// Number of cells `(nx, ny)`.
    pub fn grid_size(&self) -> (usize, usize) {
        let g = &self.grid;
        (
            ((g.length_m / g.cell_size_m).round() as usize).max(2),
            ((g.width_m / g.cell_size_m).round() as usize).max(2),
        )
    }
}

/// How many scenes deep `extends` may chain (a cycle stops here).
const MAX_EXTENDS_DEPTH: usize = 8;

/// A scene table with its `extends = "base"` resolved: the base scene's table (itself
/// resolved) with this one merged over it.
fn resolve_extends(mut table: toml::Table, source: &str, depth: usize) -> SimResult<toml::Table> {
    let Some(base) = table.remove("extends") else { return Ok(table) };
    let err = |message: String| SimError::Scene {
        source_name: source.to_owned(),
        field: "extends".into(),
        message,
    };
    let toml::Value::String(base) = base else {
        return Err(err(format!("expected the name of a base scene, got {base}")));
    };
    if depth >= MAX_EXTENDS_DEPTH {
        return Err(err(format!(
            "expected at most {MAX_EXTENDS_DEPTH} scenes extending each other, got more (a cycle?)"
        )));
    }
    let (text, base_source) = Scene::read(&base)?;
    let base_table: toml::Table = toml::from_str(&text).map_err(|e| SimError::Scene {
        source_name: base_source.clone(),
        field: crate::error::toml_location(&text, &e),
        message: e.message().to_owned(),
    })?;
    let mut merged = resolve_extends(base_table, &base_source, depth + 1)?;
    merge_over(&mut merged, table);
    Ok(merged)
}

/// Merges `child` over `base`: tables merge key by key, other values replace, and `false`
/// where the base has a table removes it (`vehicle = false`: no machine).
fn merge_over(base: &mut toml::Table, child: toml::Table) {
    for (k, v) in child {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(c)) => merge_over(b, c),
            (Some(toml::Value::Table(_)), toml::Value::Boolean(false)) => {
                base.remove(&k);
            }
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Sets `key` (a unique leaf name or a dotted path) in `table`.
fn apply_override(table: &mut toml::Table, key: &str, value: &OverrideValue) -> Result<(), String> {
    let path: Vec<String> = if key.contains('.') {
        key.split('.').map(str::to_owned).collect()
    } else {
        let mut found = Vec::new();
        find_leaf(table, key, &mut Vec::new(), &mut found);
        match found.len() {
            1 => found.pop().unwrap(),
            0 => {
                let mut all = Vec::new();
                list_leaves(table, "", &mut all);
                return Err(format!("no scene value is named {key:?}; valid keys: {}", all.join(", ")));
            }
            _ => {
                let paths: Vec<String> = found.iter().map(|p| p.join(".")).collect();
                return Err(format!("{key:?} is ambiguous; name one of {}", paths.join(", ")));
            }
        }
    };
    let (last, parents) = path.split_last().ok_or("empty key")?;
    let mut node = table;
    for p in parents {
        node = match node.get_mut(p.as_str()) {
            Some(toml::Value::Table(t)) => t,
            _ => return Err(format!("no scene table {p:?} on the way to {key:?}")),
        };
    }
    let new = value.to_toml();
    match (node.get(last.as_str()), &new) {
        // A subsystem table switched on or off by a bool.
        (Some(toml::Value::Table(_)) | None, toml::Value::Boolean(on)) if is_switchable(last) => {
            if *on {
                if !node.contains_key(last.as_str()) {
                    node.insert(last.clone(), toml::Value::Table(toml::Table::new()));
                }
            } else {
                node.remove(last.as_str());
            }
        }
        (Some(old), _) => {
            // Integers where floats are expected are fine; other type changes are refused.
            let new = match (old, new) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                // A list of names given as one comma-separated string.
                (toml::Value::Array(_), toml::Value::String(s)) => toml::Value::Array(
                    s.split(',')
                        .map(str::trim)
                        .filter(|s| !s.is_empty())
                        .map(|s| toml::Value::String(s.into()))
                        .collect(),
                ),
                (o, n) if std::mem::discriminant(o) == std::mem::discriminant(&n) => n,
                (o, n) => return Err(format!("expected a {}, got a {}", o.type_str(), n.type_str())),
            };
            node.insert(last.clone(), new);
        }
        (None, _) => {
            // An optional key the scene leaves out (e.g. fee.tool_friction_angle_deg).
            node.insert(last.clone(), new);
        }
    }
    Ok(())
}

fn is_switchable(key: &str) -> bool {
    matches!(key, "erosion" | "compaction" | "particles" | "vehicle")
}

/// The optional keys a scene may leave out, by table: found by overrides even when absent.
const OPTIONAL_KEYS: &[(&str, &str)] = &[
    ("fee", "tool_friction_angle_deg"),
    ("fee", "surcharge_factor"),
    ("fee", "move_down_pressure_pa"),
    ("fee", "move_up_pressure_pa"),
    ("fee", "force_filter"),
    ("fee", "tangent_fade_s_per_m"),
    ("", "erosion"),
    ("", "compaction"),
    ("", "particles"),
];

fn find_leaf(table: &toml::Table, key: &str, prefix: &mut Vec<String>, found: &mut Vec<Vec<String>>) {
    let here = prefix.join(".");
    for (k, v) in table {
        if k == key && (is_switchable(k) || !matches!(v, toml::Value::Table(_))) {
            let mut p = prefix.clone();
            p.push(k.clone());
            found.push(p);
        } else if let toml::Value::Table(t) = v {
            prefix.push(k.clone());
            find_leaf(t, key, prefix, found);
            prefix.pop();
        }
    }
    for (t, k) in OPTIONAL_KEYS {
        if *t == here && *k == key && !table.contains_key(*k) {
            let mut p = prefix.clone();
            p.push((*k).to_owned());
            found.push(p);
        }
    }
}

fn list_leaves(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in table {
        let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(t) => list_leaves(t, &path, out),
            _ => out.push(path),
        }
    }
}
