//! The grading task of `SoilDoze-v0`: a blade carried along a lane of procedural terrain
//! at a commanded speed, its height and pitch under the agent's control, so that the lane
//! ends at the target grade.
//!
//! The carrier is the scene's machine: with a `[vehicle]` table, the compact track loader
//! of [`crate::vehicle::ctl`] (tracks, slip, sinkage, arms and blade on their cylinders,
//! the blade's height following the chassis over the ground); without one, a point-mass
//! machine behind the blade, which drives at the lane speed while its drawbar pull exceeds
//! the soil's resistance, is slowed and stalled by a cut it cannot push, and whose lift
//! and pitch cylinders follow rate commands within their travel and force limits. Both
//! are hydraulic-like (no teleporting) and stall in a cut they cannot push. The blade's
//! soil physics are the full [`SoilWorld`] of the scene.

use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::error::{SimError, SimResult};
use crate::scene::Scene;
use crate::terrain::grid::sum_map;
use crate::tool::blade::BladePose;
use crate::vehicle::{Ctl, CtlCommand, CtlConfig};
use crate::world::{Ledger, SoilWorld};

/// `[task]` of a scene: the grading lane, the carrier and the reward.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Height of the target grade, m (a level plane).
    pub target_height_m: f64,
    /// Lane: where the blade starts and where the episode ends (edge x), m.
    pub lane_start_x_m: f64,
    /// Lane end (edge x), m.
    pub lane_end_x_m: f64,
    /// Commanded travel speed, m/s.
    pub speed_m_s: f64,
    /// Physics steps per env step.
    pub frame_skip: usize,
    /// Carrier mass, kg (a 4-tonne compact track loader).
    pub mass_kg: f64,
    /// Largest drawbar pull, N (about 0.75 of its weight on firm soil).
    pub max_drawbar_pull_n: f64,
    /// Largest lift rate of the cutting edge, m/s.
    pub max_lift_rate_m_s: f64,
    /// Largest pitch rate, rad/s.
    pub max_pitch_rate_rad_s: f64,
    /// Pitch travel about the scene's face angle, rad.
    pub pitch_limit_rad: f64,
    /// Largest force the lift cylinders hold against the soil's push, N.
    pub max_lift_force_n: f64,
    /// Highest edge above the ground at the start, m.
    pub max_edge_height_m: f64,
    /// Start: edge height above the ground, m.
    pub start_edge_height_m: f64,
    /// A step whose speed is below this share of the commanded one stalls.
    pub stall_speed_fraction: f64,
    /// Env steps of stall in a row that end the episode.
    pub stall_steps: usize,
    /// Reward per step of stall.
    pub stall_penalty: f64,
    /// Reward per unit squared action (effort).
    pub effort_penalty: f64,
    /// Observation: height map cells ahead of the edge and across, and their spacing, m.
    pub map_ahead: usize,
    /// Cells across.
    pub map_across: usize,
    /// Spacing along travel, m.
    pub map_spacing_m: f64,
    /// How far behind the edge the map starts, m.
    pub map_behind_m: f64,
    /// Presets (or material files) from which each episode draws, by its seed, the soil
    /// of every stratum; empty keeps the scene's strata. An override may give the list
    /// as one comma-separated string (`random_soils="sand,clay"`).
    #[serde(default)]
    pub random_soils: Vec<String>,
}

/// How far the machine's grade-hold target may lead the edge, m.
const HOLD_SLACK_M: f64 = 0.05;

/// Length of the proprioception vector (see [`GradingTask::observe`]).
pub const PROPRIO_LEN: usize = 10;

/// Elevations in the observation are clipped to +- this, m.
pub const MAP_CLIP_M: f64 = 2.0;

/// The reward of one env step, by term.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Reward {
    /// Reduction of the volume error to the target grade over the lane, as a share of the
    /// episode's initial error.
    pub progress: f64,
    /// Stall penalty (<= 0).
    pub stall: f64,
    /// Actuator effort penalty (<= 0).
    pub effort: f64,
}

impl Reward {
    /// The sum of the terms.
    pub fn total(&self) -> f64 {
        self.progress + self.stall + self.effort
    }
}

/// What an env step reports beside the observation.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StepInfo {
    /// The reward by term.
    pub reward: Reward,
    /// The episode ended at the lane's end or after a stall that lasted.
    pub terminated: bool,
    /// Stalled this step.
    pub stalled: bool,
    /// Tool force on the soil, world, N (FEE sign convention).
    pub blade_force: [f64; 3],
    /// Carrier speed, m/s.
    pub speed: f64,
    /// Volume error to the target over the lane, m^3 (|h - target| summed).
    pub volume_error: f64,
    /// RMS height error to the target over the lane, m.
    pub rms_error: f64,
    /// The soil ledger after the step.
    pub ledger: Ledger,
}

/// One grading episode's state over a scene's soil world.
#[derive(Clone, Debug)]
pub struct GradingTask {
    /// The soil.
    pub world: SoilWorld,
    /// The task's configuration.
    pub config: TaskConfig,
    /// Cells of the lane: per grid row, a run of indices into the grid.
    lane: Vec<Range<usize>>,
    /// Cells in the lane.
    lane_cells: usize,
    edge: [f64; 3],
    pitch: f64,
    speed: f64,
    rates: [f64; 2],
    stall_run: usize,
    initial_error: f64,
    error: f64,
    last: StepInfo,
    dt: f64,
    /// The compact track loader, when the scene has a `[vehicle]`; the point-mass carrier
    /// (`edge`, `pitch`, `speed`, `rates`) otherwise.
    machine: Option<Box<Ctl>>,
    /// The machine's grade-hold target: the edge's elevation, m.
    hold_z: f64,
}

impl GradingTask {
    /// A new episode of `scene` (which must have a `[task]`) with terrain from `seed`.
    pub fn new(scene: &Scene, seed: u64, base_dir: Option<&std::path::Path>) -> SimResult<Self> {
        let config = scene.task.clone().ok_or_else(|| SimError::Scene {
            source_name: scene.name.clone(),
            field: "task".into(),
            message: "expected a [task] table for a grading scene, got none".into(),
        })?;
        validate(&config, &scene.name)?;
        let world = if config.random_soils.is_empty() {
            SoilWorld::new(scene, seed, base_dir)?
        } else {
            // A stream of its own, so the terrain of a seed is the same with or without.
            let mut rng = crate::rng::Rng::new(seed).fork(0x50_11);
            let pick = (rng.next_u64() % config.random_soils.len() as u64) as usize;
            let mut scene = scene.clone();
            for layer in &mut scene.soil.layers {
                layer.material = config.random_soils[pick].clone();
            }
            SoilWorld::new(&scene, seed, base_dir)?
        };
        let g = &world.grid;
        let half = 0.5 * world.blade.width;
        // Per grid row, the run of cells whose centres lie in the lane (x grows with ix).
        let lane: Vec<Range<usize>> = (0..g.ny())
            .filter_map(|iy| {
                let inside = |ix: &usize| {
                    let [x, y] = g.cell_center(*ix, iy);
                    x >= config.lane_start_x_m && x <= config.lane_end_x_m && y.abs() <= half
                };
                let first = (0..g.nx()).find(inside)?;
                let end = (first..g.nx()).find(|ix| !inside(ix)).unwrap_or(g.nx());
                Some(g.index(first, iy)..g.index(first, iy) + (end - first))
            })
            .collect();
        let lane_cells = lane.iter().map(ExactSizeIterator::len).sum();
        if lane.is_empty() {
            return Err(SimError::Scene {
                source_name: scene.name.clone(),
                field: "task.lane_start_x_m".into(),
                message: "expected a lane that covers grid cells, got none".into(),
            });
        }
        let x0 = config.lane_start_x_m;
        let z0 = world.grid.sample(x0, 0.0) + config.start_edge_height_m;
        let machine = match &scene.vehicle {
            Some(v) => Some(Box::new(Self::place_machine(
                CtlConfig::load(&v.model)?,
                &world,
                x0,
                config.start_edge_height_m,
                scene.dt_s,
            ))),
            None => None,
        };
        let mut task = Self {
            edge: [x0, 0.0, z0],
            pitch: 0.0,
            speed: config.speed_m_s,
            rates: [0.0; 2],
            stall_run: 0,
            initial_error: 0.0,
            error: 0.0,
            last: StepInfo::default(),
            dt: scene.dt_s,
            world,
            config,
            lane,
            lane_cells,
            machine,
            hold_z: z0,
        };
        if let Some(m) = &task.machine {
            task.speed = m.state.speed;
            task.edge = m.state.blade_pose.edge;
            task.hold_z = task.edge[2];
        }
        let (volume, rms) = task.grade_errors();
        task.error = volume;
        task.initial_error = volume.max(1e-9);
        task.last.volume_error = volume;
        task.last.rms_error = rms;
        task.last.speed = task.speed;
        task.last.ledger = task.world.ledger();
        Ok(task)
    }

    /// The machine heading +x with its blade's edge at `edge_x` and `height` m above the
    /// ground there, at rest.
    fn place_machine(cfg: CtlConfig, world: &SoilWorld, edge_x: f64, height: f64, dt: f64) -> Ctl {
        let above = |c: &Ctl| {
            let e = c.blade_pose().edge;
            e[2] - world.grid.sample(e[0], e[1]) - height
        };
        let mut x = edge_x;
        let mut ctl = Ctl::new(cfg.clone(), world, x, 0.0, 0.0, dt);
        // The edge's reach and height both change with the lift angle: alternate a
        // bisection of the angle for the height with a shift of the machine for the reach.
        for _ in 0..4 {
            x -= ctl.blade_pose().edge[0] - edge_x;
            let lift = ctl.state.lift;
            ctl = Ctl::new(cfg.clone(), world, x, 0.0, 0.0, dt);
            ctl.set_arms(world, lift, 0.0);
            let [lo, hi] = ctl.config.arm.limits_rad;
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

    /// The machine, when the scene has one.
    pub fn machine(&self) -> Option<&Ctl> {
        self.machine.as_deref()
    }

    /// The blade's pose now.
    pub fn pose(&self) -> BladePose {
        if let Some(m) = &self.machine {
            return m.blade_pose();
        }
        BladePose {
            edge: self.edge,
            yaw: 0.0,
            angle: self.world.scene.blade.angle_deg.to_radians() + self.pitch,
        }
    }

    /// Volume error to the target over the lane (m^3, `sum |h - target| dA`) and RMS
    /// height error (m), in one pass over the lane.
    pub fn grade_errors(&self) -> (f64, f64) {
        let t = self.config.target_height_m;
        let surface = self.world.grid.surface();
        let (abs, sq) = self.lane.iter().fold((0.0, 0.0), |(a, q), row| {
            let h = &surface[row.clone()];
            (a + sum_map(h, |z| (z - t).abs()), q + sum_map(h, |z| (z - t) * (z - t)))
        });
        (abs * self.world.grid.cell_area(), (sq / self.lane_cells as f64).sqrt())
    }

    /// The soil ledger.
    pub fn ledger(&self) -> Ledger {
        self.world.ledger()
    }

    /// The last step's report.
    pub fn last(&self) -> &StepInfo {
        &self.last
    }

    /// One env step under `action` = (lift, pitch) rate commands in [-1, 1] (clipped).
    /// Non-finite actions are the caller's to refuse (the binding raises).
    pub fn step(&mut self, action: [f64; 2]) -> StepInfo {
        let a = action.map(|v| if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 });
        let c = &self.config;
        let dt = self.dt;
        let mut stalled_steps = 0;
        let mut force = [0.0; 3];
        if let Some(m) = self.machine.as_deref_mut() {
            let belt = c.speed_m_s / m.config.tracks.max_speed_m_s;
            // Grade hold, as machine-control systems on real dozers do: the lift command
            // moves a target elevation for the edge (at up to `max_lift_rate_m_s`, no
            // higher than `max_edge_height_m` above the ground), and the arms servo the
            // edge onto it at up to their full rate, whatever the chassis does over the
            // ground. Pitch commands pass to the tilt cylinders within the task's rate.
            let (p, q) = (m.config.arm.pivot_m, m.config.arm.blade_pivot_m);
            let reach = (q[0] - p[0]).hypot(q[2] - p[2]);
            let edge_rate = m.config.arm.max_rate_rad_s * reach;
            let pitch_scale = (c.max_pitch_rate_rad_s / m.config.blade.pitch_max_rate_rad_s).min(1.0);
            for _ in 0..c.frame_skip {
                let e = m.blade_pose().edge;
                let g = &self.world.grid;
                let floor =
                    g.cell_at(e[0], e[1]).map_or(f64::NEG_INFINITY, |(ix, iy)| g.bedrock()[g.index(ix, iy)]);
                let top = g.sample(e[0], e[1]) + c.max_edge_height_m;
                self.hold_z = (self.hold_z + a[0] * c.max_lift_rate_m_s * dt).clamp(floor, top.max(floor));
                let lift = ((self.hold_z - e[2]) / (edge_rate * dt)).clamp(-1.0, 1.0);
                let cmd = CtlCommand { tracks: [belt; 2], lift, pitch: a[1] * pitch_scale };
                m.step(&mut self.world, &cmd);
                // No wind-up: where the arms cannot follow (their stops, a relief valve),
                // the target stays within reach of the edge.
                let z = m.blade_pose().edge[2];
                self.hold_z = self.hold_z.clamp(z - HOLD_SLACK_M, z + HOLD_SLACK_M);
                force = m.state.blade_force;
                if m.state.speed < c.stall_speed_fraction * c.speed_m_s {
                    stalled_steps += 1;
                }
            }
            self.speed = m.state.speed;
            self.edge = m.state.blade_pose.edge;
            self.pitch = m.state.pitch;
            // The edge's vertical speed from the arms' rate over their reach.
            self.rates = [m.state.rates[0] * reach, m.state.rates[1]];
        } else {
            for _ in 0..c.frame_skip {
                let pose = self.pose();
                let v = [self.speed, 0.0, self.rates[0]];
                let report = self.world.step(pose, v);
                force = report.wrench.force;
                // Travel: the drawbar pull against the soil's passive resistance (it never
                // pushes the carrier back), a semi-implicit step that cannot reverse it.
                let resist = force[0].max(0.0);
                let accel = (c.max_drawbar_pull_n - resist) / c.mass_kg;
                self.speed = (self.speed + accel * dt).clamp(0.0, c.speed_m_s);
                if self.speed < c.stall_speed_fraction * c.speed_m_s {
                    stalled_steps += 1;
                }
                // Lift: the commanded rate, unless the soil pushes the blade up harder than
                // the cylinders hold (their relief valve); then it yields upwards.
                let mut lift_rate = a[0] * c.max_lift_rate_m_s;
                let push = -force[2];
                if push > c.max_lift_force_n && lift_rate < 0.0 {
                    lift_rate = c.max_lift_rate_m_s * ((push / c.max_lift_force_n) - 1.0).min(1.0);
                }
                let ground = self.world.grid.sample(self.edge[0], self.edge[1]);
                let bedrock = self.bedrock_at(self.edge[0]);
                let z = (self.edge[2] + lift_rate * dt).clamp(bedrock, ground + c.max_edge_height_m);
                let pitch = (self.pitch + a[1] * c.max_pitch_rate_rad_s * dt)
                    .clamp(-c.pitch_limit_rad, c.pitch_limit_rad);
                self.rates = [(z - self.edge[2]) / dt, (pitch - self.pitch) / dt];
                self.edge = [self.edge[0] + self.speed * dt, self.edge[1], z];
                self.pitch = pitch;
            }
        }
        let (error, rms) = self.grade_errors();
        let stalled = stalled_steps * 2 > c.frame_skip;
        self.stall_run = if stalled { self.stall_run + 1 } else { 0 };
        let reward = Reward {
            progress: (self.error - error) / self.initial_error,
            stall: if stalled { -c.stall_penalty } else { 0.0 },
            effort: -c.effort_penalty * (a[0] * a[0] + a[1] * a[1]),
        };
        self.error = error;
        let terminated = self.edge[0] >= c.lane_end_x_m || self.stall_run >= c.stall_steps;
        self.last = StepInfo {
            reward,
            terminated,
            stalled,
            blade_force: force,
            speed: self.speed,
            volume_error: error,
            rms_error: rms,
            ledger: self.world.ledger(),
        };
        self.last
    }

    fn bedrock_at(&self, x: f64) -> f64 {
        let g = &self.world.grid;
        g.cell_at(x, 0.0).map_or(f64::NEG_INFINITY, |(ix, iy)| g.bedrock()[g.index(ix, iy)])
    }

    /// Length of the observation vector: the height map then the proprioception.
    pub fn observation_len(&self) -> usize {
        self.config.map_ahead * self.config.map_across + PROPRIO_LEN
    }

    /// Writes the observation into `out` (length [`Self::observation_len`]):
    /// - the height map, row-major (along travel, across), of the surface relative to the
    ///   target grade, m, clipped to +-[`MAP_CLIP_M`], at `map_ahead` points from
    ///   `map_behind_m` behind the edge forward every `map_spacing_m`, and `map_across`
    ///   points evenly across the blade's width;
    /// - proprioception: edge height above the ground just ahead, edge height above the
    ///   target (m), pitch (rad), lift rate (m/s), pitch rate (rad/s), speed over the
    ///   commanded one, stall ratio (soil resistance over the drawbar pull), the soil's
    ///   force along travel and up over the drawbar pull, and the tracks' mean slip (0 on
    ///   the point-mass carrier); each clipped to +-[`MAP_CLIP_M`].
    pub fn observe(&self, out: &mut [f64]) {
        let c = &self.config;
        let g = &self.world.grid;
        let t = c.target_height_m;
        let half = 0.5 * self.world.blade.width;
        let clip = |v: f64| v.clamp(-MAP_CLIP_M, MAP_CLIP_M);
        for i in 0..c.map_ahead {
            let x = self.edge[0] - c.map_behind_m + i as f64 * c.map_spacing_m;
            for j in 0..c.map_across {
                let y = if c.map_across > 1 {
                    -half + 2.0 * half * j as f64 / (c.map_across - 1) as f64
                } else {
                    0.0
                };
                out[i * c.map_across + j] = clip(g.sample(x, y) - t);
            }
        }
        let f = self.last.blade_force;
        let p = c.max_drawbar_pull_n;
        let ground = g.sample(self.edge[0] + 0.1, 0.0);
        let proprio = [
            self.edge[2] - ground,
            self.edge[2] - t,
            self.pitch,
            self.rates[0],
            self.rates[1],
            self.speed / c.speed_m_s,
            f[0].max(0.0) / p,
            f[0] / p,
            f[2] / p,
            self.machine.as_ref().map_or(0.0, |m| 0.5 * (m.state.slip[0] + m.state.slip[1])),
        ];
        let base = c.map_ahead * c.map_across;
        for (k, v) in proprio.into_iter().enumerate() {
            out[base + k] = clip(v);
        }
    }

    /// The edge's position, m.
    pub fn edge(&self) -> [f64; 3] {
        self.edge
    }
}

fn validate(c: &TaskConfig, source: &str) -> SimResult<()> {
    let err = |field: &str, expected: &str, got: String| SimError::Scene {
        source_name: source.to_owned(),
        field: format!("task.{field}"),
        message: format!("expected {expected}, got {got}"),
    };
    for (f, v) in [
        ("speed_m_s", c.speed_m_s),
        ("mass_kg", c.mass_kg),
        ("max_drawbar_pull_n", c.max_drawbar_pull_n),
        ("max_lift_rate_m_s", c.max_lift_rate_m_s),
        ("max_pitch_rate_rad_s", c.max_pitch_rate_rad_s),
        ("max_lift_force_n", c.max_lift_force_n),
        ("max_edge_height_m", c.max_edge_height_m),
        ("map_spacing_m", c.map_spacing_m),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(err(f, "a finite value > 0", v.to_string()));
        }
    }
    if !(c.lane_end_x_m > c.lane_start_x_m) {
        return Err(err("lane_end_x_m", "a lane end beyond its start", c.lane_end_x_m.to_string()));
    }
    if c.frame_skip == 0 || c.stall_steps == 0 || c.map_ahead == 0 || c.map_across == 0 {
        return Err(err("frame_skip", "frame_skip, stall_steps, map_ahead and map_across >= 1", "0".into()));
    }
    Ok(())
}
