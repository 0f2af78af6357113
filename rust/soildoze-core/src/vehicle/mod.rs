//! Vehicles: the compact track loader and the world it drives in.

pub mod ctl;
pub mod machine;

pub use ctl::{Ctl, CtlCommand, CtlConfig, CtlState};
pub use machine::MachineWorld;
