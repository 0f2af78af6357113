//! The blade rig: the seed's simplified blade environment. A kinematic blade, commanded
//! by depth, horizontal speed and face angle, cuts the soil of a scene; the rig records
//! the time series of what a soil experiment measures.

use crate::error::{SimError, SimResult};
use crate::scene::Scene;
use crate::tool::blade::BladePose;
use crate::world::{Ledger, SoilWorld};

/// The command of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigCommand {
    /// Depth of the cutting edge below the ground at the start, m.
    pub depth: f64,
    /// Horizontal speed along +x, m/s.
    pub speed: f64,
    /// Duration, s.
    pub duration: f64,
    /// Face angle from the horizontal, rad (the scene's when `None`).
    pub blade_angle: Option<f64>,
}

/// Time series of one run, one entry per physics step (after the step).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct RigSeries {
    /// Time, s.
    pub t: Vec<f64>,
    /// Cutting edge x, m.
    pub x: Vec<f64>,
    /// Cutting edge z, m.
    pub z: Vec<f64>,
    /// Tool force on the soil along travel, whole blade, N (FEE sign convention).
    pub fx: Vec<f64>,
    /// Tool force on the soil, up, whole blade, N.
    pub fz: Vec<f64>,
    /// Mean cut depth `d` over the slices, m (<= 0 out of contact).
    pub depth: Vec<f64>,
    /// Total surcharge on the wedges, `sum Q_k w_k`, N.
    pub surcharge: Vec<f64>,
    /// Mean fitted surface angle `alpha`, rad.
    pub alpha: Vec<f64>,
    /// Mean blade angle to the surface `rho`, rad.
    pub rho: Vec<f64>,
    /// Mean failure angle `beta*` of the slices in contact, rad (0 if none).
    pub beta: Vec<f64>,
    /// True where any slice used the singular fallback.
    pub singular: Vec<bool>,
    /// Solids in the pile, m^3.
    pub pile_solid: Vec<f64>,
    /// Solids carved this step, m^3.
    pub carved: Vec<f64>,
    /// Particles alive (0 without particles).
    pub particles: Vec<f64>,
}

/// The blade rig over a soil world.
#[derive(Clone, Debug)]
pub struct BladeRig {
    /// The world it cuts.
    pub world: SoilWorld,
    seed: u64,
    base_dir: Option<std::path::PathBuf>,
}

impl BladeRig {
    /// A rig for `scene` with terrain from `seed`.
    pub fn new(scene: &Scene, seed: u64, base_dir: Option<std::path::PathBuf>) -> SimResult<Self> {
        Ok(Self { world: SoilWorld::new(scene, seed, base_dir.as_deref())?, seed, base_dir })
    }

    /// Rebuilds the world from the scene and seed (fresh terrain).
    pub fn reset(&mut self) -> SimResult<()> {
        self.world = SoilWorld::new(&self.world.scene, self.seed, self.base_dir.as_deref())?;
        Ok(())
    }

    /// Where runs start: the edge's (x, y) and the ground height there.
    pub fn start(&self) -> [f64; 3] {
        let s = &self.world.scene;
        let x = s.blade.start_x_m;
        let y = s.grid.origin_m[1] + 0.5 * s.grid.width_m;
        // The ground the blade meets: the surface just ahead of the edge.
        let ahead = self.world.blade.sampling.profile.start;
        [x, y, self.world.grid.sample(x + ahead, y)]
    }

    /// Runs one constant-depth, constant-speed cut from the start, then lifts the blade
    /// (its pile is left on the ground). Returns the series and the ledger before and
    /// after.
    pub fn run(&mut self, cmd: &RigCommand) -> SimResult<(RigSeries, Ledger, Ledger)> {
        let check = |name: &str, ok: bool, expected: &str, got: f64| {
            if ok {
                Ok(())
            } else {
                Err(SimError::invalid(name, expected, got))
            }
        };
        let blade_h = self.world.blade.height;
        check(
            "depth",
            cmd.depth.is_finite() && cmd.depth >= -1.0 && cmd.depth <= blade_h,
            &format!("a depth in [-1, blade height {blade_h}] m"),
            cmd.depth,
        )?;
        check(
            "speed",
            cmd.speed.is_finite() && cmd.speed.abs() <= 10.0,
            "a speed in [-10, 10] m/s",
            cmd.speed,
        )?;
        check(
            "duration",
            cmd.duration.is_finite() && cmd.duration > 0.0 && cmd.duration <= 3600.0,
            "a duration in (0, 3600] s",
            cmd.duration,
        )?;
        let angle = match cmd.blade_angle {
            Some(a) => {
                check("blade_angle", a.is_finite() && a > 0.35 && a < 2.8, "an angle in (0.35, 2.8) rad", a)?;
                a
            }
            None => self.world.scene.blade.angle_deg.to_radians(),
        };
        let dt = self.world.scene.dt_s;
        let steps = (cmd.duration / dt).round().max(1.0) as usize;
        let [x0, y0, ground] = self.start();
        let z = ground - cmd.depth;
        self.world.reset_blade();
        let before = self.world.ledger();
        let mut s = RigSeries::default();
        let n = self.world.blade.slices.len() as f64;
        let w_s = self.world.blade.slice_width();
        let mut pose = BladePose { edge: [x0, y0, z], yaw: 0.0, angle };
        for i in 0..steps {
            let t = (i + 1) as f64 * dt;
            pose.edge[0] = x0 + cmd.speed * t;
            let report = self.world.step(pose, [cmd.speed, 0.0, 0.0]);
            let slices = &self.world.blade.slices;
            let contact: Vec<_> = slices.iter().filter(|k| k.diag.depth > 0.0).collect();
            s.t.push(t);
            s.x.push(pose.edge[0]);
            s.z.push(pose.edge[2]);
            s.fx.push(report.wrench.force[0]);
            s.fz.push(report.wrench.force[2]);
            s.depth.push(slices.iter().map(|k| k.diag.depth).sum::<f64>() / n);
            s.surcharge.push(slices.iter().map(|k| k.diag.surcharge * w_s).sum());
            s.alpha.push(slices.iter().map(|k| k.diag.alpha).sum::<f64>() / n);
            s.rho.push(slices.iter().map(|k| k.diag.rho).sum::<f64>() / n);
            s.beta.push(if contact.is_empty() {
                0.0
            } else {
                contact.iter().map(|k| k.diag.beta).sum::<f64>() / contact.len() as f64
            });
            s.singular.push(slices.iter().any(|k| k.diag.singular));
            s.pile_solid.push(self.world.pile.total());
            s.carved.push(report.carved);
            s.particles.push(self.world.particles.as_ref().map_or(0, |p| p.len()) as f64);
        }
        self.world.release_pile(&pose);
        let after = self.world.ledger();
        Ok((s, before, after))
    }
}
