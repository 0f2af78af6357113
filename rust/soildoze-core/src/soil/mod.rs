//! Soil mechanics: the FEE cutting force, soil state (void ratio, density) and materials.

pub mod fee;
pub mod material;
pub mod state;
pub mod table;

pub use fee::{fee, FailureWedge, FeeHeuristics, FeeInput, FeeOutput, ForceFilter, SingularFallback};
pub use material::{SoilMaterial, SoilProperties};
pub use table::PiecewiseLinear;
