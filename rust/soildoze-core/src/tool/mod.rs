//! Tools that cut the soil: the flat blade, its slices and its surcharge pile.

pub mod blade;
pub mod pile;
pub mod surcharge;

pub use blade::{Blade, BladePose, BladeWrench, SliceState};
pub use pile::{Pile, PileSection};
pub use surcharge::{PileSurcharge, Sliding, Surcharge};
