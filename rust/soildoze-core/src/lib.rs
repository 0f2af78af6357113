//! SoilDoze simulation core: heightfield soil cut by the Fundamental Equation of
//! Earthmoving, a surcharge pile or soil particles, erosion and compaction, the machines
//! that carry the blade, and the grading task behind `SoilDoze-v0`. Pure Rust, no Python:
//! `cargo test` runs without an interpreter. The Python binding lives in
//! `rust/soildoze-py`, the renderer in `rust/soildoze-render`.
//!
//! Layers, each importing only those below it (`docs/design.md`):
//!
//! | layer | modules | holds |
//! |---|---|---|
//! | foundation | [`error`], [`rng`], [`assets`], [`info`] | errors, the seeded random streams, the embedded `envs/` files, named info values |
//! | config | [`config`] | plain serde structs of scenes, tasks, vehicles, particles; their validation |
//! | soil | [`soil`] | materials, soil state, the FEE |
//! | terrain | [`terrain`] | the layered height grid, profiles, erosion, compaction, procedural terrain |
//! | tool, particles | [`tool`], [`particles`] | the blade and its pile; the soil particles (both give the blade its surcharge) |
//! | world | [`world`] | the soil world of a scene, stepped in the design's order |
//! | vehicle | [`vehicle`] | the carriers of the blade: the point mass and the compact track loader |
//! | env | [`env`] | the grading task, its observation and info, the batch, the blade rig |
#![warn(missing_docs)]

pub mod assets;
pub mod config;
pub mod env;
pub mod error;
pub mod info;
pub mod particles;
pub mod rng;
pub mod soil;
pub mod terrain;
pub mod tool;
pub mod vehicle;
pub mod world;

pub use config::{OverrideValue, Scene};
pub use env::{BladeRig, GradingTask, TaskBatch};
pub use error::{SimError, SimResult};
