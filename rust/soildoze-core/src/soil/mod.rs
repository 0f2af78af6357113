//! Soil mechanics: the FEE cutting force, soil state (void ratio, density) and materials.

pub mod fee;
pub mod material;
pub mod scene_material;
pub mod state;
pub mod table;

pub use fee::{fee, FailureWedge, FeeHeuristics, FeeInput, FeeOutput, ForceFilter, SingularFallback};
pub use material::{SoilMaterial, SoilProperties};
pub use scene_material::SceneMaterial;
pub use table::PiecewiseLinear;
