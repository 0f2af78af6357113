//! The surcharge pile in front of a blade when the scene has no particles: per slice, the
//! solid volume of each material the blade carved. It rides with the blade, loads the FEE
//! wedge (`Q`), slides on the ground as the blade shoves it, evens out between slices,
//! spills over the top and ends, and is left on the ground when the blade lifts.
//!
//! Its cross-section in front of a slice is taken as a triangle leaning on the blade with
//! its free side at the angle of repose: a bulk section `A` stands `h = sqrt(2 A tan
//! theta)` high and reaches `b = h / tan theta` ahead.
//!
//! What pushing it costs. The pile's weight `W` in front of a slice splits in two at the
//! FEE wedge's top `L1 = d (cot rho + cot beta)` ahead of the edge:
//! - the part over the wedge's top is the wedge's surcharge `Q` ([`section_over`]); the
//!   FEE's `Q N_Q` term already carries it (it rides up the failure plane with the wedge);
//! - the rest, beyond `L1` (all of it at `d <= 0`, when there is no wedge), lies on ground
//!   that does not fail and is shoved along it: it resists with its sliding friction,
//!   `mu W_beyond` ([`PileSection::sliding_resistance`]), and the two add up to no more
//!   than the pile's weight, so nothing is counted twice.
//!
//! `mu` is tan(phi) of the loose soil at its loose void ratio ([`SceneMaterial::tan_loose_friction`]),
//! weight-averaged over the pile's materials, not tan of the angle of repose: the pile's
//! base slides in its own loose soil, so Mohr-Coulomb friction at the pile's state is the
//! shear law on that surface (the one the particles' contacts and the FEE use), while the
//! repose angle is a free-surface property that folds in cohesion and clod interlock (clay:
//! repose 40 deg, loose phi 18 deg; for sand the two are 33 and 31 deg). The base's cohesion
//! is left out (the pile slides on a surface it has already sheared), and so is the slope's
//! share of the weight: on a slope this is the flat-ground friction, never a pull.
//!
//! The blade applies it ([`crate::tool::Blade::soil_forces`]) as a dissipative friction:
//! along the blade's heading, only against forward motion (zero when the blade is still or
//! reversing), never more than `mu W_beyond`, never pulling.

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
    /// Weight-weighted mean sliding friction `mu`: tan(phi) of the loose soil.
    pub friction: f64,
    /// Height against the blade, m ([`section_shape`]).
    pub height: f64,
    /// Reach ahead of the blade, m.
    pub reach: f64,
}

impl PileSection {
    /// The weight per unit width, N/m, over the first `l1` m ahead of the edge (the FEE
    /// wedge's top): the surcharge `Q` before `s_Q`; 0 for `l1 <= 0`.
    pub fn weight_over(&self, l1: f64) -> f64 {
        if !(l1 > 0.0) || self.area <= 0.0 {
            return 0.0;
        }
        self.weight * section_over(self.height, self.reach, l1) / self.area
    }

    /// The most the pile beyond `l1` m ahead of the edge resists the blade's advance with,
    /// N per m of width: its sliding friction on the ground, `mu (W - Q)` (module docs).
    pub fn sliding_resistance(&self, l1: f64) -> f64 {
        self.friction * (self.weight - self.weight_over(l1)).max(0.0)
    }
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
        let (mut area, mut weight, mut tan, mut mu_w) = (0.0, 0.0, 0.0, 0.0);
        for (m, &s) in solids.iter().enumerate() {
            let mat = &materials[m];
            let w = s * mat.solid_unit_weight / slice_width;
            area += s * (1.0 + mat.loose_void_ratio) / slice_width;
            weight += w;
            tan += s * mat.tan_repose;
            mu_w += w * mat.tan_loose_friction;
        }
        let tan_repose = tan / total;
        let (height, reach) = section_shape(area, tan_repose);
        let friction = if weight > 0.0 { mu_w / weight } else { 0.0 };
        Some(PileSection { area, weight, tan_repose, friction, height, reach })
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
    fn the_wedges_surcharge_and_the_sliding_pile_share_the_weight_once() {
        let s = PileSection {
            area: 0.1,
            weight: 2000.0,
            tan_repose: 0.65,
            friction: 0.6,
            height: 0.0,
            reach: 0.0,
        };
        let (height, reach) = section_shape(s.area, s.tan_repose);
        let s = PileSection { height, reach, ..s };
        // No wedge: all of it slides; a wedge longer than the pile: none of it does.
        assert_eq!(s.sliding_resistance(0.0), 0.6 * 2000.0);
        assert_eq!(s.sliding_resistance(-1.0), 0.6 * 2000.0);
        assert!(s.sliding_resistance(2.0 * reach).abs() < 1e-9);
        for l1 in [0.05, 0.1, 0.3, 0.5 * reach] {
            let q = s.weight_over(l1);
            assert!(q > 0.0 && q < s.weight);
            assert!((q + s.sliding_resistance(l1) / s.friction - s.weight).abs() < 1e-9, "{l1}");
            assert!(s.sliding_resistance(l1) <= s.friction * s.weight);
        }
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
