//! The compact track loader as a task's carrier: belts at the lane speed (or as set, for
//! tasks that steer), and grade hold, as on a dozer's machine-control system. The lift command moves a target elevation for
//! the edge (at up to the task's lift rate, no higher than its edge height above the
//! ground), and the arms servo the edge onto it at up to their full rate, whatever the
//! chassis does over the ground. Pitch commands pass to the tilt cylinders within the
//! task's rate. The grade hold is the same over either machine: the quasi-static [`Ctl`]
//! (the default) or the rapier3d rigid body [`RigidCtl`] (`[vehicle] dynamics = "rigid"`).

use crate::config::{CtlConfig, TaskConfig};
use crate::error::SimResult;
use crate::info::Info;
use crate::tool::blade::BladePose;
use crate::vehicle::carrier::{check_belts, Carrier, Outline, Part};
use crate::vehicle::ctl::{Ctl, CtlCommand, CtlState};
use crate::vehicle::rigid::RigidCtl;
use crate::world::SoilWorld;

/// A compact track loader the grade hold can drive: its geometry, state and one step.
pub trait TrackedMachine: Clone + std::fmt::Debug + Send + Sync + 'static {
    /// Whether it can roll or pitch over (and so reports `info["tipped"]`).
    const CAN_TIP: bool;
    /// The machine at rest on `world` with its tracks centred on (x, y), heading `yaw`.
    fn build(config: CtlConfig, world: &SoilWorld, x: f64, y: f64, yaw: f64, dt: f64) -> Self;
    /// Its configuration.
    fn config(&self) -> &CtlConfig;
    /// The last step's state.
    fn state(&self) -> &CtlState;
    /// The blade's pose now.
    fn blade_pose(&self) -> BladePose;
    /// Puts the arms at `lift` and the blade at `pitch` at once (setting up a run).
    fn set_arms(&mut self, world: &SoilWorld, lift: f64, pitch: f64);
    /// One physics step under `cmd`.
    fn drive(&mut self, world: &mut SoilWorld, cmd: &CtlCommand);
    /// Top-down outlines: body, left track, right track.
    fn outlines(&self) -> [[[f64; 2]; 4]; 3];
    /// Whether it has rolled or pitched past 90 degrees.
    fn tipped(&self) -> bool;
}

impl TrackedMachine for Ctl {
    const CAN_TIP: bool = false;
    fn build(config: CtlConfig, world: &SoilWorld, x: f64, y: f64, yaw: f64, dt: f64) -> Self {
        Ctl::new(config, world, x, y, yaw, dt)
    }
    fn config(&self) -> &CtlConfig {
        &self.config
    }
    fn state(&self) -> &CtlState {
        &self.state
    }
    fn blade_pose(&self) -> BladePose {
        Ctl::blade_pose(self)
    }
    fn set_arms(&mut self, world: &SoilWorld, lift: f64, pitch: f64) {
        Ctl::set_arms(self, world, lift, pitch);
    }
    fn drive(&mut self, world: &mut SoilWorld, cmd: &CtlCommand) {
        self.step(world, cmd);
    }
    fn outlines(&self) -> [[[f64; 2]; 4]; 3] {
        Ctl::outlines(self)
    }
    fn tipped(&self) -> bool {
        false
    }
}

impl TrackedMachine for RigidCtl {
    const CAN_TIP: bool = true;
    fn build(config: CtlConfig, world: &SoilWorld, x: f64, y: f64, yaw: f64, dt: f64) -> Self {
        RigidCtl::new(config, world, x, y, yaw, dt)
    }
    fn config(&self) -> &CtlConfig {
        &self.config
    }
    fn state(&self) -> &CtlState {
        &self.state
    }
    fn blade_pose(&self) -> BladePose {
        RigidCtl::blade_pose(self)
    }
    fn set_arms(&mut self, world: &SoilWorld, lift: f64, pitch: f64) {
        RigidCtl::set_arms(self, world, lift, pitch);
    }
    fn drive(&mut self, world: &mut SoilWorld, cmd: &CtlCommand) {
        self.step(world, cmd);
    }
    fn outlines(&self) -> [[[f64; 2]; 4]; 3] {
        RigidCtl::outlines(self)
    }
    fn tipped(&self) -> bool {
        RigidCtl::tipped(self)
    }
}

/// How far the grade-hold target may lead the edge, m.
const HOLD_SLACK_M: f64 = 0.05;

/// The loader and its grade-hold state, over the quasi-static machine by default.
#[derive(Clone, Debug)]
pub struct Loader<M: TrackedMachine = Ctl> {
    ctl: Box<M>,
    /// The grade-hold target: the edge's elevation, m.
    hold_z: f64,
    /// Left and right belt commands, fractions of the top belt speed.
    belts: [f64; 2],
    /// Arm reach from its pivot to the blade pivot, m.
    reach: f64,
    /// The edge's largest vertical rate from the arms, m/s.
    edge_rate: f64,
    /// Pitch command scale: the task's pitch rate over the cylinders'.
    pitch_scale: f64,
    max_lift_rate: f64,
    max_edge_height: f64,
    dt: f64,
}

impl<M: TrackedMachine> Loader<M> {
    /// The machine of `config` heading +x at rest, its blade's edge at `edge_x` and
    /// `task.start_edge_height_m` above the ground there.
    pub fn new(config: CtlConfig, task: &TaskConfig, world: &SoilWorld, edge_x: f64, dt: f64) -> Self {
        Self::new_at(config, task, world, [edge_x, 0.0], dt)
    }

    /// [`Self::new`] with the edge's centre at world `edge` (x, y).
    pub fn new_at(config: CtlConfig, task: &TaskConfig, world: &SoilWorld, edge: [f64; 2], dt: f64) -> Self {
        let ctl: M = place(config, world, edge, task.start_edge_height_m, dt);
        let (p, q) = (ctl.config().arm.pivot_m, ctl.config().arm.blade_pivot_m);
        let reach = (q[0] - p[0]).hypot(q[2] - p[2]);
        Self {
            hold_z: ctl.state().blade_pose.edge[2],
            belts: [task.speed_m_s / ctl.config().tracks.max_speed_m_s; 2],
            reach,
            edge_rate: ctl.config().arm.max_rate_rad_s * reach,
            pitch_scale: (task.max_pitch_rate_rad_s / ctl.config().blade.pitch_max_rate_rad_s).min(1.0),
            max_lift_rate: task.max_lift_rate_m_s,
            max_edge_height: task.max_edge_height_m,
            dt,
            ctl: Box::new(ctl),
        }
    }

    /// The machine.
    pub fn ctl(&self) -> &M {
        &self.ctl
    }
}

/// The machine heading +x with its blade's edge centred at `edge` (x, y) and `height` m
/// above the ground there, at rest.
fn place<M: TrackedMachine>(cfg: CtlConfig, world: &SoilWorld, edge: [f64; 2], height: f64, dt: f64) -> M {
    let [edge_x, y] = edge;
    let above = |c: &M| {
        let e = c.blade_pose().edge;
        e[2] - world.grid.sample(e[0], e[1]) - height
    };
    let mut x = edge_x;
    let mut ctl = M::build(cfg.clone(), world, x, y, 0.0, dt);
    // The edge's reach and height both change with the lift angle: alternate a bisection
    // of the angle for the height with a shift of the machine for the reach.
    for _ in 0..4 {
        x -= ctl.blade_pose().edge[0] - edge_x;
        let lift = ctl.state().lift;
        ctl = M::build(cfg.clone(), world, x, y, 0.0, dt);
        ctl.set_arms(world, lift, 0.0);
        let [lo, hi] = ctl.config().arm.limits_rad;
        let (mut a, mut b) = (lo, hi);
        for _ in 0..50 {
            let mid = 0.5 * (a + b);
            ctl.set_arms(world, mid, 0.0);
            if above(&ctl) < 0.0 {
                a = mid;
            } else {
                b = mid;
            }
        }
        ctl.set_arms(world, 0.5 * (a + b), 0.0);
    }
    ctl
}

impl<M: TrackedMachine> Carrier for Loader<M> {
    fn step(&mut self, world: &mut SoilWorld, lift: f64, pitch: f64) -> [f64; 3] {
        let dt = self.dt;
        let e = self.ctl.blade_pose().edge;
        let g = &world.grid;
        let floor = g.bedrock_at(e[0], e[1]);
        let top = g.sample(e[0], e[1]) + self.max_edge_height;
        self.hold_z = (self.hold_z + lift * self.max_lift_rate * dt).clamp(floor, top.max(floor));
        let lift = ((self.hold_z - e[2]) / (self.edge_rate * dt)).clamp(-1.0, 1.0);
        let cmd = CtlCommand { tracks: self.belts, lift, pitch: pitch * self.pitch_scale };
        self.ctl.drive(world, &cmd);
        // No wind-up: where the arms cannot follow (their stops, a relief valve), the
        // target stays within reach of the edge.
        let z = self.ctl.blade_pose().edge[2];
        self.hold_z = self.hold_z.clamp(z - HOLD_SLACK_M, z + HOLD_SLACK_M);
        self.ctl.state().blade_force
    }

    fn pose(&self) -> BladePose {
        self.ctl.blade_pose()
    }

    fn edge(&self) -> [f64; 3] {
        self.ctl.state().blade_pose.edge
    }

    fn pitch(&self) -> f64 {
        self.ctl.state().pitch
    }

    fn rates(&self) -> [f64; 2] {
        // The edge's vertical speed from the arms' rate over their reach.
        [self.ctl.state().rates[0] * self.reach, self.ctl.state().rates[1]]
    }

    fn speed(&self) -> f64 {
        self.ctl.state().speed
    }

    fn mean_slip(&self) -> f64 {
        0.5 * (self.ctl.state().slip[0] + self.ctl.state().slip[1])
    }

    fn attitude(&self) -> [f64; 2] {
        let c = self.ctl.state();
        [c.chassis_pitch, c.chassis_roll]
    }

    fn add_info(&self, info: &mut Info) {
        let c = self.ctl.state();
        info.floats("chassis_position_m", &c.position);
        info.floats("chassis_yaw_pitch_roll_rad", &[c.yaw, c.chassis_pitch, c.chassis_roll]);
        info.float("arm_lift_rad", c.lift);
        info.floats("track_slip", &c.slip);
        info.floats("track_sinkage_m", &c.sinkage);
        info.floats("track_load_n", &c.track_load);
        info.floats("track_traction_n", &c.traction);
        info.float("traction_limit_n", c.traction_limit);
        if M::CAN_TIP {
            info.flag("tipped", self.ctl.tipped());
        }
    }

    fn outlines(&self) -> (Vec<(Part, Outline)>, f64) {
        // The tracks first, the body over them.
        let [body, left, right] = self.ctl.outlines();
        (vec![(Part::Track, left), (Part::Track, right), (Part::Body, body)], self.ctl.state().yaw)
    }

    fn tipped(&self) -> bool {
        self.ctl.tipped()
    }

    fn set_belts(&mut self, belts: [f64; 2]) -> SimResult<()> {
        check_belts(belts)?;
        self.belts = belts;
        Ok(())
    }

    fn belts(&self) -> Option<[f64; 2]> {
        Some(self.belts)
    }

    fn top_belt_speed(&self) -> f64 {
        self.ctl.config().tracks.max_speed_m_s
    }

    fn clone_box(&self) -> Box<dyn Carrier> {
        Box::new(self.clone())
    }
}
