//! What carries the blade through a task: the [`Carrier`] trait and the shapes it reports.
//! The task gives a carrier the agent's lift and pitch commands each physics step; the
//! carrier moves the blade through the soil world and says where the blade is, how fast
//! it goes and what it feels. Implementations: [`super::PointMass`] (no tracks: speed)
//! and [`super::Loader`] (the compact track loader with grade hold, quasi-static or a
//! rapier3d rigid body).

use crate::error::{SimError, SimResult};
use crate::info::Info;
use crate::tool::blade::BladePose;
use crate::world::SoilWorld;

/// A part of a carrier's top-down outline, for drawing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// The machine's body.
    Body,
    /// A track's ground contact.
    Track,
}

/// A quadrilateral, world (x, y), m.
pub type Outline = [[f64; 2]; 4];

/// The blade's carrier in a task.
pub trait Carrier: std::fmt::Debug + Send + Sync {
    /// One physics step under `lift` and `pitch` rate commands in [-1, 1] (the task
    /// clips them): moves the blade through `world` and returns the soil's force on the
    /// tool this step (tool on soil, world, N: the FEE sign convention).
    fn step(&mut self, world: &mut SoilWorld, lift: f64, pitch: f64) -> [f64; 3];

    /// The blade's pose now.
    fn pose(&self) -> BladePose;

    /// The cutting edge's position, world, m.
    fn edge(&self) -> [f64; 3];

    /// The blade's pitch from its scene angle, rad.
    fn pitch(&self) -> f64;

    /// The edge's vertical rate (m/s) and the pitch rate (rad/s).
    fn rates(&self) -> [f64; 2];

    /// Travel speed, m/s.
    fn speed(&self) -> f64;

    /// The tracks' mean slip (0 without tracks).
    fn mean_slip(&self) -> f64;

    /// The chassis' pitch (nose up positive) and roll (left side up positive), rad: 0
    /// without a chassis.
    fn attitude(&self) -> [f64; 2] {
        [0.0; 2]
    }

    /// Adds the carrier's own state to a step's info (nothing for the point mass).
    fn add_info(&self, info: &mut Info);

    /// Top-down outlines, world (x, y), m, back to front, and the heading, rad.
    fn outlines(&self) -> (Vec<(Part, Outline)>, f64);

    /// Sets the left and right belt speed commands, fractions of the top belt speed in
    /// [-1, 1] (negative reverses; unequal speeds skid-steer, the right faster turning the
    /// machine left, +yaw), held until set again. A task starts them at its lane speed.
    /// The point mass has no belts, and a value outside [-1, 1] or not finite is refused:
    /// an error naming `belts`, the commands unchanged.
    fn set_belts(&mut self, belts: [f64; 2]) -> SimResult<()> {
        check_belts(belts)?;
        Err(SimError::invalid("belts", "a carrier with tracks", "the point-mass carrier"))
    }

    /// The belts' top speed, m/s, the speed of a belt command of 1 (0 without belts).
    fn top_belt_speed(&self) -> f64 {
        0.0
    }

    /// The belt speed commands held now (None without belts).
    fn belts(&self) -> Option<[f64; 2]> {
        None
    }

    /// Whether the carrier has rolled or pitched over (past 90 degrees): the task ends
    /// the episode. Only a rigid machine can.
    fn tipped(&self) -> bool {
        false
    }

    /// A boxed copy (the task is `Clone`).
    fn clone_box(&self) -> Box<dyn Carrier>;
}

/// `belts` if both are finite and in [-1, 1], else the error [`Carrier::set_belts`] gives.
pub fn check_belts(belts: [f64; 2]) -> SimResult<()> {
    match belts.iter().find(|b| !(-1.0..=1.0).contains(*b)) {
        Some(b) => Err(SimError::invalid("belts", "speed fractions in [-1, 1]", b)),
        None => Ok(()),
    }
}

impl Clone for Box<dyn Carrier> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}
