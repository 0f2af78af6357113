//! `[task]` of a scene: the grading lane, the carrier's limits and the reward.

use serde::{Deserialize, Serialize};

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
    /// Carrier mass, kg (a 4-tonne compact track loader).
    pub mass_kg: f64,
    /// Largest drawbar pull, N (about 0.75 of its weight on firm soil).
    pub max_drawbar_pull_n: f64,
    /// Largest lift rate of the cutting edge, m/s.
    pub max_lift_rate_m_s: f64,
    /// Largest pitch rate, rad/s.
    pub max_pitch_rate_rad_s: f64,
    /// Pitch travel about the scene's face angle, rad.
    pub pitch_limit_rad: f64,
    /// Largest force the lift cylinders hold against the soil's push, N.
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
}
