//! The surcharge `Q` that loads a slice's FEE wedge: the weight of loose soil lying over
//! the wedge's top in front of the slice; and what the loose soil beyond the wedge's top
//! resists the blade with as it is shoved along the ground. The blade asks for both
//! through [`Surcharge`], so it needs to know neither the pile nor the particles that
//! carry the loose soil.

use crate::soil::SceneMaterial;
use crate::tool::pile::{section_over, Pile};

/// Loose soil in front of the blade, as the FEE wedge sees it.
pub trait Surcharge {
    /// The weight per unit width, N/m, of the loose soil in front of slice `k` over the
    /// `l1` m ahead of the edge (the FEE wedge's top); 0 for `l1 <= 0`.
    fn surcharge(&self, k: usize, l1: f64) -> f64;

    /// The loose soil in front of slice `k` beyond the `l1` m over the wedge's top, which
    /// the advancing blade shoves along the ground. The default is none: soil whose
    /// resistance reaches the blade another way (the particles push on the blade through
    /// their contacts, `SoilWorld::step`) must not be counted here too.
    fn sliding(&self, _k: usize, _l1: f64) -> Sliding {
        Sliding::default()
    }
}

/// Loose soil that slides on the ground in front of a slice as the blade advances.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Sliding {
    /// The most it resists the blade's advance with, N per m of width: `mu W` of the soil
    /// beyond the wedge's top.
    pub resistance: f64,
    /// Its height against the blade, m (its resultant acts a third of the way up).
    pub height: f64,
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

    /// The pile beyond the wedge's top: its sliding friction `mu (W - Q)`, so that with
    /// `surcharge` it accounts for the pile's weight once (`tool::pile`, module docs).
    fn sliding(&self, k: usize, l1: f64) -> Sliding {
        match self.pile.section(k, self.materials, self.slice_width) {
            Some(s) => Sliding { resistance: s.sliding_resistance(l1), height: s.height },
            None => Sliding::default(),
        }
    }
}
