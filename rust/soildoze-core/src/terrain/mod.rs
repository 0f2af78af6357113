//! The deformable terrain: the height grid of layered soil columns, what changes it, and
//! the procedural generation of its initial surface.

pub mod grid;
pub mod procgen;

pub use grid::{CellRect, Grid, Layer};
