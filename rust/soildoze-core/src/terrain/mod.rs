//! The deformable terrain: the height grid of layered soil columns and what changes it.

pub mod compaction;
pub mod erosion;
pub mod grid;

pub use compaction::{compact_cell, elastic_settlement, CompactionModel};
pub use erosion::{Erosion, ErosionParams};
pub use grid::{CellRect, Grid, Layer};
