//! The point-mass carrier (`SoilDozeBlade-v0`, or a task scene without a `[vehicle]`): a
//! machine behind the blade that drives at the lane speed while its drawbar pull exceeds
//! the soil's resistance, is slowed and stalled by a cut it cannot push, and whose lift and
//! pitch cylinders follow rate commands within their travel and force limits.

use crate::config::{Scene, TaskConfig};
use crate::info::Info;
use crate::tool::blade::BladePose;
use crate::vehicle::carrier::{Carrier, Outline, Part};
use crate::world::SoilWorld;

/// Where the drawn body lies behind the edge (from, to), m, and its half width, m.
const BODY_BEHIND_M: (f64, f64) = (4.0, 1.1);
const BODY_HALF_WIDTH_M: f64 = 0.9;

/// The point-mass carrier's state and limits.
#[derive(Clone, Debug, PartialEq)]
pub struct PointMass {
    edge: [f64; 3],
    pitch: f64,
    speed: f64,
    rates: [f64; 2],
    /// The scene's face angle, rad: the pitch is taken from it.
    face_angle: f64,
    dt: f64,
    target_speed: f64,
    mass: f64,
    max_pull: f64,
    max_lift_rate: f64,
    max_lift_force: f64,
    max_pitch_rate: f64,
    pitch_limit: f64,
    max_edge_height: f64,
}

impl PointMass {
    /// At speed with its edge at `edge`, level.
    pub fn new(scene: &Scene, task: &TaskConfig, edge: [f64; 3]) -> Self {
        Self {
            edge,
            pitch: 0.0,
            speed: task.speed_m_s,
            rates: [0.0; 2],
            face_angle: scene.blade.angle_deg.to_radians(),
            dt: scene.dt_s,
            target_speed: task.speed_m_s,
            mass: task.mass_kg,
            max_pull: task.max_drawbar_pull_n,
            max_lift_rate: task.max_lift_rate_m_s,
            max_lift_force: task.max_lift_force_n,
            max_pitch_rate: task.max_pitch_rate_rad_s,
            pitch_limit: task.pitch_limit_rad,
            max_edge_height: task.max_edge_height_m,
        }
    }
}

impl Carrier for PointMass {
    fn step(&mut self, world: &mut SoilWorld, lift: f64, pitch: f64) -> [f64; 3] {
        let dt = self.dt;
        let v = [self.speed, 0.0, self.rates[0]];
        let force = world.step(self.pose(), v).wrench.force;
        // Travel: the drawbar pull against the soil's passive resistance (it never pushes
        // the carrier back), a semi-implicit step that cannot reverse it.
        let resist = force[0].max(0.0);
        let accel = (self.max_pull - resist) / self.mass;
        self.speed = (self.speed + accel * dt).clamp(0.0, self.target_speed);
        // Lift: the commanded rate, unless the soil pushes the blade up harder than the
        // cylinders hold (their relief valve); then it yields upwards.
        let mut lift_rate = lift * self.max_lift_rate;
        let push = -force[2];
        if push > self.max_lift_force && lift_rate < 0.0 {
            lift_rate = self.max_lift_rate * ((push / self.max_lift_force) - 1.0).min(1.0);
        }
        let g = &world.grid;
        let ground = g.sample(self.edge[0], self.edge[1]);
        let bedrock = g.bedrock_at(self.edge[0], self.edge[1]);
        let z = (self.edge[2] + lift_rate * dt).clamp(bedrock, ground + self.max_edge_height);
        let p = (self.pitch + pitch * self.max_pitch_rate * dt).clamp(-self.pitch_limit, self.pitch_limit);
        self.rates = [(z - self.edge[2]) / dt, (p - self.pitch) / dt];
        self.edge = [self.edge[0] + self.speed * dt, self.edge[1], z];
        self.pitch = p;
        force
    }

    fn pose(&self) -> BladePose {
        BladePose { edge: self.edge, yaw: 0.0, angle: self.face_angle + self.pitch }
    }

    fn edge(&self) -> [f64; 3] {
        self.edge
    }

    fn pitch(&self) -> f64 {
        self.pitch
    }

    fn rates(&self) -> [f64; 2] {
        self.rates
    }

    fn speed(&self) -> f64 {
        self.speed
    }

    fn mean_slip(&self) -> f64 {
        0.0
    }

    fn add_info(&self, _info: &mut Info) {}

    fn outlines(&self) -> (Vec<(Part, Outline)>, f64) {
        let [x, y, _] = self.edge;
        let (a, b) = (x - BODY_BEHIND_M.0, x - BODY_BEHIND_M.1);
        let w = BODY_HALF_WIDTH_M;
        (vec![(Part::Body, [[a, y - w], [b, y - w], [b, y + w], [a, y + w]])], 0.0)
    }

    fn clone_box(&self) -> Box<dyn Carrier> {
        Box::new(self.clone())
    }
}
