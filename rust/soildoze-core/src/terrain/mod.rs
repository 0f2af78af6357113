//! The deformable terrain: the height grid of layered soil columns and what changes it.

pub mod grid;

pub use grid::{CellRect, Grid, Layer};
