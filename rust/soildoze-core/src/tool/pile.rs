//! The surcharge pile in front of a blade when the scene has no particles: per slice, the
//! solid volume of each material the blade carved. It rides with the blade, loads the FEE
//! wedge (`Q`), evens out between slices, spills over the top and ends, and is left on the
//! ground when the blade lifts.
//!
//! Its cross-section in front of a slice is taken as a triangle leaning on the blade with
//! its free side at the angle of repose: a bulk section `A` stands `h = sqrt(2 A tan
//! theta)` high and reaches `b = h / tan theta` ahead.

use crate::soil::SceneMaterial;

/// The pile's cross-section in front of one slice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PileSection {
    /// Bulk (loose) section, m^2.
    pub area: f64,
    /// Weight per unit width, N/m.
    pub weight: f64,
    /// Solid-weighted mean tan(angle of repose).
    pub tan_repose: f64,
    /// Height against the blade, m ([`section_shape`]).
    pub height: f64,
    /// Reach ahead of the blade, m.
    pub reach: f64,
}

/// Per-slice, per-material solid volumes, m^3.
#[derive(Clone, Debug, PartialEq)]
pub struct Pile {
    n_materials: usize,
    solids: Vec<f64>,
}

impl Pile {
    /// An empty pile for `slices` slices and `n_materials` materials.
    pub fn new(slices: usize, n_materials: usize) -> Self {
        Self { n_materials, solids: vec![0.0; slices * n_materials] }
    }

    /// Number of slices.
    pub fn slices(&self) -> usize {
        self.solids.len() / self.n_materials.max(1)
    }

    /// Solid volume of `material` in `slice`, m^3.
    pub fn solid(&self, slice: usize, material: usize) -> f64 {
        self.solids[slice * self.n_materials + material]
    }

    /// The per-material solids of `slice`.
    pub fn slice_solids(&self, slice: usize) -> &[f64] {
        &self.solids[slice * self.n_materials..(slice + 1) * self.n_materials]
    }

    /// Adds `solid` m^3 of `material` to `slice`.
    pub fn add(&mut self, slice: usize, material: usize, solid: f64) {
        self.solids[slice * self.n_materials + material] += solid;
    }

    /// Total solid volume of `slice`, m^3.
    pub fn slice_total(&self, slice: usize) -> f64 {
        self.slice_solids(slice).iter().sum()
    }

    /// The section in front of `slice` (of width `slice_width` m) with the materials'
    /// loose void ratios, weights and repose; `None` when the slice holds no soil.
    pub fn section(
        &self,
        slice: usize,
        materials: &[SceneMaterial],
        slice_width: f64,
    ) -> Option<PileSection> {
        let solids = self.slice_solids(slice);
        let total: f64 = solids.iter().sum();
        if total <= 0.0 {
            return None;
        }
        let (mut area, mut weight, mut tan) = (0.0, 0.0, 0.0);
        for (m, &s) in solids.iter().enumerate() {
            let mat = &materials[m];
            area += s * (1.0 + mat.loose_void_ratio) / slice_width;
            weight += s * mat.solid_unit_weight / slice_width;
            tan += s * mat.tan_repose;
        }
        let tan_repose = tan / total;
        let (height, reach) = section_shape(area, tan_repose);
        Some(PileSection { area, weight, tan_repose, height, reach })
    }

    /// Total solid volume of the pile, m^3 (its share of the soil ledger).
    pub fn total(&self) -> f64 {
        self.solids.iter().sum()
    }

    /// Removes the fraction `f` in [0, 1] of `slice`'s soil, every material alike, and
    /// hands each removed (material, solid) to `take`. Removing everything (f >= 1) zeroes
    /// the slice exactly, so no round-off residue is left behind.
    pub fn take_fraction(&mut self, slice: usize, f: f64, mut take: impl FnMut(usize, f64)) {
        let f = f.clamp(0.0, 1.0);
        for m in 0..self.n_materials {
            let i = slice * self.n_materials + m;
            let amount = if f >= 1.0 { self.solids[i] } else { self.solids[i] * f };
            if amount > 0.0 {
                self.solids[i] -= amount;
                if f >= 1.0 {
                    self.solids[i] = 0.0;
                }
                take(m, amount);
            }
        }
    }

    /// Moves the fraction `f` of slice `from`'s soil into slice `to`.
    pub fn transfer(&mut self, from: usize, to: usize, f: f64) {
        let n = self.n_materials;
        let f = f.clamp(0.0, 1.0);
        for m in 0..n {
            let amount = self.solids[from * n + m] * f;
            self.solids[from * n + m] -= amount;
            self.solids[to * n + m] += amount;
        }
    }

    /// Empties every slice.
    pub fn clear(&mut self) {
        self.solids.fill(0.0);
    }
}

/// Height `h` and reach `b` of a triangular pile of bulk section `area` (m^2) with free
/// slope `tan_repose`.
pub fn section_shape(area: f64, tan_repose: f64) -> (f64, f64) {
    let h = (2.0 * area.max(0.0) * tan_repose).sqrt();
    (h, h / tan_repose)
}

/// The part of a triangular pile's section (`h`, `b`) that lies over `[0, l1]` ahead of
/// the blade: `h l - l^2 h / (2 b)` for `l = min(l1, b)`, m^2.
pub fn section_over(h: f64, b: f64, l1: f64) -> f64 {
    if b <= 0.0 {
        return 0.0;
    }
    let l = l1.clamp(0.0, b);
    h * l - l * l * h / (2.0 * b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractions_and_transfers_conserve_solids() {
        let mut p = Pile::new(3, 2);
        p.add(0, 0, 1.0);
        p.add(0, 1, 0.5);
        p.add(2, 1, 0.25);
        let total = p.total();
        p.transfer(0, 1, 0.3);
        let mut taken = 0.0;
        p.take_fraction(1, 0.5, |_, s| taken += s);
        assert!((p.total() + taken - total).abs() < 1e-15);
        p.take_fraction(2, 1.0, |_, s| taken += s);
        assert_eq!(p.slice_total(2), 0.0);
        assert!((p.total() + taken - total).abs() < 1e-15);
    }

    #[test]
    fn triangle_section_geometry() {
        let tan = 30f64.to_radians().tan();
        let (h, b) = section_shape(0.1, tan);
        assert!((0.5 * h * b - 0.1).abs() < 1e-12);
        assert!((section_over(h, b, 10.0) - 0.1).abs() < 1e-12);
        assert!(section_over(h, b, 0.0) == 0.0);
        let half = section_over(h, b, b / 2.0);
        assert!((half - 0.75 * 0.1).abs() < 1e-12);
    }
}
