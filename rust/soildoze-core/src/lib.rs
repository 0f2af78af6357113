//! SoilDoze simulation core: soil mechanics (the Fundamental Equation of Earthmoving and
//! soil state), soil materials, the embedded scene files and a top-down software renderer.
//! Pure Rust, no Python: `cargo test` runs without an interpreter. The Python binding lives
//! in `rust/soildoze-py`.
#![warn(missing_docs)]

pub mod assets;
pub mod batch;
pub mod error;
pub mod particles;
pub mod render;
pub mod rig;
pub mod rng;
pub mod scene;
pub mod soil;
pub mod task;
pub mod terrain;
pub mod tool;
pub mod vehicle;
pub mod world;

pub use error::{SimError, SimResult};
