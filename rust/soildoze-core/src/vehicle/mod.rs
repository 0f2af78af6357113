//! The vehicle layer: what carries the blade. [`Carrier`] is the interface a task drives;
//! [`PointMass`] and [`Loader`] (grade hold over the quasi-static compact track loader
//! [`Ctl`] or the rapier3d rigid one [`RigidCtl`]) implement it. [`MachineWorld`] and [`tractive`] drive the loader alone (drawbar tests).

pub mod carrier;
pub mod ctl;
pub mod loader;
pub mod machine;
pub mod point_mass;
pub mod rigid;
pub mod tractive;

pub use carrier::{Carrier, Outline, Part};
pub use ctl::{Ctl, CtlCommand, CtlState};
pub use loader::{Loader, TrackedMachine};
pub use machine::MachineWorld;
pub use point_mass::PointMass;
pub use rigid::RigidCtl;
