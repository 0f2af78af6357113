//! `[terrain]` of a scene: the procedural surface's features, as declared.

use serde::{Deserialize, Serialize};

/// Upper bound on feature counts: far above any lane's needs, low enough that a typo (an
/// extra zero or three) fails validation instead of stalling `reset`.
pub const MAX_FEATURE_COUNT: usize = 10_000;

/// Upper bound on noise octaves: past 16 the finest octave is 2^-16 of the wavelength,
/// far below any cell.
pub const MAX_OCTAVES: u32 = 16;

/// A terrain surface, as a scene's `[terrain]` table declares it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSpec {
    /// Height of the plane at world (0, 0), m.
    pub base_height_m: f64,
    /// Rise of the plane per metre along x (m/m, dimensionless).
    #[serde(default)]
    pub slope_x: f64,
    /// Rise of the plane per metre along y (m/m, dimensionless).
    #[serde(default)]
    pub slope_y: f64,
    /// Fractal value noise added everywhere; none if absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSpec>,
    /// Randomly placed mounds (positive heights) or pits (negative); none if absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mounds: Option<MoundSpec>,
    /// Ruts running along x at random y; none if absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ruts: Option<RutSpec>,
    /// Linear ramps along x, in order; none if absent.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ramps: Vec<RampSpec>,
}

/// Fractal value noise: `octaves` layers of smooth lattice noise, octave `k` with
/// wavelength `wavelength_m / 2^k` and amplitude `amplitude_m * persistence^k`. Each layer
/// lies in [-1, 1], so the noise is bounded by `amplitude_m * sum(persistence^k)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Amplitude of the first octave, m (>= 0).
    pub amplitude_m: f64,
    /// Lattice spacing of the first octave, m (> 0).
    pub wavelength_m: f64,
    /// Number of octaves, in [1, 16].
    #[serde(default = "default_octaves")]
    pub octaves: u32,
    /// Amplitude ratio of successive octaves, in [0, 1].
    #[serde(default = "default_persistence")]
    pub persistence: f64,
}

fn default_octaves() -> u32 {
    3
}

fn default_persistence() -> f64 {
    0.5
}

/// Mounds with a raised-cosine profile `h (1 + cos(pi r / R)) / 2` for `r < R`, zero beyond:
/// smooth (continuous slope) and compactly supported. Centres are uniform over the grid
/// (or over `x_range_m` along x); overlapping mounds add.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoundSpec {
    /// Number of mounds, at most [`MAX_FEATURE_COUNT`].
    pub count: usize,
    /// Range `[lo, hi]` of the radius `R`, m (0 < lo <= hi), drawn uniformly.
    pub radius_m: [f64; 2],
    /// Range `[lo, hi]` of the peak height, m (lo <= hi; negative for pits), drawn uniformly.
    pub height_m: [f64; 2],
    /// World-x range `[lo, hi]` of the centres, m; the grid's x extent if absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_range_m: Option<[f64; 2]>,
}

/// Ruts along x, each across the whole grid with a raised-cosine cross-section of full
/// width `width_m`, at a centreline y drawn uniformly over the grid; overlapping ruts add.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RutSpec {
    /// Number of ruts, at most [`MAX_FEATURE_COUNT`].
    pub count: usize,
    /// Full width of a rut, m (> 0).
    pub width_m: f64,
    /// Range `[lo, hi]` of the depth at the centreline, m (0 <= lo <= hi), drawn uniformly.
    pub depth_m: [f64; 2],
}

/// A linear rise along x: zero before `from_x_m`, `height_m` after `to_x_m`, linear
/// between (a ramp up onto a plateau, or down into a cut when `height_m < 0`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RampSpec {
    /// World x where the ramp starts, m.
    pub from_x_m: f64,
    /// World x where the ramp ends (> `from_x_m`), m.
    pub to_x_m: f64,
    /// Total rise over the ramp, m (negative to descend).
    pub height_m: f64,
}

impl RampSpec {
    /// The ramp's rise at world x, m.
    pub(crate) fn rise(&self, x: f64) -> f64 {
        let t = ((x - self.from_x_m) / (self.to_x_m - self.from_x_m)).clamp(0.0, 1.0);
        self.height_m * t
    }
}

/// Largest height of any terrain feature, m.
const H_M: f64 = 1e3;

fn check(field: &str, value: f64, ok: bool, expected: &str) -> Result<(), String> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(format!("{field}: expected {expected}, got {value}"))
    }
}

fn check_range(field: &str, r: [f64; 2], lo_ok: impl Fn(f64) -> bool, expected: &str) -> Result<(), String> {
    let [lo, hi] = r;
    if lo.is_finite() && hi.is_finite() && lo <= hi && lo_ok(lo) {
        Ok(())
    } else {
        Err(format!("{field}: expected a range [lo, hi] with {expected}, got [{lo}, {hi}]"))
    }
}

fn check_count(field: &str, count: usize) -> Result<(), String> {
    if count <= MAX_FEATURE_COUNT {
        Ok(())
    } else {
        Err(format!("{field}: expected a count in [0, {MAX_FEATURE_COUNT}], got {count}"))
    }
}

impl TerrainSpec {
    /// Checks every field; the message names the field (`terrain.mounds.radius_m`), what
    /// was expected and what arrived.
    pub fn validate(&self) -> Result<(), String> {
        // Heights within a kilometre (H_M): beyond it grade errors overflow their squares.
        let h = |v: f64| v.abs() <= H_M;
        check(
            "terrain.base_height_m",
            self.base_height_m,
            h(self.base_height_m),
            "a height in [-1e3, 1e3] m",
        )?;
        // Steeper than 10 m/m is a cliff, not ground a machine drives on.
        check("terrain.slope_x", self.slope_x, self.slope_x.abs() <= 10.0, "a slope in [-10, 10]")?;
        check("terrain.slope_y", self.slope_y, self.slope_y.abs() <= 10.0, "a slope in [-10, 10]")?;
        if let Some(n) = &self.noise {
            check(
                "terrain.noise.amplitude_m",
                n.amplitude_m,
                n.amplitude_m >= 0.0 && h(n.amplitude_m),
                "an amplitude in [0, 1e3] m",
            )?;
            check(
                "terrain.noise.wavelength_m",
                n.wavelength_m,
                n.wavelength_m > 0.0 && n.wavelength_m <= 1e6,
                "a wavelength in (0, 1e6] m",
            )?;
            if !(1..=MAX_OCTAVES).contains(&n.octaves) {
                return Err(format!(
                    "terrain.noise.octaves: expected an octave count in [1, {MAX_OCTAVES}], got {}",
                    n.octaves
                ));
            }
            check(
                "terrain.noise.persistence",
                n.persistence,
                (0.0..=1.0).contains(&n.persistence),
                "a persistence in [0, 1]",
            )?;
        }
        if let Some(m) = &self.mounds {
            check_count("terrain.mounds.count", m.count)?;
            check_range(
                "terrain.mounds.radius_m",
                m.radius_m,
                |lo| lo > 0.0 && m.radius_m[1] <= 1e6,
                "0 < lo <= hi <= 1e6 (m)",
            )?;
            check_range(
                "terrain.mounds.height_m",
                m.height_m,
                |lo| h(lo) && h(m.height_m[1]),
                "-1e3 <= lo <= hi <= 1e3 (m)",
            )?;
            if let Some(xr) = m.x_range_m {
                check_range("terrain.mounds.x_range_m", xr, |_| true, "lo <= hi (world x, m)")?;
            }
        }
        if let Some(r) = &self.ruts {
            check_count("terrain.ruts.count", r.count)?;
            check(
                "terrain.ruts.width_m",
                r.width_m,
                r.width_m > 0.0 && r.width_m <= 1e6,
                "a width in (0, 1e6] m",
            )?;
            check_range(
                "terrain.ruts.depth_m",
                r.depth_m,
                |lo| lo >= 0.0 && h(r.depth_m[1]),
                "0 <= lo <= hi <= 1e3 (m)",
            )?;
        }
        if self.ramps.len() > MAX_FEATURE_COUNT {
            return Err(format!(
                "terrain.ramps: expected at most {MAX_FEATURE_COUNT} ramps, got {}",
                self.ramps.len()
            ));
        }
        for (i, r) in self.ramps.iter().enumerate() {
            check(&format!("terrain.ramps[{i}].from_x_m"), r.from_x_m, true, "a finite x (m)")?;
            check(
                &format!("terrain.ramps[{i}].to_x_m"),
                r.to_x_m,
                r.to_x_m > r.from_x_m,
                &format!("a finite x > from_x_m = {} (m)", r.from_x_m),
            )?;
            check(
                &format!("terrain.ramps[{i}].height_m"),
                r.height_m,
                h(r.height_m),
                "a height in [-1e3, 1e3] m",
            )?;
        }
        Ok(())
    }
}
