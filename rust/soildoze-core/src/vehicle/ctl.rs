//! The compact track loader: chassis, loader arms and dozer blade as rapier3d rigid bodies
//! joined by motorised revolute joints, driven by two tracks on the deformable grid.
//!
//! Rapier integrates the multibody; nothing here collides through rapier. The tracks'
//! forces come from the grid directly (DESIGN.md: rebuilding a rapier heightfield every
//! step costs too much): each track is sampled at points along its length; a point below
//! the surface carries a Bekker pressure-sinkage load, and its traction follows
//! Janosi-Hanamoto, limited by the soil's Mohr-Coulomb strength. The blade's soil wrench
//! comes from [`SoilWorld::step`] at the blade body's pose, and the carving, pile and
//! compaction follow that pose.
//!
//! Stability at every time step from 1/240 to 1/30 s: an explicit contact spring stiffer
//! than `m / dt^2` would gain energy, so each track point's stiffness is the soil's up to
//! the stable `0.25 m_share / dt^2` and its damping up to `0.5 m_share / dt` (a softer
//! contact at large dt, never an unstable one); the joints are rapier's implicit
//! constraints with motors of bounded force, like hydraulic cylinders.

use rapier3d_f64::prelude::*;
use serde::Deserialize;

use crate::assets;
use crate::error::{SimError, SimResult};
use crate::soil::state::GRAVITY;
use crate::tool::blade::BladePose;
use crate::world::SoilWorld;

/// `[chassis]` of a vehicle file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChassisConfig {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Half extents (x, y, z) of the inertia box, m.
    pub half_extents_m: [f64; 3],
    /// Centre of mass above the tracks' ground line, m.
    pub com_height_m: f64,
}

/// `[tracks]` of a vehicle file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackConfig {
    /// Track width `b`, m.
    pub width_m: f64,
    /// Length on the ground, m.
    pub contact_length_m: f64,
    /// Distance between the tracks' centre lines, m.
    pub gauge_m: f64,
    /// Sample points per track.
    pub points: usize,
    /// Top belt speed, m/s.
    pub max_speed_m_s: f64,
    /// Largest drive force per track, N.
    pub max_drive_force_n: f64,
}

/// `[arm]` of a vehicle file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Pivot on the chassis (chassis frame), m.
    pub pivot_m: [f64; 3],
    /// Blade pivot with the arm lowered (chassis frame), m.
    pub blade_pivot_m: [f64; 3],
    /// Lift angle limits, rad (positive raises the blade).
    pub limits_rad: [f64; 2],
    /// Largest lift rate, rad/s.
    pub max_rate_rad_s: f64,
    /// Largest lift torque, N m.
    pub max_torque_n_m: f64,
}

/// `[blade]` of a vehicle file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleBladeConfig {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Width, m.
    pub width_m: f64,
    /// Face length, m.
    pub height_m: f64,
    /// Plate thickness, m.
    pub thickness_m: f64,
    /// Cutting edge in the blade frame (origin at the blade pivot), m.
    pub edge_m: [f64; 3],
    /// Face angle from the horizontal at zero pitch, degrees.
    pub angle_deg: f64,
    /// Pitch limits, rad (positive tips the top forward).
    pub pitch_limits_rad: [f64; 2],
    /// Largest pitch rate, rad/s.
    pub pitch_max_rate_rad_s: f64,
    /// Largest pitch torque, N m.
    pub pitch_max_torque_n_m: f64,
}

/// A vehicle file (`envs/vehicles/*.toml`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CtlConfig {
    /// Name.
    pub name: String,
    /// Chassis.
    pub chassis: ChassisConfig,
    /// Tracks.
    pub tracks: TrackConfig,
    /// Loader arms.
    pub arm: ArmConfig,
    /// Blade.
    pub blade: VehicleBladeConfig,
}

impl CtlConfig {
    /// An embedded vehicle by name (`ctl`) or a path to a vehicle TOML file.
    pub fn load(name_or_path: &str) -> SimResult<Self> {
        let (text, source) = match assets::get(&format!("vehicles/{name_or_path}.toml")) {
            Some(t) => (t.to_owned(), format!("envs/vehicles/{name_or_path}.toml")),
            None => (
                std::fs::read_to_string(name_or_path)
                    .map_err(|e| SimError::Io { path: name_or_path.to_owned(), message: e.to_string() })?,
                name_or_path.to_owned(),
            ),
        };
        let cfg: CtlConfig = toml::from_str(&text).map_err(|e| SimError::Scene {
            source_name: source.clone(),
            field: crate::error::toml_location(&text, &e),
            message: e.message().to_owned(),
        })?;
        cfg.validate(&source)?;
        Ok(cfg)
    }

    fn validate(&self, source: &str) -> SimResult<()> {
        let err = |field: &str, v: f64| SimError::Scene {
            source_name: source.to_owned(),
            field: field.to_owned(),
            message: format!("expected a finite value > 0, got {v}"),
        };
        for (f, v) in [
            ("chassis.mass_kg", self.chassis.mass_kg),
            ("chassis.com_height_m", self.chassis.com_height_m),
            ("tracks.width_m", self.tracks.width_m),
            ("tracks.contact_length_m", self.tracks.contact_length_m),
            ("tracks.gauge_m", self.tracks.gauge_m),
            ("tracks.max_speed_m_s", self.tracks.max_speed_m_s),
            ("tracks.max_drive_force_n", self.tracks.max_drive_force_n),
            ("arm.mass_kg", self.arm.mass_kg),
            ("arm.max_rate_rad_s", self.arm.max_rate_rad_s),
            ("arm.max_torque_n_m", self.arm.max_torque_n_m),
            ("blade.mass_kg", self.blade.mass_kg),
            ("blade.width_m", self.blade.width_m),
            ("blade.height_m", self.blade.height_m),
            ("blade.pitch_max_rate_rad_s", self.blade.pitch_max_rate_rad_s),
            ("blade.pitch_max_torque_n_m", self.blade.pitch_max_torque_n_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(err(f, v));
            }
        }
        if !(2..=64).contains(&self.tracks.points) {
            return Err(SimError::Scene {
                source_name: source.to_owned(),
                field: "tracks.points".into(),
                message: format!("expected 2 to 64 points, got {}", self.tracks.points),
            });
        }
        Ok(())
    }
}

/// What the driver commands, each in [-1, 1] of the actuator's range.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct CtlCommand {
    /// Left and right belt speeds, fractions of the top speed.
    pub tracks: [f64; 2],
    /// Lift rate, fraction of the largest (positive raises).
    pub lift: f64,
    /// Pitch rate, fraction of the largest (positive tips the top forward).
    pub pitch: f64,
}

/// What the machine senses and did in the last step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct CtlState {
    /// Chassis position (CoM), m.
    pub position: [f64; 3],
    /// Heading about z, rad.
    pub yaw: f64,
    /// Chassis pitch about its y axis, rad (nose down positive).
    pub chassis_pitch: f64,
    /// Forward speed of the chassis, m/s.
    pub speed: f64,
    /// Lift angle of the arms, rad.
    pub lift: f64,
    /// Blade pitch relative to the arms, rad.
    pub pitch: f64,
    /// Track slip `(v_belt - v) / max(|v_belt|, |v|)`, left and right.
    pub slip: [f64; 2],
    /// Mean sinkage of the track points in contact, m.
    pub sinkage: f64,
    /// Tool force on the soil, world, N (FEE sign convention).
    pub blade_force: [f64; 3],
    /// The blade's pose.
    pub blade_pose: BladePose,
    /// Total tractive force of the tracks along the heading, N.
    pub traction: f64,
}

/// The machine.
pub struct Ctl {
    /// Its configuration.
    pub config: CtlConfig,
    world: PhysicsWorld,
    chassis: RigidBodyHandle,
    arm: RigidBodyHandle,
    blade: RigidBodyHandle,
    lift_joint: ImpulseJointHandle,
    pitch_joint: ImpulseJointHandle,
    /// The last step's state.
    pub state: CtlState,
}

impl std::fmt::Debug for Ctl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ctl").field("config", &self.config).field("state", &self.state).finish()
    }
}

/// Damping of the joint motors (rapier's acceleration-based model): large, so the motor
/// holds its commanded rate within a step like a hydraulic valve does, until its force
/// limit (the relief pressure) is reached.
const MOTOR_DAMPING: f64 = 1.0e4;

/// Rapier substeps per physics step (see [`Ctl::step`]).
const SUBSTEPS: usize = 4;

fn v3(a: [f64; 3]) -> Vector {
    Vector::new(a[0], a[1], a[2])
}

fn box_inertia(m: f64, h: [f64; 3]) -> Vector {
    let (x, y, z) = ((2.0 * h[0]).powi(2), (2.0 * h[1]).powi(2), (2.0 * h[2]).powi(2));
    Vector::new(m * (y + z) / 12.0, m * (x + z) / 12.0, m * (x + y) / 12.0)
}

impl Ctl {
    /// The machine resting on the ground of `soil` with its chassis centre over (x, y),
    /// heading `yaw`, arms lowered, blade at zero pitch.
    pub fn new(config: CtlConfig, soil: &SoilWorld, x: f64, y: f64, yaw: f64, dt: f64) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -GRAVITY);
        world.integration_parameters.dt = dt;
        let rot = Rotation::from_rotation_z(yaw);
        let ground = soil.grid.sample(x, y);
        let c = &config.chassis;
        let origin = Vector::new(x, y, ground + c.com_height_m);
        let at = |local: [f64; 3]| origin + rot * v3(local);
        let chassis = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(origin, rot))
                .additional_mass_properties(MassProperties::new(Vector::ZERO, c.mass_kg, box_inertia(c.mass_kg, c.half_extents_m)))
                .can_sleep(false),
        );
        let a = &config.arm;
        let arm_vec = v3(a.blade_pivot_m) - v3(a.pivot_m);
        let arm_half = 0.5 * arm_vec;
        let arm_len = arm_vec.length();
        let arm = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(at(a.pivot_m) + rot * arm_half, rot))
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    a.mass_kg,
                    box_inertia(a.mass_kg, [0.5 * arm_len, 0.8, 0.1]),
                ))
                .can_sleep(false),
        );
        let b = &config.blade;
        let blade = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(at(a.blade_pivot_m), rot))
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    b.mass_kg,
                    box_inertia(b.mass_kg, [0.15, 0.5 * b.width_m, 0.5 * b.height_m]),
                ))
                .can_sleep(false),
        );
        // Both joints turn about the machine's y axis; the lift angle is positive up, i.e.
        // a negative rotation about +y (the front of the arm rises).
        let lift = RevoluteJointBuilder::new(Vector::Y)
            .local_anchor1(v3(a.pivot_m))
            .local_anchor2(-arm_half)
            .limits([-a.limits_rad[1], -a.limits_rad[0]])
            .motor_velocity(0.0, MOTOR_DAMPING)
            .motor_max_force(a.max_torque_n_m)
            .contacts_enabled(false);
        let lift_joint = world.insert_impulse_joint(chassis, arm, lift);
        let pitch = RevoluteJointBuilder::new(Vector::Y)
            .local_anchor1(arm_half)
            .local_anchor2(Vector::ZERO)
            .limits(b.pitch_limits_rad)
            .motor_velocity(0.0, MOTOR_DAMPING)
            .motor_max_force(b.pitch_max_torque_n_m)
            .contacts_enabled(false);
        let pitch_joint = world.insert_impulse_joint(arm, blade, pitch);
        let mut ctl = Self { config, world, chassis, arm, blade, lift_joint, pitch_joint, state: CtlState::default() };
        ctl.state = ctl.sense([0.0; 2], 0.0, [0.0; 3], 0.0);
        ctl
    }

    /// Total mass, kg.
    pub fn mass(&self) -> f64 {
        self.config.chassis.mass_kg + self.config.arm.mass_kg + self.config.blade.mass_kg
    }

    /// The blade's pose: its cutting edge, heading and face angle.
    pub fn blade_pose(&self) -> BladePose {
        let body = &self.world.bodies[self.blade];
        let p = body.position();
        let edge = p.transform_point(v3(self.config.blade.edge_m));
        let a = self.config.blade.angle_deg.to_radians();
        let face = p.rotation * Vector::new(-a.cos(), 0.0, a.sin());
        let fwd = self.world.bodies[self.chassis].position().rotation * Vector::X;
        let yaw = fwd.y.atan2(fwd.x);
        let horiz = -(face.x * yaw.cos() + face.y * yaw.sin());
        BladePose { edge: [edge.x, edge.y, edge.z], yaw, angle: face.z.atan2(horiz) }
    }

    fn body_velocity_at(&self, h: RigidBodyHandle, p: Vector) -> Vector {
        self.world.bodies[h].velocity_at_point(p)
    }

    /// Kinetic plus potential energy of the three bodies, J.
    pub fn energy(&self) -> f64 {
        [self.chassis, self.arm, self.blade]
            .iter()
            .map(|&h| {
                let b = &self.world.bodies[h];
                let m = b.mass();
                let v = b.linvel();
                let w = b.angvel();
                // Rotational energy in the principal frame: 0.5 sum I_i w_i^2.
                let mp = b.mass_properties().local_mprops;
                let wl = (b.position().rotation * mp.principal_inertia_local_frame).inverse() * w;
                let i = mp.principal_inertia();
                let rot = 0.5 * (i.x * wl.x * wl.x + i.y * wl.y * wl.y + i.z * wl.z * wl.z);
                0.5 * m * v.length_squared() + rot + m * GRAVITY * b.center_of_mass().z
            })
            .sum()
    }

    /// Largest distance between the two anchors of a joint, m: how far the joints drift.
    pub fn joint_drift(&self) -> f64 {
        [self.lift_joint, self.pitch_joint]
            .iter()
            .map(|&j| {
                let joint = self.world.impulse_joints.get(j).expect("the machine's own joint");
                let p1 = self.world.bodies[joint.body1()].position().transform_point(joint.data.local_frame1.translation);
                let p2 = self.world.bodies[joint.body2()].position().transform_point(joint.data.local_frame2.translation);
                (p1 - p2).length()
            })
            .fold(0.0, f64::max)
    }

    /// One physics step: actuators, track forces, the blade's soil wrench, rapier, and the
    /// soil's carving and compaction at the blade's pose.
    pub fn step(&mut self, soil: &mut SoilWorld, cmd: &CtlCommand) {
        let clamp = |v: f64| if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
        let dt = self.world.integration_parameters.dt;
        // 1. Actuators: velocity targets with bounded force, the joints' limits as travel.
        let lift_rate = clamp(cmd.lift) * self.config.arm.max_rate_rad_s;
        let pitch_rate = clamp(cmd.pitch) * self.config.blade.pitch_max_rate_rad_s;
        if let Some(j) = self.world.impulse_joints.get_mut(self.lift_joint, true) {
            j.data.set_motor_velocity(JointAxis::AngX, -lift_rate, MOTOR_DAMPING);
        }
        if let Some(j) = self.world.impulse_joints.get_mut(self.pitch_joint, true) {
            j.data.set_motor_velocity(JointAxis::AngX, pitch_rate, MOTOR_DAMPING);
        }
        // 2. The blade's soil wrench at its pose; the soil carves along the same pose. The
        // soil's velocity-dependent reactions may not outpace what the machine's mass stops
        // in a step (module docs).
        soil.blade.reaction_damping_limit = 0.5 * self.mass() / dt / soil.blade.slices.len() as f64;
        let pose = self.blade_pose();
        let edge = v3(pose.edge);
        let v = self.body_velocity_at(self.blade, edge);
        let mut w = soil.step(pose, [v.x, v.y, v.z]).wrench;
        // The FEE is the soil's passive resistance at failure: it resists the blade's
        // advance up to that force, and never pushes a blade at rest (as friction never
        // does). So it is at most what stops the blade's advance within the step, which
        // also keeps the explicit coupling stable; backing up turns it round.
        let f = pose.forward();
        let v_fwd = v.x * f[0] + v.y * f[1];
        let magnitude = v3(w.force).length();
        if std::env::var("NOBLADE").is_ok() { w.force = [0.0; 3]; w.torque = [0.0; 3]; }
        if magnitude > 0.0 {
            let k = (0.5 * self.mass() / dt * v_fwd / magnitude).clamp(-1.0, 1.0);
            w.force = w.force.map(|c| c * k);
            w.torque = w.torque.map(|c| c * k);
        }
        // 3-4. Tracks and rapier, in substeps: the track contact is explicit, and its
        // stable stiffness grows with the square of the substep rate.
        let belts = [clamp(cmd.tracks[0]), clamp(cmd.tracks[1])].map(|v| v * self.config.tracks.max_speed_m_s);
        let sub_dt = dt / SUBSTEPS as f64;
        self.world.integration_parameters.dt = sub_dt;
        let (mut slip, mut sinkage, mut traction) = ([0.0; 2], 0.0, 0.0);
        for k in 0..SUBSTEPS {
            for h in [self.chassis, self.arm, self.blade] {
                self.world.bodies[h].reset_forces(true);
            }
            (slip, sinkage, traction) = self.track_forces(soil, belts, sub_dt, k + 1 == SUBSTEPS);
            let blade = &mut self.world.bodies[self.blade];
            blade.add_force(-v3(w.force), true);
            // The wrench's torque is about the edge; move it to the centre of mass.
            let r = edge - blade.center_of_mass();
            blade.add_torque(v3(w.torque) + r.cross(-v3(w.force)), true);
            self.world.step();
        }
        self.world.integration_parameters.dt = dt;
        self.state = self.sense(slip, sinkage, w.force, traction);
    }

    /// Applies the track points' forces to the chassis; returns slips, mean sinkage and
    /// total traction.
    fn track_forces(&mut self, soil: &mut SoilWorld, belts: [f64; 2], dt: f64, compact: bool) -> ([f64; 2], f64, f64) {
        let t = self.config.tracks.clone();
        let com_h = self.config.chassis.com_height_m;
        let n = t.points;
        let area = t.width_m * t.contact_length_m / n as f64;
        // The chassis carries the whole machine on its tracks.
        let m_share = self.mass() / (2 * n) as f64;
        let (k_max, c_max) = (0.25 * m_share / (dt * dt), 0.5 * m_share / dt);
        let pose = *self.world.bodies[self.chassis].position();
        let fwd = pose.rotation * Vector::X;
        let lat = pose.rotation * Vector::Y;
        let heading = Vector::new(fwd.x, fwd.y, 0.0).normalize_or_zero();
        let side = Vector::new(lat.x, lat.y, 0.0).normalize_or_zero();
        let mut forces = Vec::with_capacity(2 * n);
        let (mut slip, mut sink_sum, mut sink_n, mut traction) = ([0.0; 2], 0.0, 0, 0.0);
        for (k, &belt) in belts.iter().enumerate() {
            let y = if k == 0 { 0.5 * t.gauge_m } else { -0.5 * t.gauge_m };
            let mut v_ground_sum = 0.0;
            let mut track = Vec::with_capacity(n);
            for j in 0..n {
                let xl = -0.5 * t.contact_length_m + (j as f64 + 0.5) * t.contact_length_m / n as f64;
                let p = pose.transform_point(Vector::new(xl, y, -com_h));
                let ground = soil.grid.sample(p.x, p.y);
                let v = self.body_velocity_at(self.chassis, p);
                v_ground_sum += v.dot(heading);
                let depth = ground - p.z;
                if depth <= 0.0 {
                    continue;
                }
                let Some((mat, props)) = soil.soil_at(p.x, p.y) else { continue };
                let tm = &soil.materials[mat].material.terramechanics;
                // Bekker stiffness at this sinkage, as a secant, within the stable bound.
                let bekker = area * (tm.bekker_kc / t.width_m + tm.bekker_kphi) * depth.powf(tm.bekker_n);
                let normal = (bekker.min(k_max * depth) - c_max.min(2.0 * (bekker / depth * m_share).sqrt()) * v.z).max(0.0);
                // Janosi-Hanamoto: shear displacement grows from the track's front.
                let from_front = 0.5 * t.contact_length_m - xl;
                let v_slip = belt - v.dot(heading);
                let j_disp = v_slip * from_front / belt.abs().max(0.2);
                let strength = props.cohesion * area + normal * props.friction_angle.tan();
                // Friction never exceeds what stops the sliding within one step: a slope
                // steeper than c_max in velocity would make the explicit step unstable.
                let f_long = (strength * (1.0 - (-j_disp.abs() / tm.shear_modulus_k_m).exp())).min(c_max * v_slip.abs())
                    * j_disp.signum();
                let v_lat = v.dot(side);
                let f_lat = -(strength * (v_lat / 0.05).tanh().abs()).min(c_max * v_lat.abs()) * v_lat.signum();
                track.push((p, normal, f_long, f_lat));
                sink_sum += depth;
                sink_n += 1;
                // The soil compacts once per physics step, under the last substep's load.
                if compact && soil.has_compaction() && normal > 0.0 {
                    soil.load_cell(p.x, p.y, normal / area, t.width_m);
                }
            }
            // The drive cannot push harder than its motor: scale the belt's traction.
            let total: f64 = track.iter().map(|e| e.2).sum();
            let scale = if total.abs() > t.max_drive_force_n { t.max_drive_force_n / total.abs() } else { 1.0 };
            let v_ground = v_ground_sum / n as f64;
            slip[k] = if belt.abs().max(v_ground.abs()) > 1e-3 { (belt - v_ground) / belt.abs().max(v_ground.abs()) } else { 0.0 };
            for (p, normal, f_long, f_lat) in track {
                traction += f_long * scale;
                forces.push((p, Vector::Z * normal + heading * (f_long * scale) + side * f_lat));
            }
        }
        let body = &mut self.world.bodies[self.chassis];
        for (p, f) in forces {
            body.add_force_at_point(f, p, true);
        }
        (slip, if sink_n > 0 { sink_sum / sink_n as f64 } else { 0.0 }, traction)
    }

    fn sense(&self, slip: [f64; 2], sinkage: f64, blade_force: [f64; 3], traction: f64) -> CtlState {
        let body = &self.world.bodies[self.chassis];
        let p = body.translation();
        let rot = body.position().rotation;
        let fwd = rot * Vector::X;
        let yaw = fwd.y.atan2(fwd.x);
        let rel = |a: RigidBodyHandle, b: RigidBodyHandle| {
            let r = self.world.bodies[a].position().rotation.inverse() * self.world.bodies[b].position().rotation;
            2.0 * r.y.atan2(r.w)
        };
        CtlState {
            position: [p.x, p.y, p.z],
            yaw,
            chassis_pitch: (-fwd.z).asin(),
            speed: body.linvel().dot(Vector::new(yaw.cos(), yaw.sin(), 0.0)),
            lift: -rel(self.chassis, self.arm),
            pitch: rel(self.arm, self.blade),
            slip,
            sinkage,
            blade_force,
            blade_pose: self.blade_pose(),
            traction,
        }
    }
}
