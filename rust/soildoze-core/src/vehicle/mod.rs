//! The vehicle layer: what carries the blade. [`Carrier`] is the interface a task drives;
//! [`PointMass`] and [`Loader`] (the compact track loader [`Ctl`] with grade hold)
//! implement it. [`MachineWorld`] and [`tractive`] drive the loader alone (drawbar tests).

pub mod carrier;
pub mod ctl;
pub mod loader;
pub mod machine;
pub mod point_mass;
pub mod tractive;

pub use carrier::{Carrier, Outline, Part};
pub use ctl::{Ctl, CtlCommand, CtlState};
pub use loader::Loader;
pub use machine::MachineWorld;
pub use point_mass::PointMass;
