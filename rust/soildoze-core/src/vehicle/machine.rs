//! A scene with a machine: the soil world and the compact track loader stepped together.

use crate::config::CtlConfig;
use crate::config::Scene;
use crate::error::{SimError, SimResult};
use crate::vehicle::ctl::{Ctl, CtlCommand};
use crate::world::{SoilWorld, StepReport};

/// The soil world and its machine.
#[derive(Clone, Debug)]
pub struct MachineWorld {
    /// The soil.
    pub soil: SoilWorld,
    /// The machine.
    pub ctl: Ctl,
}

impl MachineWorld {
    /// Builds a scene that has a `[vehicle]`, with terrain from `seed`.
    pub fn new(scene: &Scene, seed: u64, base_dir: Option<&std::path::Path>) -> SimResult<Self> {
        let soil = SoilWorld::new(scene, seed, base_dir)?;
        Self::on(scene, soil)
    }

    /// The scene's machine on an already built soil world.
    pub fn on(scene: &Scene, soil: SoilWorld) -> SimResult<Self> {
        let v = scene.vehicle.as_ref().ok_or_else(|| SimError::Scene {
            source_name: scene.name.clone(),
            field: "vehicle".into(),
            message: "expected a [vehicle] table for a machine scene, got none".into(),
        })?;
        let cfg = CtlConfig::load(&v.model)?;
        let ctl = Ctl::new(cfg, &soil, v.start_x_m, v.start_y_m, v.yaw_deg.to_radians(), scene.dt_s);
        Ok(Self { soil, ctl })
    }

    /// One physics step under `cmd`.
    pub fn step(&mut self, cmd: &CtlCommand) -> StepReport {
        self.ctl.step(&mut self.soil, cmd)
    }
}
