//! `[task]` of a scene: the grading lane, the carrier's limits and the reward.

use std::f64::consts::FRAC_PI_2;
use std::ops::Bound;

use serde::{Deserialize, Serialize};

use crate::config::validate::{ensure, ensure_count, FieldError, Validate};

/// `[task]` of a scene: the grading lane, the carrier and the reward.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Height of the target grade, m (a level plane).
    pub target_height_m: f64,
    /// Lane: where the blade starts and where the episode ends (edge x), m.
    pub lane_start_x_m: f64,
    /// Lane end (edge x), m.
    pub lane_end_x_m: f64,
    /// Commanded travel speed, m/s.
    pub speed_m_s: f64,
    /// Physics steps per env step.
    pub frame_skip: usize,
    /// Point-mass carrier: its mass, kg; a scene with a `[vehicle]` takes the machine's
    /// own and may leave it out (default: a 4-tonne compact track loader, Cat 259D3).
    #[serde(default = "default_mass")]
    pub mass_kg: f64,
    /// Largest drawbar pull, N (about 0.75 of its weight on firm soil).
    pub max_drawbar_pull_n: f64,
    /// Largest lift rate of the cutting edge, m/s.
    pub max_lift_rate_m_s: f64,
    /// Largest pitch rate, rad/s.
    pub max_pitch_rate_rad_s: f64,
    /// Pitch travel about the scene's face angle, rad.
    pub pitch_limit_rad: f64,
    /// Point-mass carrier: the largest force its lift cylinders hold against the soil's
    /// push, N; a scene with a `[vehicle]` takes the machine's cylinders (default: 90 kN m
    /// over the loader's 2.65 m reach).
    #[serde(default = "default_lift_force")]
    pub max_lift_force_n: f64,
    /// Highest edge above the ground at the start, m.
    pub max_edge_height_m: f64,
    /// Start: edge height above the ground, m.
    pub start_edge_height_m: f64,
    /// A step whose speed is below this share of the commanded one stalls.
    pub stall_speed_fraction: f64,
    /// Env steps of stall in a row that end the episode.
    pub stall_steps: usize,
    /// Reward per step of stall.
    pub stall_penalty: f64,
    /// Reward per unit squared action (effort).
    pub effort_penalty: f64,
    /// Observation: height map cells ahead of the edge and across, and their spacing, m.
    pub map_ahead: usize,
    /// Cells across.
    pub map_across: usize,
    /// Spacing along travel, m.
    pub map_spacing_m: f64,
    /// How far behind the edge the map starts, m.
    pub map_behind_m: f64,
    /// Presets (or material files) from which each episode draws, by its seed, the soil
    /// of every stratum; empty keeps the scene's strata. An override may give the list
    /// as one comma-separated string (`random_soils="sand,clay"`).
    #[serde(default)]
    pub random_soils: Vec<String>,
    /// A site to level (`SoilDozeLevel-v0`) instead of a lane: the agent drives the belts
    /// too, and the grade is measured over the site. None: the lane task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub site: Option<SiteConfig>,
}

/// `[task.site]`: a rectangular site with piles dumped on it, to spread to a target grade
/// whose cut and fill balance. The machine starts heading +x with its edge at
/// `task.lane_start_x_m`, at `site_start_y_m`; the lane's end plays no part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteConfig {
    /// World x extent of the site, m: where the grade is measured.
    pub site_x_m: [f64; 2],
    /// World y extent of the site, m.
    pub site_y_m: [f64; 2],
    /// World y of the edge's centre at the start, m.
    #[serde(default)]
    pub site_start_y_m: f64,
    /// Number of dumped piles, drawn uniformly in `[lo, hi]`.
    pub pile_count: [usize; 2],
    /// Solid-plus-void (bulk) volume of each pile, m^3, drawn uniformly in `[lo, hi]`: a
    /// cone of the top stratum's loose soil at its angle of repose.
    pub pile_volume_m3: [f64; 2],
    /// Pile centres keep this far inside the site's edges, m.
    pub pile_margin_m: f64,
    /// The target grade is a plane through the site's mean surface (after dumping: cut and
    /// fill balance) rising along x with a slope drawn uniformly in `[-s, s]`, m/m.
    pub grade_slope_max: f64,
    /// The episode is terminated, leveled, when the site's RMS error is below this, m.
    pub tolerance_rms_m: f64,
    /// Reward per env step (time cost, >= 0, subtracted).
    pub time_penalty: f64,
    /// Reward on tipping over or leaving the site (>= 0, subtracted).
    pub fail_penalty: f64,
    /// The coarse map of the site's error in the observation: blocks along x and y.
    pub site_map_cells: [usize; 2],
    /// The episode ends (failed) when the edge leaves the site by more than this, m.
    pub bounds_margin_m: f64,
}

impl Validate for SiteConfig {
    fn validate(&self) -> Result<(), FieldError> {
        for (f, r) in [("task.site.site_x_m", self.site_x_m), ("task.site.site_y_m", self.site_y_m)] {
            ensure(f, r[0], -1e4..=1e4)?;
            ensure(f, r[1], (Bound::Excluded(r[0]), Bound::Included(1e4)))?;
        }
        ensure("task.site.site_start_y_m", self.site_start_y_m, self.site_y_m[0]..=self.site_y_m[1])?;
        ensure_count("task.site.pile_count", self.pile_count[0], 0..=MAX_PILES)?;
        ensure_count("task.site.pile_count", self.pile_count[1], self.pile_count[0]..=MAX_PILES)?;
        ensure("task.site.pile_volume_m3", self.pile_volume_m3[0], 0.0..=1e3)?;
        ensure("task.site.pile_volume_m3", self.pile_volume_m3[1], self.pile_volume_m3[0]..=1e3)?;
        let half = 0.5 * (self.site_x_m[1] - self.site_x_m[0]).min(self.site_y_m[1] - self.site_y_m[0]);
        ensure("task.site.pile_margin_m", self.pile_margin_m, 0.0..half)?;
        ensure("task.site.grade_slope_max", self.grade_slope_max, 0.0..=0.2)?;
        ensure("task.site.tolerance_rms_m", self.tolerance_rms_m, 0.0..=10.0)?;
        ensure("task.site.time_penalty", self.time_penalty, 0.0..)?;
        ensure("task.site.fail_penalty", self.fail_penalty, 0.0..)?;
        ensure_count("task.site.site_map_cells", self.site_map_cells[0], 1..=MAX_MAP_SIDE)?;
        ensure_count("task.site.site_map_cells", self.site_map_cells[1], 1..=MAX_MAP_SIDE)?;
        ensure("task.site.bounds_margin_m", self.bounds_margin_m, 0.0..=100.0)?;
        Ok(())
    }
}

/// Most piles a site may have dumped on it.
pub const MAX_PILES: usize = 64;

impl Validate for TaskConfig {
    fn validate(&self) -> Result<(), FieldError> {
        let positive = (Bound::Excluded(0.0), Bound::Unbounded);
        // Within a kilometre of the datum: beyond it the grade errors overflow their squares.
        ensure("task.target_height_m", self.target_height_m, -1e3..=1e3)?;
        ensure("task.lane_start_x_m", self.lane_start_x_m, ..)?;
        ensure(
            "task.lane_end_x_m",
            self.lane_end_x_m,
            (Bound::Excluded(self.lane_start_x_m), Bound::Unbounded),
        )?;
        ensure("task.speed_m_s", self.speed_m_s, (Bound::Excluded(0.0), Bound::Included(10.0)))?;
        // An env step is at most a few seconds of physics: more cannot be interrupted.
        ensure_count("task.frame_skip", self.frame_skip, 1..=1000)?;
        for (f, v) in [
            ("task.mass_kg", self.mass_kg),
            ("task.max_drawbar_pull_n", self.max_drawbar_pull_n),
            ("task.max_lift_force_n", self.max_lift_force_n),
        ] {
            ensure(f, v, positive)?;
        }
        ensure(
            "task.max_lift_rate_m_s",
            self.max_lift_rate_m_s,
            (Bound::Excluded(0.0), Bound::Included(10.0)),
        )?;
        ensure(
            "task.max_pitch_rate_rad_s",
            self.max_pitch_rate_rad_s,
            (Bound::Excluded(0.0), Bound::Included(10.0)),
        )?;
        // Pitch travel about the face angle: a negative limit would invert the stops.
        ensure("task.pitch_limit_rad", self.pitch_limit_rad, 0.0..=FRAC_PI_2)?;
        ensure(
            "task.max_edge_height_m",
            self.max_edge_height_m,
            (Bound::Excluded(0.0), Bound::Included(10.0)),
        )?;
        ensure("task.start_edge_height_m", self.start_edge_height_m, -1.0..=self.max_edge_height_m)?;
        ensure("task.stall_speed_fraction", self.stall_speed_fraction, 0.0..=1.0)?;
        ensure_count("task.stall_steps", self.stall_steps, 1..)?;
        ensure("task.stall_penalty", self.stall_penalty, 0.0..)?;
        ensure("task.effort_penalty", self.effort_penalty, 0.0..)?;
        ensure_count("task.map_ahead", self.map_ahead, 1..=MAX_MAP_SIDE)?;
        ensure_count("task.map_across", self.map_across, 1..=MAX_MAP_SIDE)?;
        ensure("task.map_spacing_m", self.map_spacing_m, (Bound::Excluded(0.0), Bound::Included(10.0)))?;
        ensure("task.map_behind_m", self.map_behind_m, 0.0..=100.0)?;
        if self.random_soils.len() > MAX_RANDOM_SOILS || self.random_soils.iter().any(|m| m.trim().is_empty())
        {
            return Err(FieldError::new(
                "task.random_soils",
                format!(
                    "expected at most {MAX_RANDOM_SOILS} non-empty preset names or material files, got {:?}",
                    self.random_soils
                ),
            ));
        }
        if let Some(site) = &self.site {
            site.validate()?;
        }
        Ok(())
    }
}

fn default_mass() -> f64 {
    4100.0
}

fn default_lift_force() -> f64 {
    34000.0
}

/// Most soils a task may draw from.
pub const MAX_RANDOM_SOILS: usize = 64;

/// Largest side of the observation's height map, cells.
pub const MAX_MAP_SIDE: usize = 256;
