//! The compact track loader: chassis, loader arms and dozer blade as rapier3d rigid bodies
//! joined by motorised revolute joints, driven by two tracks on the deformable grid.
//!
//! Ground contact goes through rapier's implicit contact solver, so it is stable at every
//! time step from 1/240 to 1/30 s (an explicit track spring was not: its traction pumped
//! the chassis' pitch mode). Rapier sees the ground as a [`GroundPatch`], a small
//! heightfield around the chassis sampled from the grid and rebuilt only when the machine
//! leaves it or the soil under it changes (DESIGN.md: rebuilding a whole heightfield every
//! step costs too much). Soil enters the contact in three ways:
//! - sinkage: the patch lies below the soil surface by the Bekker sinkage
//!   `z = (p / (k_c / b + k_phi))^(1/n)` of the soil at each node under the track's
//!   nominal ground pressure `p = W / (2 b L)`;
//! - grip: each contact's Coulomb coefficient is the soil's Mohr-Coulomb strength over the
//!   track's pressure, `tan(phi) + c / p`, and no more than the drive's force limit over
//!   the track's load, so a cut that asks for more stalls the machine and the tracks slip;
//! - slip: the belt drives through the contact's tangent velocity (rapier's conveyor
//!   belt), reduced by the Janosi-Hanamoto slip that develops the traction the track
//!   carried in the last step, so drawbar pull grows with slip as on real soil.
//!
//! The track loads feed the compaction model. The blade's soil wrench comes from
//! [`SoilWorld::step`] at the blade body's pose, and the carving, pile and compaction
//! follow that pose; the FEE is a passive resistance (see [`Ctl::step`]).

use rapier3d_f64::parry::utils::Array2;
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
    /// Points along each track at which it loads the soil (compaction) and its sinkage
    /// and slip are read.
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
    /// Lift and pitch rates, rad/s.
    pub rates: [f64; 2],
    /// Track slip `(v_belt - v) / max(|v_belt|, |v|)`, left and right.
    pub slip: [f64; 2],
    /// Mean depth of the tracks' ground line below the soil surface, m.
    pub sinkage: f64,
    /// Tool force on the soil, world, N (FEE sign convention).
    pub blade_force: [f64; 3],
    /// The blade's pose.
    pub blade_pose: BladePose,
    /// Tractive force of the tracks along the heading, N.
    pub traction: f64,
    /// Normal load on the tracks, N.
    pub track_load: f64,
}

/// Share of `m / dt` that bounds the slope of the blade's velocity-dependent soil
/// reactions: they act explicitly on a machine held by implicit contacts, and a stiffer
/// explicit damper makes it bounce.
const REACTION_DAMPING_SHARE: f64 = 0.05;

/// Rollers per track.
const TRACK_ROLLERS: usize = 6;

/// Time over which a track's slip follows its traction, s, and the share of the grip up to
/// which the Janosi-Hanamoto slip is imposed (beyond it the contact slides by itself).
const SLIP_RELAXATION_S: f64 = 0.15;
const SLIP_RATIO_LIMIT: f64 = 0.9;

/// The ground patch: half its side beyond the tracks' reach, m, how far the chassis may
/// move from its centre before it is rebuilt, m, and the change of the soil surface under
/// it that rebuilds it, m.
const PATCH_MARGIN: f64 = 0.8;
const PATCH_RECENTRE: f64 = 0.5;
const PATCH_TOLERANCE: f64 = 0.002;

/// The ground under the machine as rapier sees it: a heightfield of `n x n` nodes around
/// `centre`, each at the soil surface minus the Bekker sinkage of its soil, with the
/// track's grip at each node.
#[derive(Debug)]
struct GroundPatch {
    collider: ColliderHandle,
    centre: [f64; 2],
    half: f64,
    spacing: f64,
    n: usize,
    /// The soil surface at each node when built, row-major from the lowest y.
    surface: Vec<f64>,
    grip: Vec<f64>,
    /// Times rebuilt.
    builds: u64,
}

impl GroundPatch {
    fn node(&self, ix: usize, iy: usize) -> [f64; 2] {
        [
            self.centre[0] - self.half + ix as f64 * self.spacing,
            self.centre[1] - self.half + iy as f64 * self.spacing,
        ]
    }

    fn nearest(&self, x: f64, y: f64) -> usize {
        let f = |v: f64, c: f64| (((v - c + self.half) / self.spacing).round().max(0.0) as usize).min(self.n - 1);
        f(y, self.centre[1]) * self.n + f(x, self.centre[0])
    }

    /// Whether the soil under the patch or the machine's place on it changed enough.
    fn stale(&self, soil: &SoilWorld, chassis: [f64; 2]) -> bool {
        if (chassis[0] - self.centre[0]).abs().max((chassis[1] - self.centre[1]).abs()) > PATCH_RECENTRE {
            return true;
        }
        // Only the soil the tracks can reach matters; the blade carves further ahead.
        let r2 = (self.half - PATCH_MARGIN + PATCH_RECENTRE).powi(2);
        (0..self.n * self.n).any(|k| {
            let [x, y] = self.node(k % self.n, k / self.n);
            (x - chassis[0]).powi(2) + (y - chassis[1]).powi(2) <= r2
                && (soil.grid.sample(x, y) - self.surface[k]).abs() > PATCH_TOLERANCE
        })
    }
}

/// Rapier's view of the two tracks: the belts' surface speeds and the soil's grip.
struct TrackHooks<'a> {
    chassis: RigidBodyHandle,
    /// Each belt's ground-relative surface velocity target, world, m/s.
    belts: [Vector; 2],
    patch: &'a GroundPatch,
}

impl PhysicsHooks for TrackHooks<'_> {
    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        let track = |h: ColliderHandle| context.colliders.get(h).map_or(0, |c| c.user_data as usize);
        let k = match track(context.collider1).max(track(context.collider2)) {
            0 => return,
            k => k - 1,
        };
        let Some(m) = context.rigid_mut() else { return };
        // The solver drives body 2's velocity relative to body 1's at the contact to the
        // tangent velocity; `belts` is the ground's relative to the track.
        let sign = if m.manifold.data.rigid_body1 == Some(self.chassis) { 1.0 } else { -1.0 };
        let n = *m.normal;
        if let Some(c) = m.solver_contacts.first() {
            *m.friction = self.patch.grip[self.patch.nearest(c.anchor1.x, c.anchor1.y)];
        }
        // Only the belt's flat run under the chassis drives; where the ground touches the
        // rounded ends (the idlers) the belt would push along a tilted plane and lift
        // the machine, which a real idler's free rolling does not.
        let v = self.belts[k] * sign;
        let t = v - n * n.dot(v);
        for c in m.solver_contacts.iter_mut() {
            c.tangent_velocity = t;
        }
    }
}

/// Janosi-Hanamoto: the fraction of the largest traction a track of length `l` develops at
/// slip `s`, `1 - K / (s l) (1 - exp(-s l / K))`.
pub fn janosi_hanamoto(s: f64, l: f64, k: f64) -> f64 {
    let x = s.abs() * l / k;
    if x < 1e-6 {
        return 0.5 * x;
    }
    1.0 - (1.0 - (-x).exp()) / x
}

/// The slip at which [`janosi_hanamoto`] reaches `ratio` (in [0, 1)), by bisection.
fn slip_for(ratio: f64, l: f64, k: f64) -> f64 {
    let r = ratio.clamp(0.0, 0.999);
    let (mut lo, mut hi) = (0.0, 1.0);
    if janosi_hanamoto(hi, l, k) <= r {
        return hi;
    }
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if janosi_hanamoto(mid, l, k) < r {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The machine.
pub struct Ctl {
    /// Its configuration.
    pub config: CtlConfig,
    world: PhysicsWorld,
    chassis: RigidBodyHandle,
    /// Lift angle of the arms and pitch of the blade, rad: the cylinders' positions.
    lift: f64,
    pitch: f64,
    /// Their rates in the last step, rad/s.
    rates: [f64; 2],
    /// The cutting edge's position in the chassis frame in the last step.
    last_edge: Option<Vector>,
    /// The ground's force along the heading and gravity's, N, in the last step: what the
    /// soil's resistance at the blade is weighed against.
    drive_force: f64,
    patch: GroundPatch,
    /// Each track's traction over its grip in the last step, which sets its slip.
    traction_ratio: [f64; 2],
    /// The last step's state.
    pub state: CtlState,
}

impl std::fmt::Debug for Ctl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ctl").field("config", &self.config).field("state", &self.state).finish()
    }
}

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
        let c = &config.chassis;
        let t = &config.tracks;
        // Start on the ground as rapier will see it: the surface minus the sinkage.
        let ground = soil.grid.sample(x, y) - Self::bekker_sinkage(&config, soil, x, y);
        let origin = Vector::new(x, y, ground + c.com_height_m);
        // The arms and blade ride on the chassis (their cylinders are position-controlled,
        // see `step`); their masses sit at their lowered places in its inertia.
        let (a, b) = (&config.arm, &config.blade);
        let arm_mid = 0.5 * (v3(a.pivot_m) + v3(a.blade_pivot_m));
        let point = |m: f64, p: Vector| Vector::new(m * (p.y * p.y + p.z * p.z), m * (p.x * p.x + p.z * p.z), m * (p.x * p.x + p.y * p.y));
        let inertia = box_inertia(c.mass_kg, c.half_extents_m) + point(a.mass_kg, arm_mid) + point(b.mass_kg, v3(a.blade_pivot_m));
        let com0 = (arm_mid * a.mass_kg + v3(a.blade_pivot_m) * b.mass_kg) / (c.mass_kg + a.mass_kg + b.mass_kg);
        let com = if std::env::var("DBG_NOCOM").is_ok() { Vector::ZERO } else { com0 };
        let chassis = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(origin, rot))
                .additional_mass_properties(MassProperties::new(com, c.mass_kg + a.mass_kg + b.mass_kg, inertia))
                // Pitch and roll follow the ground under the tracks (see `step`); rapier
                // turns the machine about z only.
                .enabled_rotations(false, false, true)
                .can_sleep(false),
        );
        // Each track rests on the ground through a row of rollers (balls as wide as the
        // track): their contacts follow the terrain's own normals, where a box's corners
        // on a heightfield's edges give tilted ones.
        for (k, ty) in [0.5 * t.gauge_m, -0.5 * t.gauge_m].into_iter().enumerate() {
            let r = 0.5 * t.width_m;
            for j in 0..TRACK_ROLLERS {
                let x = -0.5 * t.contact_length_m + r + j as f64 * (t.contact_length_m - 2.0 * r) / (TRACK_ROLLERS - 1) as f64;
                let roller = ColliderBuilder::ball(r)
                    .translation(Vector::new(x, ty, r - c.com_height_m))
                    .density(0.0)
                    .user_data(k as u128 + 1)
                    .active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS);
                world.insert_collider(roller, Some(chassis));
            }
        }
        let reach = (0.5 * t.contact_length_m).hypot(0.5 * (t.gauge_m + t.width_m));
        let spacing = soil.grid.cell_size().max(0.05);
        let n = (2.0 * (reach + PATCH_MARGIN) / spacing).ceil() as usize + 1;
        let patch = GroundPatch {
            collider: ColliderHandle::invalid(),
            centre: [x, y],
            half: 0.5 * (n - 1) as f64 * spacing,
            spacing,
            n,
            surface: vec![0.0; n * n],
            grip: vec![0.0; n * n],
            builds: 0,
        };
        let mut ctl = Self {
            config,
            world,
            chassis,
            lift: 0.0,
            pitch: 0.0,
            rates: [0.0; 2],
            last_edge: None,
            drive_force: 0.0,
            patch,
            traction_ratio: [0.0; 2],
            state: CtlState::default(),
        };
        ctl.rebuild_patch(soil);
        ctl.state = ctl.sense(soil, [0.0; 2], [0.0; 3], 0.0, 0.0);
        ctl
    }

    /// Total mass, kg.
    pub fn mass(&self) -> f64 {
        self.config.chassis.mass_kg + self.config.arm.mass_kg + self.config.blade.mass_kg
    }

    /// The tracks' nominal ground pressure `W / (2 b L)`, Pa.
    pub fn ground_pressure(&self) -> f64 {
        Self::nominal_pressure(&self.config)
    }

    fn nominal_pressure(config: &CtlConfig) -> f64 {
        let m = config.chassis.mass_kg + config.arm.mass_kg + config.blade.mass_kg;
        m * GRAVITY / (2.0 * config.tracks.width_m * config.tracks.contact_length_m)
    }

    /// The static Bekker sinkage of a track on the soil at (x, y), m, no deeper than the
    /// soil above bedrock.
    fn bekker_sinkage(config: &CtlConfig, soil: &SoilWorld, x: f64, y: f64) -> f64 {
        let Some((mat, _)) = soil.soil_at(x, y) else { return 0.0 };
        let tm = &soil.materials[mat].material.terramechanics;
        let k = tm.bekker_kc / config.tracks.width_m + tm.bekker_kphi;
        let z = (Self::nominal_pressure(config) / k).powf(1.0 / tm.bekker_n);
        let room = soil.grid.cell_at(x, y).map_or(0.0, |(ix, iy)| {
            let i = soil.grid.index(ix, iy);
            soil.grid.height(i) - soil.grid.bedrock()[i]
        });
        z.min(room)
    }

    /// The Coulomb coefficient of a track on the soil at (x, y): the soil's strength over
    /// the track's pressure, capped by the drive's force over the track's load.
    fn grip_at(&self, soil: &SoilWorld, x: f64, y: f64) -> f64 {
        let p = self.ground_pressure();
        let drive = self.config.tracks.max_drive_force_n / (0.5 * self.mass() * GRAVITY);
        let strength = soil.soil_at(x, y).map_or(drive, |(_, s)| s.friction_angle.tan() + s.cohesion / p);
        strength.min(drive)
    }

    fn rebuild_patch(&mut self, soil: &SoilWorld) {
        let p = self.world.bodies[self.chassis].translation();
        let n = self.patch.n;
        self.patch.centre = [p.x, p.y];
        let mut heights = vec![0.0; n * n];
        for iy in 0..n {
            for ix in 0..n {
                let [x, y] = self.patch.node(ix, iy);
                let k = iy * n + ix;
                self.patch.surface[k] = soil.grid.sample(x, y);
                self.patch.grip[k] = self.grip_at(soil, x, y);
                // Heightfield rows run along -y (its z axis, turned onto ours), columns
                // along x; the array is column-major.
                let row = n - 1 - iy;
                heights[row + ix * n] = self.patch.surface[k] - Self::bekker_sinkage(&self.config, soil, x, y);
            }
        }
        let side = (n - 1) as f64 * self.patch.spacing;
        let shape = SharedShape::heightfield(Array2::new(n, n, heights), Vector::new(side, 1.0, side));
        let pose = Pose::from_parts(Vector::new(p.x, p.y, 0.0), Rotation::from_rotation_x(std::f64::consts::FRAC_PI_2));
        // Reshaping the one ground collider keeps its contact pairs (and their warm starts).
        if let Some(ground) = self.world.colliders.get_mut(self.patch.collider) {
            ground.set_shape(shape);
            ground.set_position(pose);
        } else {
            let ground = ColliderBuilder::new(shape).position(pose).friction(0.0);
            self.patch.collider = self.world.insert_collider(ground, None);
        }
        self.patch.builds += 1;
    }

    /// Times the ground patch was built.
    pub fn patch_builds(&self) -> u64 {
        self.patch.builds
    }

    /// The blade pivot and the blade's rotation about the machine's y axis (lift plus
    /// pitch), in the chassis frame.
    fn blade_in_chassis(&self) -> (Vector, f64) {
        let a = &self.config.arm;
        let pivot = v3(a.pivot_m);
        let arm = v3(a.blade_pivot_m) - pivot;
        // Raising the arms turns them about +y the negative way (the front rises).
        let r = Rotation::from_rotation_y(-self.lift);
        (pivot + r * arm, -self.lift + self.pitch)
    }

    /// The blade's pose: its cutting edge, heading and face angle.
    pub fn blade_pose(&self) -> BladePose {
        let pose = *self.world.bodies[self.chassis].position();
        let (pivot, turn) = self.blade_in_chassis();
        let r = Rotation::from_rotation_y(turn);
        let edge = pose.transform_point(pivot + r * v3(self.config.blade.edge_m));
        let a = self.config.blade.angle_deg.to_radians();
        let face = pose.rotation * (r * Vector::new(-a.cos(), 0.0, a.sin()));
        let fwd = pose.rotation * Vector::X;
        let yaw = fwd.y.atan2(fwd.x);
        let horiz = -(face.x * yaw.cos() + face.y * yaw.sin());
        BladePose { edge: [edge.x, edge.y, edge.z], yaw, angle: face.z.atan2(horiz) }
    }

    /// Kinetic plus potential energy of the machine, J.
    pub fn energy(&self) -> f64 {
        let b = &self.world.bodies[self.chassis];
        let mp = b.mass_properties().local_mprops;
        let wl = (b.position().rotation * mp.principal_inertia_local_frame).inverse() * b.angvel();
        let i = mp.principal_inertia();
        let rot = 0.5 * (i.x * wl.x * wl.x + i.y * wl.y * wl.y + i.z * wl.z * wl.z);
        0.5 * b.mass() * b.linvel().length_squared() + rot + b.mass() * GRAVITY * b.center_of_mass().z
    }

    /// Lowest point of the tracks' ground line below the soil surface, m (positive when
    /// below): how far the machine has sunk into, or tunnelled through, the soil.
    pub fn deepest_track_point(&self, soil: &SoilWorld) -> f64 {
        self.track_points().map(|p| soil.grid.sample(p.x, p.y) - p.z).fold(f64::NEG_INFINITY, f64::max)
    }

    /// The points along both tracks' ground lines, world (left track first).
    fn track_points(&self) -> impl Iterator<Item = Vector> + '_ {
        let t = &self.config.tracks;
        let pose = *self.world.bodies[self.chassis].position();
        let com_h = self.config.chassis.com_height_m;
        (0..2 * t.points).map(move |j| {
            let y = if j < t.points { 0.5 * t.gauge_m } else { -0.5 * t.gauge_m };
            let xl = -0.5 * t.contact_length_m + ((j % t.points) as f64 + 0.5) * t.contact_length_m / t.points as f64;
            pose.transform_point(Vector::new(xl, y, -com_h))
        })
    }

    /// One physics step: the blade's soil wrench at its pose, the cylinders, rapier with
    /// the tracks on the ground patch, and the track loads on the soil.
    pub fn step(&mut self, soil: &mut SoilWorld, cmd: &CtlCommand) {
        let clamp = |v: f64| if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
        let dt = self.world.integration_parameters.dt;
        let mass = self.mass();
        // 1. The blade's soil wrench at its pose; the soil carves along the same pose. The
        // soil's velocity-dependent reactions may not outpace what the machine's mass stops
        // in a step.
        soil.blade.reaction_damping_limit = REACTION_DAMPING_SHARE * mass / dt / soil.blade.slices.len() as f64;
        let pose = self.blade_pose();
        let edge = v3(pose.edge);
        // The edge's velocity now: the chassis' at that point plus the cylinders' motion
        // (from the edge's travel in the chassis frame over the last step).
        let frame = *self.world.bodies[self.chassis].position();
        let local = frame.inverse_transform_point(edge);
        let arms = self.last_edge.map_or(Vector::ZERO, |last| frame.rotation * ((local - last) / dt));
        let v = self.world.bodies[self.chassis].velocity_at_point(edge) + arms;
        let w = soil.step(pose, [v.x, v.y, v.z]).wrench;
        // The FEE is the soil's passive resistance at failure: it resists the advance up to
        // that force and never pushes a machine at rest or backing up, as friction does.
        // Explicitly, that is: at most what brings the machine to rest within two steps
        // against the drive it had in the last step. The whole wrench acts in that share.
        let f = pose.forward();
        let fwd = Vector::new(f[0], f[1], 0.0);
        let full = v3(w.force).dot(fwd).max(0.0);
        let v_fwd = self.world.bodies[self.chassis].linvel().dot(fwd);
        let hold = (0.5 * mass * v_fwd / dt + self.drive_force).max(0.0);
        let share = if full > 0.0 { hold.min(full) / full } else { 0.0 };
        let share = if std::env::var("DBG_NOBLADE").is_ok() { 0.0 } else { share };
        let on_blade = -v3(w.force) * share;
        if std::env::var("DBG_W").is_ok() { eprintln!("w.force {:?} torque {:?} share {share:.3} full {full:.0} hold {hold:.0} drive {:.0} vf {v_fwd:.3}", w.force, w.torque, self.drive_force); }
        {
            let body = &mut self.world.bodies[self.chassis];
            body.reset_forces(true);
            body.add_force_at_point(on_blade, edge, true);
            body.add_torque(v3(w.torque) * share, true);
        }
        // 2. The cylinders: the commanded rate within the travel, unless the load's moment
        // about the pivot exceeds the cylinder's (its relief valve): then it stalls, or is
        // driven back by the excess.
        let chassis = *self.world.bodies[self.chassis].position();
        let axis = chassis.rotation * Vector::Y;
        let a = &self.config.arm;
        let b = &self.config.blade;
        let pivot = chassis.transform_point(v3(a.pivot_m));
        let (blade_pivot, _) = self.blade_in_chassis();
        let blade_pivot = chassis.transform_point(blade_pivot);
        let g = Vector::new(0.0, 0.0, -GRAVITY);
        // Raising turns the arms the negative way about the machine's y axis.
        let lift_load = -((edge - pivot).cross(on_blade)
            + (0.5 * (pivot + blade_pivot) - pivot).cross(g * a.mass_kg)
            + (blade_pivot - pivot).cross(g * b.mass_kg))
            .dot(axis);
        let pitch_load = (edge - blade_pivot).cross(on_blade).dot(axis);
        let cylinder = |angle: f64, command: f64, max_rate: f64, load: f64, max_load: f64, limits: [f64; 2]| {
            let mut rate = command * max_rate;
            if load.abs() > max_load && rate * load <= 0.0 {
                rate = load.signum() * max_rate * (load.abs() / max_load - 1.0).min(1.0);
            }
            let next = (angle + rate * dt).clamp(limits[0], limits[1]);
            (next, (next - angle) / dt)
        };
        let (lift, lift_rate) =
            cylinder(self.lift, clamp(cmd.lift), a.max_rate_rad_s, lift_load, a.max_torque_n_m, a.limits_rad);
        let (pitch, pitch_rate) = cylinder(
            self.pitch,
            clamp(cmd.pitch),
            b.pitch_max_rate_rad_s,
            pitch_load,
            b.pitch_max_torque_n_m,
            b.pitch_limits_rad,
        );
        (self.lift, self.pitch, self.rates) = (lift, pitch, [lift_rate, pitch_rate]);
        // 3. Tracks: the belts drive through the contacts, slowed by the slip their last
        // traction needed (Janosi-Hanamoto).
        let chassis_pos = chassis.translation;
        if self.patch.stale(soil, [chassis_pos.x, chassis_pos.y]) {
            self.rebuild_patch(soil);
        }
        self.follow_ground(soil);
        let fwd3 = chassis.rotation * Vector::X;
        let heading = Vector::new(fwd3.x, fwd3.y, 0.0).normalize_or_zero();
        let t = &self.config.tracks;
        let k_shear = self.mean_shear_modulus(soil);
        let belts = [0, 1].map(|k| {
            let belt = clamp(cmd.tracks[k]) * t.max_speed_m_s;
            let s = if std::env::var("DBG_NOSLIP").is_ok() { 0.0 } else { slip_for(self.traction_ratio[k], t.contact_length_m, k_shear) };
            // The ground moves backwards under a driven track.
            -heading * belt * (1.0 - s)
        });
        let hooks = TrackHooks { chassis: self.chassis, belts, patch: &self.patch };
        let before = self.world.bodies[self.chassis].linvel() * mass;
        self.world.step_with_events(&hooks, &());
        // 4. What the ground carried: the machine's change of momentum less gravity and the
        // blade's soil force. (Rapier's stored contact impulses are per solver substep and
        // cluster; the momentum balance is exact.) It sets the slip for the next step,
        // shared evenly between the tracks, and the load that compacts the soil.
        let ground =
            (self.world.bodies[self.chassis].linvel() * mass - before) / dt - g * mass - on_blade;
        let load = ground.z.max(0.0);
        let traction = ground.dot(heading);
        self.drive_force = ground.dot(fwd) + (g * mass).dot(fwd3) * fwd3.dot(fwd);
        let grip = self.patch.grip[self.patch.nearest(chassis_pos.x, chassis_pos.y)];
        let drive = clamp(cmd.tracks[0]) + clamp(cmd.tracks[1]);
        let ratio = if load > 0.0 { (traction * drive.signum()).max(0.0) / (grip * load) } else { 0.0 };
        // The slip follows the traction over the tracks' shear time, not within a step (a
        // lagged slip that jumps with each step's traction would chatter); past
        // SLIP_RATIO_LIMIT the contact's own Coulomb slip takes over.
        let relax = (dt / SLIP_RELAXATION_S).min(1.0);
        for r in &mut self.traction_ratio {
            *r += relax * (ratio.min(SLIP_RATIO_LIMIT) - *r);
        }
        if soil.has_compaction() && load > 0.0 && std::env::var("DBG_NOCOMPACT").is_err() {
            let p = 0.5 * load / (t.width_m * t.contact_length_m);
            let points: Vec<Vector> = self.track_points().collect();
            for q in points {
                soil.load_cell(q.x, q.y, p, t.width_m);
            }
        }
        self.last_edge = Some(local);
        let belts = [clamp(cmd.tracks[0]), clamp(cmd.tracks[1])].map(|v| v * t.max_speed_m_s);
        let slip = self.slip(belts, heading);
        self.state = self.sense(soil, slip, (-on_blade).to_array(), traction, load);
    }

    /// Sets the chassis' pitch and roll to the plane of the ground under its tracks,
    /// keeping its heading. A rigid machine rocking freely on its tracks was not stable
    /// with the blade's soil forces at its front (it pitched up until it flipped); with
    /// the attitude following the ground, rapier carries the travel, the heading and the
    /// height, and the tracks still climb mounds and slopes.
    fn follow_ground(&mut self, soil: &SoilWorld) {
        let body = &self.world.bodies[self.chassis];
        let p = body.translation();
        let fwd = body.position().rotation * Vector::X;
        let yaw = fwd.y.atan2(fwd.x);
        let (c, s) = (yaw.cos(), yaw.sin());
        // Least-squares plane z = z0 + a u + b v over points along both tracks (u forward,
        // v left of the heading).
        let t = &self.config.tracks;
        let (mut su, mut sv, mut suu, mut svv, mut suz, mut svz, mut sz, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for side in [0.5 * t.gauge_m, -0.5 * t.gauge_m] {
            for j in 0..t.points {
                let u = -0.5 * t.contact_length_m + (j as f64 + 0.5) * t.contact_length_m / t.points as f64;
                let (x, y) = (p.x + c * u - s * side, p.y + s * u + c * side);
                let z = soil.grid.sample(x, y);
                (su, sv, suu, svv, suz, svz, sz, n) = (su + u, sv + side, suu + u * u, svv + side * side, suz + u * z, svz + side * z, sz + z, n + 1.0);
            }
        }
        let (mu, mv, mz) = (su / n, sv / n, sz / n);
        let a = (suz / n - mu * mz) / (suu / n - mu * mu);
        let b = (svz / n - mv * mz) / (svv / n - mv * mv);
        let up = Vector::new(-a, -b, 1.0).normalize();
        let heading = Vector::new(c, s, 0.0);
        let forward = (heading - up * up.dot(heading)).normalize();
        let left = up.cross(forward);
        let rot = Rotation::from_mat3(&rapier3d_f64::glamx::DMat3::from_cols(forward, left, up));
        self.world.bodies[self.chassis].set_rotation(rot, true);
    }

    /// The shear deformation modulus `K` of the soil under the chassis, m.
    fn mean_shear_modulus(&self, soil: &SoilWorld) -> f64 {
        let p = self.world.bodies[self.chassis].translation();
        soil.soil_at(p.x, p.y).map_or(0.025, |(m, _)| soil.materials[m].material.terramechanics.shear_modulus_k_m)
    }

    fn slip(&self, belts: [f64; 2], heading: Vector) -> [f64; 2] {
        let n = self.config.tracks.points;
        let points: Vec<Vector> = self.track_points().collect();
        [0, 1].map(|k| {
            let v: f64 = points[k * n..(k + 1) * n]
                .iter()
                .map(|&p| self.world.bodies[self.chassis].velocity_at_point(p).dot(heading))
                .sum::<f64>()
                / n as f64;
            let scale = belts[k].abs().max(v.abs());
            if scale > 1e-3 { (belts[k] - v) / scale } else { 0.0 }
        })
    }

    fn sense(&self, soil: &SoilWorld, slip: [f64; 2], blade_force: [f64; 3], traction: f64, load: f64) -> CtlState {
        let body = &self.world.bodies[self.chassis];
        let p = body.translation();
        let rot = body.position().rotation;
        let fwd = rot * Vector::X;
        let yaw = fwd.y.atan2(fwd.x);
        let (sum, count) =
            self.track_points().fold((0.0, 0), |(s, c), q| (s + (soil.grid.sample(q.x, q.y) - q.z), c + 1));
        CtlState {
            position: [p.x, p.y, p.z],
            yaw,
            chassis_pitch: (-fwd.z).asin(),
            speed: body.linvel().dot(Vector::new(yaw.cos(), yaw.sin(), 0.0)),
            lift: self.lift,
            pitch: self.pitch,
            rates: self.rates,
            slip,
            sinkage: sum / count.max(1) as f64,
            blade_force,
            blade_pose: self.blade_pose(),
            traction,
            track_load: load,
        }
    }
}

#[cfg(test)]
mod debug_tests {
    use super::*;
    use crate::scene::Scene;

    #[test]
    fn patch_matches_grid() {
        let scene = Scene::load("ctl_default", &[]).unwrap();
        let soil = SoilWorld::new(&scene, 0, None).unwrap();
        let cfg = CtlConfig::load("ctl").unwrap();
        let mut ctl = Ctl::new(cfg, &soil, 5.0, 0.3, 0.0, 1.0 / 60.0);
        ctl.world.step();
        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (1.5, 1.2)] {
            let (x, y) = (5.0 + dx, 0.3 + dy);
            let ray = Ray::new(Vector::new(x, y, 5.0), Vector::new(0.0, 0.0, -1.0));
            let hit = ctl.world.cast_ray(&ray, 10.0, true, QueryFilter::default().exclude_rigid_body(ctl.chassis));
            let z = hit.map(|(_, t)| 5.0 - t);
            eprintln!("({x:.1},{y:.1}) grid {:.4} sink {:.4} patch {:?}", soil.grid.sample(x, y), Ctl::bekker_sinkage(&ctl.config, &soil, x, y), z);
        }
    }
}
