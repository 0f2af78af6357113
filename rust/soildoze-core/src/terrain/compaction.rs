//! Compaction under vertical load: the critical-state model of the seed ("Compaction and
//! Erosion").
//!
//! Each layer of a column carries the applied pressure, spread 2:1 with depth, plus the
//! weight of the soil above its middle. A layer looser than the virgin compression line
//! (VCL) at that stress is pushed onto it, permanently; a layer on or below the line only
//! answers elastically, along the recompression slope, which [`elastic_settlement`] reports
//! without changing the grid. Void ratio and thickness change together: solids never do.
//!
//! Under a footprint the stress falls steeply with depth, so a stratum is cut into pieces
//! of at most [`SUB_LAYER_M`] where the load reaches it, each compacting at its own middle;
//! the pieces the load left unchanged are joined again. Without that, one 0.35 m stratum of
//! clay under a descending cut ended at void ratio 0.95 on the cut's floor where the same
//! clay in 2 cm strata ended at 0.75 (`tests/compaction.rs`; now 0.76 and 0.75).
//!
//! What it is: a one-dimensional `e - ln(sigma_v)` line on the vertical stress, not a
//! critical-state model on the mean effective stress; unloading does not rebound along
//! `kappa` in the grid, and the blade's load bears on its plate's strip (width times plate
//! thickness) rather than its contact area. Those are left for later.

use super::grid::{Grid, Layer};
use crate::soil::state::moist_unit_weight;
use crate::soil::SoilMaterial;

/// Stress at which the VCL has void ratio `e_N`, Pa.
pub const REFERENCE_STRESS_PA: f64 = 1000.0;

/// A layer compacts only when it lies above the VCL by more than this void ratio. It
/// absorbs the round-off of solving for the layer's compacted middle, so that loading a
/// compacted layer again with the same stress changes nothing.
pub const VOID_RATIO_TOLERANCE: f64 = 1e-12;

/// Newton steps allowed when solving for a layer's compacted void ratio; it converges in a
/// handful, the bound only guards a pathological material.
const MAX_SOLVE_STEPS: usize = 60;

/// Critical-state compression of one material: the VCL `e = e_N - lambda ln(p / 1 kPa)`,
/// unloading and reloading along `kappa`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompactionModel {
    /// Void ratio of the VCL at 1 kPa, `e_N`.
    pub virgin_compression_intercept: f64,
    /// Slope `lambda` of the VCL, `-de / d ln p`.
    pub compression_slope: f64,
    /// Slope `kappa` of unloading and reloading, `-de / d ln p`; reversible, so it never
    /// changes the grid: [`elastic_settlement`] uses it.
    pub recompression_slope: f64,
    /// A layer whose share of the applied stress is below this does not compact, Pa.
    pub min_stress_pa: f64,
    /// Layers thinner than this do not compact, m.
    pub min_layer_height_m: f64,
    /// Densest void ratio `e_min`: compaction stops there however high the stress.
    pub void_ratio_min: f64,
}

impl CompactionModel {
    /// The model of a material (its `[compaction]` section and `density.void_ratio_min`).
    pub fn from_material(m: &SoilMaterial) -> Self {
        let c = &m.compaction;
        Self {
            virgin_compression_intercept: c.virgin_compression_intercept,
            compression_slope: c.compression_slope,
            recompression_slope: c.recompression_slope,
            min_stress_pa: c.min_stress_pa,
            min_layer_height_m: c.min_layer_height_m,
            void_ratio_min: m.density.void_ratio_min,
        }
    }

    /// Void ratio of the VCL at vertical stress `stress_pa` (> 0), not clamped to `e_min`.
    pub fn virgin_void_ratio(&self, stress_pa: f64) -> f64 {
        self.virgin_compression_intercept - self.compression_slope * (stress_pa / REFERENCE_STRESS_PA).ln()
    }

    /// The void ratio a layer at `e_old` compacts to, or `None` if it is not above the VCL.
    /// `stress_at(e)` gives the stress at the layer's middle and its derivative in `e`
    /// when the layer has void ratio `e`: compaction moves the middle up, towards the load.
    fn plastic_void_ratio(&self, e_old: f64, stress_at: impl Fn(f64) -> (f64, f64)) -> Option<f64> {
        let e_min = self.void_ratio_min;
        // Distance above the VCL at the stress the layer feels at void ratio `e`.
        let excess = |e: f64| {
            let (s, ds) = stress_at(e);
            (e - self.virgin_void_ratio(s), 1.0 + self.compression_slope * ds / s)
        };
        if !(e_old > e_min) || !(excess(e_old).0 > VOID_RATIO_TOLERANCE) {
            return None;
        }
        if excess(e_min).0 >= 0.0 {
            return Some(e_min);
        }
        // The root lies in (e_min, e_old): Newton, falling back to bisection when a step
        // leaves the bracket.
        let (mut lo, mut hi) = (e_min, e_old);
        let mut e = self.virgin_void_ratio(stress_at(e_old).0).clamp(lo, hi);
        for _ in 0..MAX_SOLVE_STEPS {
            let (f, df) = excess(e);
            if f > 0.0 {
                hi = e;
            } else {
                lo = e;
            }
            let mut next = e - f / df;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            let done = (next - e).abs() <= 4.0 * f64::EPSILON * e;
            e = next;
            if done {
                break;
            }
        }
        Some(e.max(e_min))
    }
}

/// The applied stress `applied_pa` of a footprint of least width `footprint_width_m` at
/// `depth_m` below it, spread 2:1: `applied * B / (B + z)`. An infinite width is a uniform
/// load that does not spread.
pub fn load_stress(applied_pa: f64, footprint_width_m: f64, depth_m: f64) -> f64 {
    if footprint_width_m.is_infinite() {
        applied_pa
    } else {
        applied_pa * footprint_width_m / (footprint_width_m + depth_m)
    }
}

fn check_footprint(footprint_width_m: f64) {
    assert!(footprint_width_m > 0.0, "footprint_width_m: expected a width > 0 m, got {footprint_width_m}");
}

/// Compacts column `i` under a vertical stress `applied_pa` on a footprint of least width
/// `footprint_width_m` (> 0; infinite for a uniform load). Each layer, top first, feels
/// `sigma = applied B / (B + z) + overburden` at its middle, depth `z`, the overburden being
/// the moist weight of the soil above that middle. A layer above the VCL at `sigma` moves
/// onto it (not below `e_min`); its thickness scales by `(1 + e_new) / (1 + e_old)`. Layers
/// thinner than `min_layer_height_m`, or whose share of the applied stress is below
/// `min_stress_pa`, are left alone. `models[m]` and `materials[m]` belong to material `m`.
/// Returns the change of the surface height, m (<= 0).
pub fn compact_cell(
    grid: &mut Grid,
    i: usize,
    applied_pa: f64,
    footprint_width_m: f64,
    models: &[CompactionModel],
    materials: &[SoilMaterial],
) -> f64 {
    check_footprint(footprint_width_m);
    if !(applied_pa > 0.0) {
        return 0.0;
    }
    let b = footprint_width_m;
    grid.edit_column(i, |col| {
        let groups = split_loaded_layers(col, applied_pa, b, models);
        let (mut depth, mut weight, mut change) = (0.0, 0.0, 0.0);
        for layer in col.iter_mut().rev() {
            let m = layer.material as usize;
            let (model, d) = (&models[m], &materials[m].density);
            // The layer's weight per area; compaction keeps it (same solids, same water).
            let own = moist_unit_weight(d.particle_density_kg_m3, d.water_content, layer.void_ratio)
                * layer.thickness;
            let share = load_stress(applied_pa, b, depth + 0.5 * layer.thickness);
            if layer.thickness >= model.min_layer_height_m && share >= model.min_stress_pa {
                let solid = layer.solid_thickness();
                let overburden = weight + 0.5 * own;
                let stress_at = |e: f64| {
                    let z = depth + 0.5 * solid * (1.0 + e);
                    let ds = if b.is_infinite() {
                        0.0
                    } else {
                        -applied_pa * b / ((b + z) * (b + z)) * 0.5 * solid
                    };
                    (load_stress(applied_pa, b, z) + overburden, ds)
                };
                if let Some(e_new) = model.plastic_void_ratio(layer.void_ratio, stress_at) {
                    let thickness = layer.thickness * (1.0 + e_new) / (1.0 + layer.void_ratio);
                    change += thickness - layer.thickness;
                    layer.thickness = thickness;
                    layer.void_ratio = e_new;
                }
            }
            depth += layer.thickness;
            weight += own;
        }
        rejoin_pieces(col, &groups);
        change
    })
}

/// Largest piece a stratum is cut into where the load reaches it, m: the stress falls
/// steeply under a narrow footprint, so a thick stratum evaluated at its middle alone would
/// compact far less than the same soil split into thin strata. Pieces of this size make
/// the result independent of how the strata were declared, to the stress's change over
/// one piece.
pub const SUB_LAYER_M: f64 = 0.02;

/// Cuts the layers of `col` (bottom first) that lie where a footprint's spreading stress
/// still reaches their material's `min_stress_pa` into pieces of at most [`SUB_LAYER_M`]
/// (never thinner than the material's `min_layer_height_m`); solids, void ratios and flags
/// are kept. A uniform load (infinite width) does not fall with depth and splits nothing.
/// Returns, bottom first, each original layer and the number of pieces it became.
fn split_loaded_layers(
    col: &mut Vec<Layer>,
    applied_pa: f64,
    b: f64,
    models: &[CompactionModel],
) -> Vec<(Layer, usize)> {
    let mut out: Vec<Layer> = Vec::with_capacity(col.len());
    let mut groups = Vec::with_capacity(col.len());
    let mut depth = 0.0;
    // Top first: the depth of each layer's top is known on the way down.
    for layer in col.iter().rev() {
        let model = &models[layer.material as usize];
        let size = SUB_LAYER_M.max(model.min_layer_height_m);
        let reached = b.is_finite() && load_stress(applied_pa, b, depth) >= model.min_stress_pa;
        let pieces = if reached { (layer.thickness / size).floor().max(1.0) as usize } else { 1 };
        for _ in 0..pieces {
            out.push(Layer { thickness: layer.thickness / pieces as f64, ..*layer });
        }
        groups.push((*layer, pieces));
        depth += layer.thickness;
    }
    out.reverse();
    groups.reverse();
    *col = out;
    groups
}

/// Undoes [`split_loaded_layers`] where the load left pieces as they were: a layer none of
/// whose pieces compacted is restored exactly, and the unchanged pieces of a layer that
/// compacted only in part are joined, so splitting costs layers only where compaction acted.
fn rejoin_pieces(col: &mut Vec<Layer>, groups: &[(Layer, usize)]) {
    let mut out: Vec<Layer> = Vec::with_capacity(groups.len());
    let mut at = 0;
    for &(original, n) in groups {
        let pieces = &col[at..at + n];
        at += n;
        if pieces.iter().all(|p| p.void_ratio == original.void_ratio) {
            out.push(original);
            continue;
        }
        let mut run: Option<Layer> = None;
        for p in pieces {
            match &mut run {
                Some(r) if r.void_ratio == p.void_ratio && p.void_ratio == original.void_ratio => {
                    r.thickness += p.thickness;
                }
                _ => {
                    out.extend(run.take());
                    run = Some(*p);
                }
            }
        }
        out.extend(run);
    }
    *col = out;
}

/// The reversible settlement of column `i` under `applied_pa` on a footprint of least
/// width `footprint_width_m`, m (>= 0, downward); the grid is not changed. Each layer
/// reloads along `kappa` from its overburden `sigma_0` to `sigma_0 + applied B / (B + z)`:
/// `de = kappa ln(sigma_loaded / sigma_0)`, thickness change `thickness de / (1 + e)`.
/// Meant for a column [`compact_cell`] has already put on or below the VCL under the same
/// load, where the whole response is elastic (the vehicle's sinkage). Every layer counts:
/// the thresholds of compaction do not apply to an elastic response.
pub fn elastic_settlement(
    grid: &Grid,
    i: usize,
    applied_pa: f64,
    footprint_width_m: f64,
    models: &[CompactionModel],
    materials: &[SoilMaterial],
) -> f64 {
    check_footprint(footprint_width_m);
    if !(applied_pa > 0.0) {
        return 0.0;
    }
    let (mut depth, mut weight, mut settlement) = (0.0, 0.0, 0.0);
    for layer in grid.column(i).iter().rev() {
        let m = layer.material as usize;
        let d = &materials[m].density;
        let own =
            moist_unit_weight(d.particle_density_kg_m3, d.water_content, layer.void_ratio) * layer.thickness;
        let unloaded = weight + 0.5 * own;
        let loaded = unloaded + load_stress(applied_pa, footprint_width_m, depth + 0.5 * layer.thickness);
        let de = models[m].recompression_slope * (loaded / unloaded).ln();
        settlement += layer.thickness * de / (1.0 + layer.void_ratio);
        depth += layer.thickness;
        weight += own;
    }
    settlement
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::Layer;

    const CLAY: u16 = 0;
    const SAND: u16 = 1;

    fn materials() -> Vec<SoilMaterial> {
        vec![SoilMaterial::preset("clay").unwrap(), SoilMaterial::preset("sand").unwrap()]
    }

    fn models(materials: &[SoilMaterial]) -> Vec<CompactionModel> {
        materials.iter().map(CompactionModel::from_material).collect()
    }

    /// One cell whose layers are given top first as (material, thickness, void ratio).
    fn column(top_first: &[(u16, f64, f64)]) -> Grid {
        let mut g = Grid::new(1, 1, 0.1, [0.0, 0.0], vec![-3.0]);
        for (k, &(material, thickness, void_ratio)) in top_first.iter().rev().enumerate() {
            // Alternate the flag so equal neighbours stay separate layers.
            g.push_layer(0, Layer { thickness, void_ratio, material, disturbed: k % 2 == 1 });
        }
        g
    }

    fn mixed_column() -> Grid {
        column(&[(CLAY, 0.08, 1.2), (SAND, 0.2, 0.85), (CLAY, 0.3, 1.1), (CLAY, 0.5, 0.9), (SAND, 1.0, 0.7)])
    }

    #[test]
    fn the_model_is_the_preset() {
        let mats = materials();
        let clay = CompactionModel::from_material(&mats[0]);
        assert_eq!(
            clay,
            CompactionModel {
                virgin_compression_intercept: 1.76,
                compression_slope: 0.16,
                recompression_slope: 0.06,
                min_stress_pa: 10000.0,
                min_layer_height_m: 0.005,
                void_ratio_min: 0.55,
            }
        );
        assert_eq!(clay.virgin_void_ratio(1000.0), 1.76);
        assert_eq!(load_stress(5.0, f64::INFINITY, 1e3), 5.0);
        assert!((load_stress(100.0, 0.5, 0.5) - 50.0).abs() < 1e-12);
    }

    #[test]
    fn solids_are_conserved_under_repeated_loading() {
        let mats = materials();
        let models = models(&mats);
        let mut g = mixed_column();
        let before = g.solid_volume();
        for (load, width) in [(20e3, 0.3), (50e3, 0.3), (100e3, 0.6), (50e3, 0.6), (300e3, 0.4), (1e6, 1.0)] {
            let dh = compact_cell(&mut g, 0, load, width, &models, &mats);
            assert!(dh <= 0.0);
            let after = g.solid_volume();
            assert!(((after - before) / before).abs() < 1e-14, "{load}: {before} -> {after}");
        }
        assert!(g.height(0) < mixed_column().height(0));
    }

    #[test]
    fn loose_clay_compacts_onto_the_vcl_by_hand() {
        let mats = materials();
        let models = models(&mats);
        // 0.1 m of clay at e_max = 1.2 under a uniform 100 kPa (no spread, so the stress
        // does not depend on the layer's own thickness).
        let mut g = column(&[(CLAY, 0.1, 1.2)]);
        let dh = compact_cell(&mut g, 0, 100e3, f64::INFINITY, &models, &mats);
        // clay.toml: rho_p 2720, w 0.25, e_N 1.76, lambda 0.16. Half the layer's weight
        // is on its middle: 2.72 * 9810 * 1.25 / 2.2 * 0.1 / 2 = 758.0455 Pa, so
        // sigma = 100758.0455 Pa and e = 1.76 - 0.16 ln(100.7580455) = 1.0219645.
        let half_weight = 2.72 * 9810.0 * 1.25 / 2.2 * 0.1 / 2.0;
        let e_expected = 1.76 - 0.16 * ((100e3 + half_weight) / 1000.0_f64).ln();
        assert!((e_expected - 1.0219645).abs() < 1e-7, "{e_expected}");
        let top = g.column(0)[0];
        assert!((top.void_ratio - e_expected).abs() < 1e-9, "{}", top.void_ratio);
        let dh_expected = 0.1 * (1.0 + e_expected) / 2.2 - 0.1;
        assert!((dh - dh_expected).abs() < 1e-9, "{dh} vs {dh_expected}");
        assert!(dh < -0.008, "measurable: {dh}");
    }

    #[test]
    fn a_spread_load_puts_each_layer_on_the_vcl_at_its_compacted_middle() {
        let mats = materials();
        let models = models(&mats);
        let mut g = column(&[(CLAY, 0.2, 1.2), (CLAY, 0.3, 1.19), (CLAY, 0.4, 1.18)]);
        let (load, b) = (150e3, 0.5);
        compact_cell(&mut g, 0, load, b, &models, &mats);
        let d = &mats[0].density;
        let (mut depth, mut weight) = (0.0, 0.0);
        let mut previous_e = 0.0;
        for (k, l) in g.column(0).iter().rev().enumerate() {
            let own =
                moist_unit_weight(d.particle_density_kg_m3, d.water_content, l.void_ratio) * l.thickness;
            let sigma = load * b / (b + depth + 0.5 * l.thickness) + weight + 0.5 * own;
            assert!((l.void_ratio - models[0].virgin_void_ratio(sigma)).abs() < 1e-12, "layer {k}");
            // Deeper layers feel less of the load and stay looser.
            assert!(l.void_ratio > previous_e, "layer {k}");
            previous_e = l.void_ratio;
            depth += l.thickness;
            weight += own;
        }
    }

    #[test]
    fn dense_sand_hardly_compacts() {
        let mats = materials();
        let models = models(&mats);
        // Dense sand, e = e_min = 0.5: the VCL is at 1.00 - 0.03 ln(101) = 0.862 under
        // 100 kPa, and still 1.00 - 0.03 ln(1000) = 0.793 under 1 MPa, far above it.
        let e = mats[1].void_ratio_at(1.0);
        assert_eq!(e, 0.5);
        assert!(models[1].virgin_void_ratio(1e6) > 0.79);
        let mut g = column(&[(SAND, 0.1, e)]);
        let before = g.clone();
        for load in [100e3, 1e6] {
            assert_eq!(compact_cell(&mut g, 0, load, f64::INFINITY, &models, &mats), 0.0);
        }
        assert_eq!(g, before);
        // Only the elastic response is left: kappa 0.006 from the half-layer weight,
        // 2.65 * 9810 * 1.05 / 1.5 * 0.05 = 909.87 Pa, to 100 kPa more: 1.88 mm.
        let unloaded: f64 = 2.65 * 9810.0 * 1.05 / 1.5 * 0.05;
        let bound = 0.1 * 0.006 * ((unloaded + 100e3) / unloaded).ln() / 1.5;
        let s = elastic_settlement(&g, 0, 100e3, f64::INFINITY, &models, &mats);
        assert!((s - bound).abs() < 1e-12 * bound, "{s} vs {bound}");
        assert!(s < 1.9e-3);
        // Loose clay under the same load sinks over four times as far, for good.
        let mut clay = column(&[(CLAY, 0.1, 1.2)]);
        assert!(-compact_cell(&mut clay, 0, 100e3, f64::INFINITY, &models, &mats) > 4.0 * s);
    }

    #[test]
    fn the_same_load_twice_changes_nothing_the_second_time() {
        let mats = materials();
        let models = models(&mats);
        let mut g = mixed_column();
        assert!(compact_cell(&mut g, 0, 150e3, 0.6, &models, &mats) < 0.0);
        let once = g.clone();
        assert_eq!(compact_cell(&mut g, 0, 150e3, 0.6, &models, &mats), 0.0);
        assert_eq!(g, once);
    }

    #[test]
    fn unloading_does_not_rebound() {
        let mats = materials();
        let models = models(&mats);
        let mut g = mixed_column();
        compact_cell(&mut g, 0, 200e3, 0.5, &models, &mats);
        let loaded = g.clone();
        for load in [80e3, 20e3, 200e3] {
            assert_eq!(compact_cell(&mut g, 0, load, 0.5, &models, &mats), 0.0, "{load}");
        }
        assert_eq!(g, loaded);
    }

    #[test]
    fn stress_below_the_minimum_does_nothing() {
        let mats = materials();
        let models = models(&mats);
        let mut g = column(&[(CLAY, 0.1, 1.2), (CLAY, 0.2, 1.19)]);
        let before = g.clone();
        // Clay's min_stress_pa is 10 kPa.
        for load in [9.9e3, 0.0, -5e3] {
            assert_eq!(compact_cell(&mut g, 0, load, f64::INFINITY, &models, &mats), 0.0);
        }
        assert_eq!(g, before);
    }

    #[test]
    fn huge_stress_stops_at_e_min() {
        let mats = materials();
        let models = models(&mats);
        let mut g = mixed_column();
        let before = g.solid_volume();
        let dh = compact_cell(&mut g, 0, 1e9, 0.5, &models, &mats);
        assert!(dh.is_finite() && dh < 0.0);
        for l in g.column(0) {
            let e_min = models[l.material as usize].void_ratio_min;
            assert!(l.void_ratio >= e_min && l.thickness.is_finite() && l.thickness > 0.0, "{l:?}");
        }
        // The top clay layer is pressed to exactly e_min.
        assert_eq!(g.column(0).last().unwrap().void_ratio, 0.55);
        assert!(((g.solid_volume() - before) / before).abs() < 1e-14);
        assert_eq!(compact_cell(&mut g, 0, 1e9, 0.5, &models, &mats), 0.0);
    }

    #[test]
    fn thin_layers_are_skipped() {
        let mats = materials();
        let models = models(&mats);
        // 4 mm of loose clay, under clay's min_layer_height_m of 5 mm, on 0.1 m of it.
        let mut g = column(&[(CLAY, 0.004, 1.2), (CLAY, 0.1, 1.2)]);
        assert!(compact_cell(&mut g, 0, 100e3, f64::INFINITY, &models, &mats) < 0.0);
        let col = g.column(0);
        assert_eq!((col[1].thickness, col[1].void_ratio), (0.004, 1.2));
        assert!(col[0].void_ratio < 1.1);
    }
}
