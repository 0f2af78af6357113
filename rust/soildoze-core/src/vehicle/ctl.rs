//! The compact track loader: a rigid machine (chassis, loader arms on a lift pivot, dozer
//! blade on a pitch pivot) driven by two tracks on the deformable grid.
//!
//! Every force that can stop the machine is solved implicitly, so it is stable by
//! construction at every time step from 1/240 to 1/20 s and gains no energy:
//! - travel and turning: the forward speed and yaw rate of the next step solve the
//!   momentum balance with the tracks' traction *at that speed*, and the soil's passive
//!   resistances (the blade's FEE force, the tracks' compaction resistance, a drawbar
//!   load) as set-valued friction: they stop the machine and hold it, never push it back;
//! - traction: each track develops the Janosi-Hanamoto share `1 - K/(s L) (1 - e^(-s L/K))`
//!   of its Mohr-Coulomb strength `A c + N tan(phi)` at slip `s`, and no more than its
//!   drive's force at its travel speed ([`drive_force`]: the largest force, and above the
//!   speed where that takes the track's half of the drive power, the half over the speed),
//!   so a cut that asks for more stalls the machine and the tracks slip;
//! - heave, pitch and roll are quasi-static: the chassis lies on the plane fitted to the
//!   ground under its tracks, lowered by each track's Bekker sinkage
//!   `z = (p / (k_c / b + k_phi))^(1/n)` under its own load, so it climbs mounds and slopes,
//!   sinks into soft ground and never tunnels;
//! - the lift and pitch cylinders are hydraulic: a rate command within travel limits, and
//!   a relief that yields when the load's moment exceeds the cylinder's, or, pressing the
//!   blade down, the machine's own weight about the rear of its tracks (where a real machine
//!   would lift its nose).
//!
//! The blade's soil wrench comes from [`SoilWorld::step`] at the blade's true pose and
//! velocity, and the carving, pile and particles follow that pose; the tracks' loads feed
//! the compaction model. An earlier version on rapier3d's contact solver (explicit blade
//! forces on a dynamic chassis) was not stable once the blade cut: the FEE is a stiff,
//! set-valued resistance that explicit forces cannot carry (CHANGELOG.md).

use glam::{DMat3, DVec3};

use crate::config::{CtlConfig, TrackConfig};
use crate::soil::material::TerramechanicsSection;
use crate::soil::state::GRAVITY;
use crate::tool::blade::BladePose;
use crate::world::{SoilWorld, StepReport};

/// What the driver commands, each in [-1, 1] of the actuator's range (clipped; NaN reads
/// as 0).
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
    /// Centre of mass, world, m.
    pub position: [f64; 3],
    /// Heading about z, rad.
    pub yaw: f64,
    /// Chassis pitch, rad (nose up positive).
    pub chassis_pitch: f64,
    /// Chassis roll, rad (left side up positive).
    pub chassis_roll: f64,
    /// Forward speed, m/s.
    pub speed: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Lift angle of the arms, rad.
    pub lift: f64,
    /// Blade pitch relative to the arms, rad.
    pub pitch: f64,
    /// Lift and pitch rates, rad/s.
    pub rates: [f64; 2],
    /// Track slip `(v_belt - v) / max(|v_belt|, |v|)`, left and right.
    pub slip: [f64; 2],
    /// Each track's Bekker sinkage, m.
    pub sinkage: [f64; 2],
    /// Each track's normal load, N.
    pub track_load: [f64; 2],
    /// Each track's traction along the heading, N.
    pub traction: [f64; 2],
    /// The most traction the tracks can develop now (soil strength or drive), N.
    pub traction_limit: f64,
    /// The resistance to travel: the blade's FEE force along the heading, the tracks'
    /// compaction resistance and any drawbar load, N.
    pub resistance: f64,
    /// Tool force on the soil, world, N (FEE sign convention: the blade feels its
    /// negative): the FEE's failure force while the blade advances, the share of it that
    /// holds a stalled machine.
    pub blade_force: [f64; 3],
    /// The blade's pose.
    pub blade_pose: BladePose,
}

/// The tractive-effort curve of one track's drive at travel speed `travel` (m/s), N: its
/// largest force at low speed and, above the speed where that force takes the track's half
/// of the drive power, that half over the speed (the rimpull curve of a specification
/// sheet, on the ground speed: the slip's loss is not charged to the engine).
pub fn drive_force(t: &TrackConfig, travel: f64) -> f64 {
    tractive_effort(t.max_drive_force_n, 0.5 * t.max_drive_power_w, travel)
}

/// The curve of [`drive_force`] from a track's largest force and its share of the power.
fn tractive_effort(max_force: f64, power: f64, travel: f64) -> f64 {
    max_force.min(power / travel.abs().max(1e-9))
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

/// Bekker's static sinkage of a plate `b` m wide under pressure `p` (Pa), m.
pub fn bekker_sinkage(p: f64, b: f64, t: &TerramechanicsSection) -> f64 {
    let k = t.bekker_kc / b + t.bekker_kphi;
    (p.max(0.0) / k).powf(1.0 / t.bekker_n)
}

/// Bekker's compaction resistance of a track `b` m wide sunk `z` m: the work of pressing
/// the rut per metre of travel, `b k z^(n+1) / (n+1)`, N.
pub fn compaction_resistance(z: f64, b: f64, t: &TerramechanicsSection) -> f64 {
    let k = t.bekker_kc / b + t.bekker_kphi;
    b * k * z.max(0.0).powf(t.bekker_n + 1.0) / (t.bekker_n + 1.0)
}

/// Below this belt speed a track's slip is measured against it (m/s): a stopped belt holds
/// the machine like a stiff damper instead of a step in force at rest.
const SLIP_SPEED_FLOOR: f64 = 0.05;

/// Gauss-Seidel passes between the forward-speed and yaw-rate solves.
const SOLVE_PASSES: usize = 3;

/// Time over which a track's sinkage follows its load, s: the soil under it consolidates
/// over a fraction of a second, and a sinkage that jumped with each step's blade force
/// would move the blade with it.
const SINKAGE_LAG_S: f64 = 0.2;

/// Time over which a cylinder's relief valve follows its load, s: the FEE jumps between
/// failure wedges within millimetres of depth, and a valve that answered each step's force
/// at full rate would chatter.
const RELIEF_LAG_S: f64 = 0.1;

/// Share of its weight the blade may take off the tracks (pressing down) before they
/// lose the ground; more than that lifts the machine, which yields the lift cylinder.
const BLADE_UNLOAD_SHARE: f64 = 0.9;

/// One track's soil under its points this step.
#[derive(Clone, Copy, Debug, Default)]
struct TrackSoil {
    /// Mohr-Coulomb strength of the contact `A c + N tan(phi)`, N.
    strength: f64,
    /// Largest drive force, N.
    drive: f64,
    /// The track's half of the drive power, W.
    power: f64,
    /// Janosi-Hanamoto `K`, m.
    k: f64,
    /// Belt speed, m/s.
    belt: f64,
}

impl TrackSoil {
    /// Traction along the heading at ground speed `v`, N: decreasing in `v`.
    fn traction(&self, v: f64, l: f64) -> f64 {
        let s = ((self.belt - v) / self.belt.abs().max(SLIP_SPEED_FLOOR)).clamp(-1.0, 1.0);
        s.signum() * (self.strength * janosi_hanamoto(s, l, self.k)).min(self.drive_at(v))
    }

    /// The drive's force at ground speed `v`, N ([`drive_force`]).
    fn drive_at(&self, v: f64) -> f64 {
        tractive_effort(self.drive, self.power, v)
    }
}

/// Solves `h(x) = 0` for an increasing `h` on `[lo, hi]` by bisection.
fn bisect(h: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if h(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The next velocity `x` of an implicit step `h(x) = 0` with resistances that oppose
/// motion as Coulomb friction does: `forward` only when `x > 0`, `both` either way.
/// `h` is the momentum balance without them, increasing in `x`; `reach` bounds `|x - x0|`.
fn solve_with_friction(h: impl Fn(f64) -> f64, forward: f64, both: f64, x0: f64, reach: f64) -> f64 {
    let h0 = h(0.0);
    if h0 + forward + both < 0.0 {
        bisect(|x| h(x) + forward + both, 0.0, (x0 + reach).max(0.0) + 1e-9)
    } else if h0 - both > 0.0 {
        bisect(|x| h(x) - both, (x0 - reach).min(0.0) - 1e-9, 0.0)
    } else {
        0.0
    }
}

/// The machine.
#[derive(Clone, Debug)]
pub struct Ctl {
    /// Its configuration.
    pub config: CtlConfig,
    x: f64,
    y: f64,
    yaw: f64,
    speed: f64,
    yaw_rate: f64,
    lift: f64,
    pitch: f64,
    rates: [f64; 2],
    sinkage: [f64; 2],
    loads: [f64; 2],
    /// The loads the sinkage follows (lagged by [`SINKAGE_LAG_S`]), N.
    settled_loads: [f64; 2],
    /// The lift and pitch loads the relief valves see (lagged by [`RELIEF_LAG_S`]), N m.
    relief_loads: [f64; 2],
    /// Chassis frame: centre of mass and axes (forward, left, up) as columns.
    origin: DVec3,
    axes: DMat3,
    /// The soil's force on the blade in the last step, world, N.
    on_blade: DVec3,
    /// The share of the soil's failure force that resisted in the last step.
    blade_share: f64,
    last_edge: Option<DVec3>,
    dt: f64,
    /// The last step's state.
    pub state: CtlState,
}

fn v3(a: [f64; 3]) -> DVec3 {
    DVec3::from_array(a)
}

/// The rotation by `angle` (rad) about y, with the standard library's `sin_cos`: rapier's
/// `enhanced-determinism` switches glam's own trigonometry to `libm`, whose last bits
/// differ, and the quasi-static machine's rollouts must keep theirs.
pub(crate) fn rot_y(angle: f64) -> DMat3 {
    let (s, c) = angle.sin_cos();
    DMat3::from_cols(DVec3::new(c, 0.0, -s), DVec3::Y, DVec3::new(s, 0.0, c))
}

impl Ctl {
    /// The machine at rest on the ground of `soil` with its tracks centred on (x, y),
    /// heading `yaw`, arms lowered, blade at zero pitch, stepping `dt` s.
    pub fn new(config: CtlConfig, soil: &SoilWorld, x: f64, y: f64, yaw: f64, dt: f64) -> Self {
        let mut ctl = Self {
            config,
            x,
            y,
            yaw,
            speed: 0.0,
            yaw_rate: 0.0,
            lift: 0.0,
            pitch: 0.0,
            rates: [0.0; 2],
            sinkage: [0.0; 2],
            loads: [0.0; 2],
            settled_loads: [0.0; 2],
            relief_loads: [0.0; 2],
            origin: DVec3::ZERO,
            axes: DMat3::IDENTITY,
            on_blade: DVec3::ZERO,
            blade_share: 1.0,
            last_edge: None,
            dt,
            state: CtlState::default(),
        };
        // Settle it: the loads on its ground plane, their sinkage, the plane again.
        let half = 0.5 * ctl.mass() * GRAVITY;
        ctl.settled_loads = [half; 2];
        for _ in 0..2 {
            ctl.sinkage = [0, 1].map(|k| ctl.track_sinkage(soil, k));
            ctl.place(soil);
            ctl.loads = ctl.track_loads(DVec3::ZERO);
            ctl.settled_loads = ctl.loads;
        }
        ctl.state = ctl.sense([0.0; 2], [0.0; 2], 0.0, 0.0, [0.0; 3]);
        ctl
    }

    /// Total mass, kg.
    pub fn mass(&self) -> f64 {
        self.config.chassis.mass_kg + self.config.arm.mass_kg + self.config.blade.mass_kg
    }

    /// Moment of inertia about the vertical through the tracks' centre, kg m^2.
    pub fn yaw_inertia(&self) -> f64 {
        let c = &self.config.chassis;
        let [hx, hy, _] = c.half_extents_m;
        let (a, b) = (&self.config.arm, &self.config.blade);
        let r2 = |p: DVec3| p.x * p.x + p.y * p.y;
        let arm_mid = 0.5 * (v3(a.pivot_m) + v3(a.blade_pivot_m));
        c.mass_kg * (4.0 * hx * hx + 4.0 * hy * hy) / 12.0
            + a.mass_kg * r2(arm_mid)
            + b.mass_kg * r2(v3(a.blade_pivot_m))
    }

    /// Kinetic plus potential energy of the machine, J.
    pub fn energy(&self) -> f64 {
        0.5 * self.mass() * self.speed * self.speed
            + 0.5 * self.yaw_inertia() * self.yaw_rate * self.yaw_rate
            + self.mass() * GRAVITY * self.origin.z
    }

    /// The points along track `k`'s ground line (0 left, 1 right) in the chassis' ground
    /// plane, as (forward, left) offsets from the tracks' centre, m.
    fn track_offsets(&self, k: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let t = &self.config.tracks;
        let side = if k == 0 { 0.5 * t.gauge_m } else { -0.5 * t.gauge_m };
        (0..t.points).map(move |j| {
            (-0.5 * t.contact_length_m + (j as f64 + 0.5) * t.contact_length_m / t.points as f64, side)
        })
    }

    /// World (x, y) of a (forward, left) offset from the tracks' centre.
    fn ground_xy(&self, (u, v): (f64, f64)) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.x + c * u - s * v, self.y + s * u + c * v]
    }

    /// Mean Bekker sinkage of track `k` under its current load on the soil at its points.
    fn track_sinkage(&self, soil: &SoilWorld, k: usize) -> f64 {
        let t = &self.config.tracks;
        let p = self.settled_loads[k] / (t.width_m * t.contact_length_m);
        let sum: f64 = self
            .track_offsets(k)
            .map(|o| {
                let [x, y] = self.ground_xy(o);
                soil.soil_at(x, y).map_or(0.0, |(m, _)| {
                    let z = bekker_sinkage(p, t.width_m, &soil.materials[m].material.terramechanics);
                    // No deeper than the soil above bedrock.
                    let room = soil.grid.cell_at(x, y).map_or(0.0, |(ix, iy)| {
                        let i = soil.grid.index(ix, iy);
                        soil.grid.height(i) - soil.grid.bedrock()[i]
                    });
                    z.min(room)
                })
            })
            .sum();
        sum / t.points as f64
    }

    /// Lays the chassis on the least-squares plane through its tracks' ground points (the
    /// surface less each track's sinkage), raised until no point is below the ground: a
    /// rigid track rests on the crests it spans. Keeps the heading.
    fn place(&mut self, soil: &SoilWorld) {
        let points: Vec<(f64, f64, f64)> = (0..2)
            .flat_map(|k| self.track_offsets(k).map(move |o| (k, o)))
            .map(|(k, (u, v))| {
                let [x, y] = self.ground_xy((u, v));
                (u, v, soil.grid.sample(x, y) - self.sinkage[k])
            })
            .collect();
        let n = points.len() as f64;
        let (mut su, mut sv, mut suu, mut svv, mut suz, mut svz, mut sz) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for &(u, v, z) in &points {
            (su, sv, suu, svv) = (su + u, sv + v, suu + u * u, svv + v * v);
            (suz, svz, sz) = (suz + u * z, svz + v * z, sz + z);
        }
        let (mu, mv, mz) = (su / n, sv / n, sz / n);
        let a = (suz / n - mu * mz) / (suu / n - mu * mu);
        let b = (svz / n - mv * mz) / (svv / n - mv * mv);
        let z0 = mz - a * mu - b * mv;
        let lift = points.iter().map(|&(u, v, z)| z - (z0 + a * u + b * v)).fold(0.0, f64::max);
        let (s, c) = self.yaw.sin_cos();
        // Slopes along the heading (a) and to its left (b) into a world normal.
        let heading = DVec3::new(c, s, 0.0);
        let left = DVec3::new(-s, c, 0.0);
        let up = (DVec3::Z - heading * a - left * b).normalize();
        let forward = (heading - up * up.dot(heading)).normalize();
        let left = up.cross(forward);
        self.axes = DMat3::from_cols(forward, left, up);
        // The plane's height at the tracks' centre (u = v = 0), then up to the CoM.
        let centre = DVec3::new(self.x, self.y, z0 + lift);
        self.origin = centre + up * self.config.chassis.com_height_m;
    }

    /// A point of the chassis frame in the world.
    fn to_world(&self, p: DVec3) -> DVec3 {
        self.origin + self.axes * p
    }

    /// The blade pivot and the blade's rotation about the machine's y axis (lift plus
    /// pitch), in the chassis frame.
    fn blade_in_chassis(&self) -> (DVec3, f64) {
        let a = &self.config.arm;
        let pivot = v3(a.pivot_m);
        // Raising the arms turns them about +y the negative way (the front rises).
        (pivot + rot_y(-self.lift) * (v3(a.blade_pivot_m) - pivot), -self.lift + self.pitch)
    }

    /// The cutting edge in the chassis frame.
    fn edge_in_chassis(&self) -> DVec3 {
        let (pivot, turn) = self.blade_in_chassis();
        pivot + rot_y(turn) * v3(self.config.blade.edge_m)
    }

    /// The blade's pose: its cutting edge, heading and face angle.
    pub fn blade_pose(&self) -> BladePose {
        let (_, turn) = self.blade_in_chassis();
        let edge = self.to_world(self.edge_in_chassis());
        let a = self.config.blade.angle_deg.to_radians();
        // The face's direction from the edge towards its top.
        let face = self.axes * (rot_y(turn) * DVec3::new(-a.cos(), 0.0, a.sin()));
        let (s, c) = self.yaw.sin_cos();
        let horiz = -(face.x * c + face.y * s);
        BladePose { edge: edge.to_array(), yaw: self.yaw, angle: face.z.atan2(horiz) }
    }

    /// How far the lowest track point is below the soil surface, m: the sinkage, or any
    /// tunnelling.
    pub fn deepest_track_point(&self, soil: &SoilWorld) -> f64 {
        let com = self.config.chassis.com_height_m;
        (0..2)
            .flat_map(|k| self.track_offsets(k))
            .map(|(u, v)| {
                let p = self.to_world(DVec3::new(u, v, -com));
                soil.grid.sample(p.x, p.y) - p.z
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Puts the arms at `lift` and the blade at `pitch` (rad, within their travel) at once:
    /// for setting up a run, not during one (the cylinders move at their rates).
    pub fn set_arms(&mut self, soil: &SoilWorld, lift: f64, pitch: f64) {
        let [lo, hi] = self.config.arm.limits_rad;
        let [plo, phi] = self.config.blade.pitch_limits_rad;
        self.lift = lift.clamp(lo, hi);
        self.pitch = pitch.clamp(plo, phi);
        self.rates = [0.0; 2];
        self.last_edge = None;
        self.place(soil);
        self.state = self.sense(
            self.state.slip,
            self.state.traction,
            self.state.traction_limit,
            self.state.resistance,
            [0.0; 3],
        );
    }

    /// Top-down outlines, world (x, y), m: the chassis' body between the tracks, then the
    /// left and right tracks' ground contact (for drawing).
    pub fn outlines(&self) -> [[[f64; 2]; 4]; 3] {
        let t = &self.config.tracks;
        let hx = self.config.chassis.half_extents_m[0];
        let rect = |u0: f64, u1: f64, v0: f64, v1: f64| {
            [[u0, v0], [u1, v0], [u1, v1], [u0, v1]].map(|[u, v]| self.ground_xy((u, v)))
        };
        let (l, w) = (0.5 * t.contact_length_m, 0.5 * t.width_m);
        let g = 0.5 * t.gauge_m;
        // The body drawn between the tracks, so that they show.
        [rect(-hx, hx, -(g - w), g - w), rect(-l, l, g - w, g + w), rect(-l, l, -g - w, -g + w)]
    }

    /// The step length, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// One physics step under `cmd`: cylinders, the blade's soil wrench at its pose,
    /// traction and travel, the tracks' loads on the soil.
    pub fn step(&mut self, soil: &mut SoilWorld, cmd: &CtlCommand) -> StepReport {
        self.step_with_drawbar(soil, cmd, 0.0)
    }

    /// [`Self::step`] with a drawbar load `drawbar` (N, >= 0) resisting forward travel, as
    /// in a drawbar-pull test.
    pub fn step_with_drawbar(&mut self, soil: &mut SoilWorld, cmd: &CtlCommand, drawbar: f64) -> StepReport {
        let clamp = |v: f64| if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
        let dt = self.dt;
        let mass = self.mass();
        let g = DVec3::new(0.0, 0.0, -GRAVITY);
        let t = self.config.tracks.clone();
        // 1. Cylinders, against the last step's loads.
        self.move_cylinders(soil, clamp(cmd.lift), clamp(cmd.pitch));
        // 2. The blade's soil wrench at its pose and true velocity.
        let pose = self.blade_pose();
        let edge = v3(pose.edge);
        let forward = self.axes.col(0);
        let v_edge = self.last_edge.map_or(forward * self.speed, |e| (edge - e) / dt);
        let report = soil.step(pose, v_edge.to_array());
        // The FEE is the force at which the soil fails: the most it resists with. Held
        // short of failure (the machine stalled), it resists with what holds the machine,
        // in the same direction: the share found by last step's travel solve.
        let failure = -v3(report.wrench.force);
        // 3. Track loads.
        self.loads = self.track_loads(failure * self.blade_share);
        let soils = [0, 1].map(|k| self.track_soil(soil, k, clamp(cmd.tracks[k]) * t.max_speed_m_s));
        let rolling: f64 = (0..2).map(|k| self.rolling_resistance(soil, k)).sum();
        // 4. Travel and turning, implicit (see the module docs).
        let blade_resist = (-failure.dot(forward)).max(0.0);
        let forward_resist = blade_resist + drawbar.max(0.0);
        let along = (g * mass).dot(forward);
        let (l, half_gauge) = (t.contact_length_m, 0.5 * t.gauge_m);
        let inertia = self.yaw_inertia();
        let turn_resist = (soils[0].strength + soils[1].strength) * l / 4.0;
        let cap = 2.0 * t.max_drive_force_n + along.abs() + forward_resist + rolling;
        let (v0, w0) = (self.speed, self.yaw_rate);
        let (mut v, mut w) = (v0, w0);
        for _ in 0..SOLVE_PASSES {
            let drive = |v: f64, w: f64| {
                (soils[0].traction(v - w * half_gauge, l), soils[1].traction(v + w * half_gauge, l))
            };
            v = solve_with_friction(
                |x| {
                    let (fl, fr) = drive(x, w);
                    mass * (x - v0) - dt * (fl + fr + along)
                },
                dt * forward_resist,
                dt * rolling,
                v0,
                dt * cap / mass,
            );
            w = solve_with_friction(
                |x| {
                    let (fl, fr) = drive(v, x);
                    inertia * (x - w0) - dt * (fr - fl) * half_gauge
                },
                0.0,
                dt * turn_resist,
                w0,
                dt * (2.0 * t.max_drive_force_n * half_gauge + turn_resist) / inertia,
            );
        }
        self.speed = v;
        self.yaw_rate = w;
        let traction = [soils[0].traction(v - w * half_gauge, l), soils[1].traction(v + w * half_gauge, l)];
        // What the soil resisted with: all of the failure force while the blade advances,
        // none while it backs away, and at rest what holds the machine (the blade before
        // a drawbar load).
        self.blade_share = if blade_resist <= 0.0 || v < 0.0 {
            0.0
        } else if v > 0.0 {
            1.0
        } else {
            let need = mass * v0 / dt + traction[0] + traction[1] + along;
            need.clamp(0.0, blade_resist) / blade_resist
        };
        let on_blade = failure * self.blade_share;
        // 5. Move and lay the chassis on the ground under its new loads.
        self.yaw += w * dt;
        self.x += forward.x * v * dt;
        self.y += forward.y * v * dt;
        let settle = (dt / SINKAGE_LAG_S).min(1.0);
        for k in 0..2 {
            self.settled_loads[k] += settle * (self.loads[k] - self.settled_loads[k]);
        }
        self.sinkage = [0, 1].map(|k| self.track_sinkage(soil, k));
        self.place(soil);
        // 6. The tracks' loads compact the soil under them.
        if soil.has_compaction() {
            // Each track's load over its footprint, contact length by width.
            for k in 0..2 {
                let p = self.loads[k] / (t.width_m * t.contact_length_m);
                let side = if k == 0 { 0.5 } else { -0.5 } * t.gauge_m;
                let centre = self.ground_xy((0.0, side));
                soil.load_area(centre, self.yaw, t.contact_length_m, t.width_m, p);
            }
        }
        self.on_blade = on_blade;
        self.last_edge = Some(edge);
        let slip = [0, 1].map(|k| {
            let ground = v + if k == 0 { -w } else { w } * half_gauge;
            let scale = soils[k].belt.abs().max(ground.abs());
            if scale > 1e-3 {
                (soils[k].belt - ground) / scale
            } else {
                0.0
            }
        });
        let limit = [0, 1]
            .map(|k| soils[k].strength.min(soils[k].drive_at(v + if k == 0 { -w } else { w } * half_gauge)))
            .iter()
            .sum();
        self.state = self.sense(slip, traction, limit, forward_resist + rolling, (-on_blade).to_array());
        report
    }

    /// Each track's normal load under the machine's weight and the soil's force on the
    /// blade along the ground normal, shared with the roll moment of the lateral weight, N.
    fn track_loads(&self, on_blade: DVec3) -> [f64; 2] {
        let g = DVec3::new(0.0, 0.0, -GRAVITY) * self.mass();
        let (left, up) = (self.axes.col(1), self.axes.col(2));
        let weight = (-g).dot(up);
        let normal = weight - on_blade.dot(up).clamp(-weight, BLADE_UNLOAD_SHARE * weight);
        let roll = g.dot(left) * self.config.chassis.com_height_m / self.config.tracks.gauge_m;
        [(0.5 * normal + roll).max(0.0), (0.5 * normal - roll).max(0.0)]
    }

    /// The lift and pitch cylinders: the commanded rates within their travel, unless the
    /// load's moment about the pivot exceeds what the cylinder (or, pressing down, the
    /// machine's weight) holds: then they yield at a rate that grows with the excess.
    fn move_cylinders(&mut self, soil: &SoilWorld, lift_cmd: f64, pitch_cmd: f64) {
        let dt = self.dt;
        let (a, b) = (self.config.arm.clone(), self.config.blade.clone());
        let g = DVec3::new(0.0, 0.0, -GRAVITY);
        let axis = self.axes.col(1);
        let pivot = self.to_world(v3(a.pivot_m));
        let (blade_pivot, _) = self.blade_in_chassis();
        let blade_pivot = self.to_world(blade_pivot);
        let edge_local = self.edge_in_chassis();
        let edge = self.to_world(edge_local);
        // Positive raises (turns the arms the negative way about the machine's y axis).
        let lift_load = -((edge - pivot).cross(self.on_blade)
            + (0.5 * (pivot + blade_pivot) - pivot).cross(g * a.mass_kg)
            + (blade_pivot - pivot).cross(g * b.mass_kg))
        .dot(axis);
        let pitch_load = (edge - blade_pivot).cross(self.on_blade).dot(axis);
        let lag = (dt / RELIEF_LAG_S).min(1.0);
        self.relief_loads[0] += lag * (lift_load - self.relief_loads[0]);
        self.relief_loads[1] += lag * (pitch_load - self.relief_loads[1]);
        let [lift_load, pitch_load] = self.relief_loads;
        // Pressing the blade down lifts the machine about the rear of its tracks once the
        // soil's push exceeds the weight's moment there.
        let rear = 0.5 * self.config.tracks.contact_length_m;
        let tip_force = self.mass() * GRAVITY * rear / (edge_local.x + rear).max(rear);
        let up_limit = a.max_torque_n_m.min(tip_force * (edge_local.x - a.pivot_m[0]).max(0.1));
        let cylinder =
            |angle: f64, command: f64, max_rate: f64, load: f64, limits_load: [f64; 2], travel: [f64; 2]| {
                let mut rate = command * max_rate;
                let over = if load > 0.0 { load / limits_load[1] } else { -load / limits_load[0] };
                if over > 1.0 && rate * load <= 0.0 {
                    rate = load.signum() * max_rate * (over - 1.0).min(1.0);
                }
                (angle + rate * dt).clamp(travel[0], travel[1])
            };
        let lift = cylinder(
            self.lift,
            lift_cmd,
            a.max_rate_rad_s,
            lift_load,
            [a.max_torque_n_m, up_limit],
            a.limits_rad,
        );
        let pl = b.pitch_max_torque_n_m;
        let pitch =
            cylinder(self.pitch, pitch_cmd, b.pitch_max_rate_rad_s, pitch_load, [pl, pl], b.pitch_limits_rad);
        let (old_lift, old_pitch) = (self.lift, self.pitch);
        (self.lift, self.pitch) = (lift, pitch);
        // Bedrock stops the blade: a lowering that would drive the edge into it is refused.
        let e = self.to_world(self.edge_in_chassis());
        let floor = soil.grid.bedrock_at(e.x, e.y);
        if e.z < floor && e.z < edge.z {
            (self.lift, self.pitch) = (old_lift, old_pitch);
        }
        self.rates = [(self.lift - old_lift) / dt, (self.pitch - old_pitch) / dt];
    }

    /// Track `k`'s contact: strength, drive limit, shear modulus and belt speed.
    fn track_soil(&self, soil: &SoilWorld, k: usize, belt: f64) -> TrackSoil {
        let t = &self.config.tracks;
        let (mut c, mut tan, mut kk, mut n) = (0.0, 0.0, 0.0, 0.0);
        for o in self.track_offsets(k) {
            let [x, y] = self.ground_xy(o);
            if let Some((m, s)) = soil.soil_at(x, y) {
                c += s.cohesion;
                tan += s.friction_angle.tan();
                kk += soil.materials[m].material.terramechanics.shear_modulus_k_m;
                n += 1.0;
            }
        }
        // Off the grid or on bare bedrock: a hard, frictional ground.
        let (c, tan, kk) = if n > 0.0 { (c / n, tan / n, kk / n) } else { (0.0, 0.6, 0.01) };
        TrackSoil {
            strength: t.width_m * t.contact_length_m * c + self.loads[k] * tan,
            drive: t.max_drive_force_n,
            power: 0.5 * t.max_drive_power_w,
            k: kk,
            belt,
        }
    }

    /// Track `k`'s compaction resistance at its sinkage, N.
    fn rolling_resistance(&self, soil: &SoilWorld, k: usize) -> f64 {
        let [x, y] = self.ground_xy((0.0, if k == 0 { 0.5 } else { -0.5 } * self.config.tracks.gauge_m));
        soil.soil_at(x, y).map_or(0.0, |(m, _)| {
            compaction_resistance(
                self.sinkage[k],
                self.config.tracks.width_m,
                &soil.materials[m].material.terramechanics,
            )
        })
    }

    fn sense(
        &self,
        slip: [f64; 2],
        traction: [f64; 2],
        limit: f64,
        resistance: f64,
        force: [f64; 3],
    ) -> CtlState {
        let f = self.axes.col(0);
        let l = self.axes.col(1);
        CtlState {
            position: self.origin.to_array(),
            yaw: self.yaw,
            chassis_pitch: f.z.asin(),
            chassis_roll: l.z.asin(),
            speed: self.speed,
            yaw_rate: self.yaw_rate,
            lift: self.lift,
            pitch: self.pitch,
            rates: self.rates,
            slip,
            sinkage: self.sinkage,
            track_load: self.loads,
            traction,
            traction_limit: limit,
            resistance,
            blade_force: force,
            blade_pose: self.blade_pose(),
        }
    }
}
