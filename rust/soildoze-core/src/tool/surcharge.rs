//! The surcharge `Q` that loads a slice's FEE wedge: the weight of loose soil lying over
//! the wedge's top in front of the slice. The blade asks for it through [`Surcharge`], so
//! it needs to know neither the pile nor the particles that carry the loose soil.

use crate::soil::SceneMaterial;
use crate::tool::pile::{section_over, Pile};

/// Loose soil in front of the blade, as the FEE wedge sees it.
pub trait Surcharge {
    /// The weight per unit width, N/m, of the loose soil in front of slice `k` over the
    /// `l1` m ahead of the edge (the FEE wedge's top); 0 for `l1 <= 0`.
    fn surcharge(&self, k: usize, l1: f64) -> f64;
}

/// The pile of a world as a [`Surcharge`]: its section in front of each slice.
#[derive(Clone, Copy, Debug)]
pub struct PileSurcharge<'a> {
    /// The pile.
    pub pile: &'a Pile,
    /// The scene's materials, which give the pile's bulk and weight.
    pub materials: &'a [SceneMaterial],
    /// Slice width, m.
    pub slice_width: f64,
}

impl Surcharge for PileSurcharge<'_> {
    fn surcharge(&self, k: usize, l1: f64) -> f64 {
        if l1 <= 0.0 {
            return 0.0;
        }
        match self.pile.section(k, self.materials, self.slice_width) {
            Some(s) => s.weight * section_over(s.height, s.reach, l1) / s.area,
            None => 0.0,
        }
    }
}
