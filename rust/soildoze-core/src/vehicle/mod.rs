//! Vehicles: the compact track loader, the world it drives in, and its tractive tests.

pub mod ctl;
pub mod machine;
pub mod tractive;

pub use ctl::{Ctl, CtlCommand, CtlConfig, CtlState};
pub use machine::MachineWorld;
