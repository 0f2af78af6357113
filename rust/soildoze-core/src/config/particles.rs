//! `[particles]` of a scene: the soil particles' solver and merging settings.

use serde::{Deserialize, Serialize};

use crate::config::validate::{FieldError, Validate};

/// Which particles go first when the count is over the limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Cull {
    /// The oldest particles merge first.
    #[default]
    Oldest,
    /// The slowest particles merge first.
    Slowest,
}

/// The scene's `[particles]` table: on when present.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlesConfig {
    /// Particle radius, m.
    #[serde(default = "d_radius")]
    pub radius_m: f64,
    /// Solver substeps per physics step.
    #[serde(default = "d_substeps")]
    pub substeps: usize,
    /// Gauss-Seidel passes per substep (after the stabilising pass).
    #[serde(default = "d_iterations")]
    pub iterations: usize,
    /// Most particles alive; above it the extra ones merge into the grid (never deleted).
    #[serde(default = "d_max")]
    pub max_particles: usize,
    /// Which merge first at the limit: "oldest" or "slowest".
    #[serde(default)]
    pub cull: Cull,
    /// A particle is at rest below this speed, m/s.
    #[serde(default = "d_merge_speed")]
    pub merge_speed_m_s: f64,
    /// ... and merges into the grid after resting on it this long, s.
    #[serde(default = "d_merge_age")]
    pub merge_age_s: f64,
    /// Merging on (off: particles stay particles, e.g. to watch the surcharge).
    #[serde(default = "d_true")]
    pub merge: bool,
    /// Linear velocity damping, 1/s.
    #[serde(default = "d_damping")]
    pub damping_per_s: f64,
    /// Speed limit, m/s (a safety net; contacts alone keep speeds far below it).
    #[serde(default = "d_max_speed")]
    pub max_speed_m_s: f64,
    /// Overlaps are pushed apart no faster than this, m/s (PhysX's max depenetration
    /// velocity): spawning into a crowd does not blow it apart.
    #[serde(default = "d_separation")]
    pub max_separation_speed_m_s: f64,
    /// The flank angle of a poured pile of frictionless, cohesionless particles, deg: the
    /// packing's own (these particles do not roll). With the pairs' contact friction `mu`
    /// a poured pile stands at `theta`, `tan(theta) = tan(frictionless_repose_deg) +
    /// repose_friction_gain * mu`; the pairs' friction is that relation inverted at the
    /// soil's angle of repose (module docs of `particles`). Measured with
    /// `tests/particles.rs`' pour (piles of 3,000, 12 seeds per friction): 28.9 deg at
    /// 0.07 m, 1 x 1, with the contacts in the order of the search that finds them each
    /// substep (28.3 in the former neighbour list's order; 27.1 at 25 mm, 2 x 2, 4 seeds,
    /// in that order).
    #[serde(default = "d_frictionless_repose")]
    pub frictionless_repose_deg: f64,
    /// How fast a poured pile's `tan(theta)` rises with the pairs' contact friction
    /// (`frictionless_repose_deg`). Measured: 1.31 (least squares over friction 0 to 0.25
    /// in steps of 0.05, the means of 12 pours each within 1.0 deg of the line; 1.31 in the
    /// former neighbour list's order too, within 1.2 deg; at 25 mm, 2 x 2 friction 0.12
    /// and 0.2 within 0.4 deg of it in that order).
    #[serde(default = "d_repose_friction_gain")]
    pub repose_friction_gain: f64,
    /// Contact friction of a particle on the grid is this times tan(phi) at the loose void
    /// ratio. The grid is the soil's continuum: a particle sliding on it shears soil on
    /// soil, with the soil's own friction (1), and the smooth grid has no grains for it to
    /// interlock with, as the pairs do (which is why they need less). It
    /// is what a heap shoved along the ground resists with (the pile model's `tan(phi)`);
    /// over the FEE wedge's top, the grid moves with the blade (module docs of
    /// `particles`). Measured in `tests/particles.rs`: a blade skimming 5.1 kN of sand
    /// particles feels 0.32 tan(phi) W at 25 mm and 0.46 at the task's 0.07 m (0.30 and
    /// 0.29 at 0.2); poured piles move by less than a degree at the task's settings.
    #[serde(default = "d_ground_friction_scale")]
    pub ground_friction_scale: f64,
    /// Particles slower than this stay put (sleep), m/s.
    #[serde(default = "d_sleep")]
    pub sleep_speed_m_s: f64,
}

fn d_radius() -> f64 {
    0.025
}
fn d_substeps() -> usize {
    2
}
fn d_iterations() -> usize {
    2
}
fn d_max() -> usize {
    20_000
}
fn d_merge_speed() -> f64 {
    0.05
}
fn d_merge_age() -> f64 {
    0.5
}
fn d_true() -> bool {
    true
}
fn d_damping() -> f64 {
    1.0
}
fn d_max_speed() -> f64 {
    10.0
}
fn d_separation() -> f64 {
    0.5
}
fn d_frictionless_repose() -> f64 {
    28.9
}
fn d_repose_friction_gain() -> f64 {
    1.31
}
fn d_ground_friction_scale() -> f64 {
    1.0
}
fn d_sleep() -> f64 {
    0.02
}

impl Default for ParticlesConfig {
    fn default() -> Self {
        Self {
            radius_m: d_radius(),
            substeps: d_substeps(),
            iterations: d_iterations(),
            max_particles: d_max(),
            cull: Cull::default(),
            merge_speed_m_s: d_merge_speed(),
            merge_age_s: d_merge_age(),
            merge: true,
            damping_per_s: d_damping(),
            max_speed_m_s: d_max_speed(),
            max_separation_speed_m_s: d_separation(),
            sleep_speed_m_s: d_sleep(),
            frictionless_repose_deg: d_frictionless_repose(),
            repose_friction_gain: d_repose_friction_gain(),
            ground_friction_scale: d_ground_friction_scale(),
        }
    }
}

impl Validate for ParticlesConfig {
    fn validate(&self) -> Result<(), FieldError> {
        let bad = |f: &str, m: String| Err(FieldError::new(format!("particles.{f}"), m));
        if !(self.radius_m > 1e-3 && self.radius_m <= 1.0) {
            return bad("radius_m", format!("expected a radius in (0.001, 1] m, got {}", self.radius_m));
        }
        if !(1..=64).contains(&self.substeps) {
            return bad("substeps", format!("expected 1 to 64, got {}", self.substeps));
        }
        if !(1..=64).contains(&self.iterations) {
            return bad("iterations", format!("expected 1 to 64, got {}", self.iterations));
        }
        if self.max_particles == 0 || self.max_particles > 10_000_000 {
            return bad("max_particles", format!("expected 1 to 1e7, got {}", self.max_particles));
        }
        for (f, v) in [
            ("merge_speed_m_s", self.merge_speed_m_s),
            ("merge_age_s", self.merge_age_s),
            ("damping_per_s", self.damping_per_s),
            ("sleep_speed_m_s", self.sleep_speed_m_s),
            ("ground_friction_scale", self.ground_friction_scale),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("expected a finite value >= 0, got {v}"));
            }
        }
        if !(self.frictionless_repose_deg > 0.0 && self.frictionless_repose_deg < 90.0) {
            return bad(
                "frictionless_repose_deg",
                format!("expected an angle in (0, 90) deg, got {}", self.frictionless_repose_deg),
            );
        }
        for (f, v) in [
            ("max_speed_m_s", self.max_speed_m_s),
            ("max_separation_speed_m_s", self.max_separation_speed_m_s),
            ("repose_friction_gain", self.repose_friction_gain),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("expected a finite value > 0, got {v}"));
            }
        }
        Ok(())
    }
}
