//! The grading task of `SoilDoze-v0`: a blade carried along a lane of procedural terrain
//! at a commanded speed, its height and pitch under the agent's control, so that the lane
//! ends at the target grade.
//!
//! The carrier is the scene's machine: with a `[vehicle]` table, the compact track loader
//! of [`crate::vehicle::ctl`] (tracks, slip, sinkage, arms and blade on their cylinders,
//! the blade's height following the chassis over the ground), or with `dynamics =
//! "rigid"` the rapier3d rigid body of [`crate::vehicle::rigid`], which can tip over and
//! then ends the episode; without one, a point-mass
//! machine behind the blade, which drives at the lane speed while its drawbar pull exceeds
//! the soil's resistance, is slowed and stalled by a cut it cannot push, and whose lift
//! and pitch cylinders follow rate commands within their travel and force limits. Both
//! are hydraulic-like (no teleporting) and stall in a cut they cannot push. The blade's
//! soil physics are the full [`SoilWorld`] of the scene.
//!
//! With a `[task.site]` table the task is a site to level (`SoilDozeLevel-v0`): piles
//! dumped by the seed on a rectangle of ground, a target grade through the site's mean
//! surface (cut and fill balance), and the agent drives the belts too (forward, reverse,
//! skid steer) beside lift and pitch. The grade is measured over the site, the
//! observation adds a coarse map of the site's error and the machine's place on it, and
//! the episode ends when the site is level, the machine tips over or it leaves the site.

use std::ops::Range;
use std::sync::Arc;

use crate::config::{Scene, SiteConfig, VehicleDynamics};
use crate::config::{TaskConfig, Validate};
use crate::error::{SimError, SimResult};
use crate::rng::Rng;
use crate::terrain::grid::sum_map;
use crate::tool::blade::BladePose;
use crate::vehicle::{Carrier, Ctl, Loader, PointMass, RigidCtl};
use crate::world::{Ledger, SoilWorld, WorldPlan};

/// Length of the proprioception vector (see [`GradingTask::observe`]).
pub const PROPRIO_LEN: usize = 10;

/// The proprioception's entries, in their order at the observation's end (units in the
/// names; `_ratio` entries are over the commanded speed or the drawbar pull).
pub const PROPRIO_NAMES: [&str; PROPRIO_LEN] = [
    "edge_above_ground_m",
    "edge_above_target_m",
    "pitch_rad",
    "lift_rate_m_s",
    "pitch_rate_rad_s",
    "speed_ratio",
    "resistance_ratio",
    "force_x_ratio",
    "force_z_ratio",
    "track_slip",
];

/// Length of a site task's proprioception: the lane's, then the machine's heading and
/// place on the site, its belt commands and the chassis' pitch and roll.
pub const SITE_PROPRIO_LEN: usize = PROPRIO_LEN + 8;

/// A site task's proprioception, in order: the lane's, then these.
const SITE_PROPRIO_MORE: [&str; SITE_PROPRIO_LEN - PROPRIO_LEN] = [
    "heading_cos",
    "heading_sin",
    "site_x",
    "site_y",
    "belt_left",
    "belt_right",
    "chassis_pitch_rad",
    "chassis_roll_rad",
];

/// A site task's proprioception, in order (the lane's [`PROPRIO_NAMES`], then eight more).
pub const SITE_PROPRIO_NAMES: [&str; SITE_PROPRIO_LEN] = {
    let mut out = [""; SITE_PROPRIO_LEN];
    let mut i = 0;
    while i < SITE_PROPRIO_LEN {
        out[i] = if i < PROPRIO_LEN { PROPRIO_NAMES[i] } else { SITE_PROPRIO_MORE[i - PROPRIO_LEN] };
        i += 1;
    }
    out
};

/// Elevations in the observation are clipped to +- this, m.
pub const MAP_CLIP_M: f64 = 2.0;

/// Most values in an action (a site's).
pub const MAX_ACTION_LEN: usize = 4;

/// One env step's commands, each in [-1, 1]: (lift, pitch) rates on a lane; (left belt,
/// right belt, lift, pitch) on a site, a belt's 1 being the task's speed forward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Action {
    values: [f64; MAX_ACTION_LEN],
    len: usize,
}

impl Action {
    /// The action of `values` (1 to [`MAX_ACTION_LEN`] of them), or None.
    pub fn from_slice(values: &[f64]) -> Option<Self> {
        if values.is_empty() || values.len() > MAX_ACTION_LEN {
            return None;
        }
        let mut v = [0.0; MAX_ACTION_LEN];
        v[..values.len()].copy_from_slice(values);
        Some(Self { values: v, len: values.len() })
    }

    /// The values.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// The values clipped to [-1, 1], non-finite ones 0 (the binding refuses those).
    fn clipped(mut self) -> Self {
        for v in &mut self.values[..self.len] {
            *v = if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
        }
        self
    }
}

impl From<[f64; 2]> for Action {
    fn from(a: [f64; 2]) -> Self {
        Self { values: [a[0], a[1], 0.0, 0.0], len: 2 }
    }
}

impl From<[f64; 4]> for Action {
    fn from(a: [f64; 4]) -> Self {
        Self { values: a, len: 4 }
    }
}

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
    /// Time cost (<= 0; a site's, 0 on a lane).
    pub time: f64,
    /// Tipping over or leaving the site (<= 0; a site's, 0 on a lane).
    pub fail: f64,
}

impl Reward {
    /// The sum of the terms.
    pub fn total(&self) -> f64 {
        self.progress + self.stall + self.effort + self.time + self.fail
    }
}

/// What an env step reports beside the observation.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StepInfo {
    /// The reward by term.
    pub reward: Reward,
    /// The episode ended at the lane's end, after a stall that lasted, or with the machine
    /// tipped over.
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
    /// A site's edge left the site (by more than its margin): the episode failed.
    pub out_of_bounds: bool,
    /// A site is level: its RMS error is within tolerance.
    pub leveled: bool,
}

/// A site task's target grade: `z0 + slope (x - x_ref)`, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetGrade {
    /// Height at `x_ref`, m.
    pub z0: f64,
    /// Rise along x, m/m.
    pub slope: f64,
    /// Where the plane passes through `z0` (the site's centre), world x, m.
    pub x_ref: f64,
}

impl TargetGrade {
    /// A level plane at `z`.
    pub fn level(z: f64) -> Self {
        Self { z0: z, slope: 0.0, x_ref: 0.0 }
    }

    /// Its height at world x, m.
    pub fn at(&self, x: f64) -> f64 {
        self.z0 + self.slope * (x - self.x_ref)
    }
}

/// Which block of a site's coarse error map each cell of the site falls in.
#[derive(Debug)]
struct SiteBlocks {
    /// Per site cell (in the order of the template's rows), its block.
    block: Vec<u32>,
    /// Cells per block.
    count: Vec<u32>,
}

/// What every episode of a grading scene shares, read and checked once when the env is
/// made: the task's configuration, each soil the seed may draw with the world's plan for
/// it (materials, machine), and the lane's cells. Every value and file an episode needs
/// has been checked here, so a reset from it cannot fail on input: only the seed is new.
#[derive(Debug)]
pub struct TaskTemplate {
    config: TaskConfig,
    /// The scene with each soil the seed may draw (the scene as it is without
    /// `random_soils`) and its world's plan.
    choices: Vec<(Scene, WorldPlan)>,
    /// Cells of the lane (or the site): per grid row, a run of indices into the grid.
    lane: Vec<Range<usize>>,
    /// Cells in the lane.
    lane_cells: usize,
    /// A site's coarse error map: each site cell's block.
    blocks: Option<SiteBlocks>,
}

impl TaskTemplate {
    /// The template of `scene` (which must have a `[task]`); material files by relative
    /// path are read from `base_dir`.
    pub fn new(scene: &Scene, base_dir: Option<&std::path::Path>) -> SimResult<Self> {
        let config = scene.task.clone().ok_or_else(|| SimError::Scene {
            source_name: scene.name.clone(),
            field: "task".into(),
            message: "expected a [task] table for a grading scene, got none".into(),
        })?;
        config.validate().map_err(|e| SimError::Scene {
            source_name: scene.name.clone(),
            field: e.field,
            message: e.message,
        })?;
        // Every soil the seed may draw, checked now rather than when a seed first draws it.
        for soil in &config.random_soils {
            crate::soil::scene_material::check_material_name(soil, base_dir, "task.random_soils")?;
        }
        let choices = if config.random_soils.is_empty() {
            vec![(scene.clone(), SoilWorld::plan(scene, base_dir)?)]
        } else {
            let mut choices = Vec::with_capacity(config.random_soils.len());
            for soil in &config.random_soils {
                let mut s = scene.clone();
                s.replace_soil(soil);
                let plan = SoilWorld::plan(&s, base_dir)?;
                choices.push((s, plan));
            }
            choices
        };
        let half = 0.5 * choices[0].1.blade_size(scene).0;
        let (xs, ys, field) = match &config.site {
            Some(site) => (site.site_x_m, site.site_y_m, "task.site.site_x_m"),
            None => ([config.lane_start_x_m, config.lane_end_x_m], [-half, half], "task.lane_start_x_m"),
        };
        let lane = region_rows(scene, xs, ys);
        if lane.is_empty() {
            return Err(SimError::Scene {
                source_name: scene.name.clone(),
                field: field.into(),
                message: "expected a lane (or site) that covers grid cells, got none".into(),
            });
        }
        if config.site.is_some() && scene.vehicle.is_none() {
            return Err(SimError::Scene {
                source_name: scene.name.clone(),
                field: "task.site".into(),
                message: "expected a scene with a [vehicle] (a site is driven on the belts), got none".into(),
            });
        }
        let lane_cells = lane.iter().map(ExactSizeIterator::len).sum();
        let blocks = config.site.as_ref().map(|site| site_blocks(scene, site, &lane));
        Ok(Self { config, choices, lane, lane_cells, blocks })
    }

    /// The scene and world plan of the episode with terrain `seed`.
    fn choice(&self, seed: u64) -> &(Scene, WorldPlan) {
        if self.config.random_soils.is_empty() {
            return &self.choices[0];
        }
        // A stream of its own, so the terrain of a seed is the same with or without.
        let mut rng = crate::rng::Rng::new(seed).fork(0x50_11);
        &self.choices[(rng.next_u64() % self.choices.len() as u64) as usize]
    }

    /// The carrier of a new episode on `world` (the scene's machine, or the point mass).
    /// On a site it starts with its belts still.
    fn carrier(&self, scene: &Scene, plan: &WorldPlan, world: &SoilWorld) -> Box<dyn Carrier> {
        let config = &self.config;
        let x0 = config.lane_start_x_m;
        let at = [x0, config.site.as_ref().map_or(0.0, |s| s.site_start_y_m)];
        let mut carrier: Box<dyn Carrier> = match (&scene.vehicle, plan.machine()) {
            (Some(v), Some(cfg)) => match v.dynamics {
                VehicleDynamics::QuasiStatic => {
                    Box::new(Loader::<Ctl>::new_at(cfg.clone(), config, world, at, scene.dt_s))
                }
                VehicleDynamics::Rigid => {
                    Box::new(Loader::<RigidCtl>::new_at(cfg.clone(), config, world, at, scene.dt_s))
                }
            },
            _ => {
                let z0 = world.grid.sample(x0, 0.0) + config.start_edge_height_m;
                Box::new(PointMass::new(scene, config, [x0, 0.0, z0]))
            }
        };
        if config.site.is_some() {
            carrier.set_belts([0.0; 2]).expect("a site's carrier has belts (checked by the template)");
        }
        carrier
    }
}

/// Per grid row of `scene`, the run of cells whose centres lie in `xs` x `ys` (world,
/// m; x grows with ix); rows without any are left out. The centres are the grid's
/// (`Grid::cell_center`), computed without building it.
fn region_rows(scene: &Scene, xs: [f64; 2], ys: [f64; 2]) -> Vec<Range<usize>> {
    let (nx, ny) = scene.grid_size();
    let (cell, origin) = (scene.grid.cell_size_m, scene.grid.origin_m);
    (0..ny)
        .filter_map(|iy| {
            let y = origin[1] + (iy as f64 + 0.5) * cell;
            let inside = |ix: &usize| {
                let x = origin[0] + (*ix as f64 + 0.5) * cell;
                x >= xs[0] && x <= xs[1] && y >= ys[0] && y <= ys[1]
            };
            let first = (0..nx).find(inside)?;
            let end = (first..nx).find(|ix| !inside(ix)).unwrap_or(nx);
            Some(iy * nx + first..iy * nx + end)
        })
        .collect()
}

/// The block of `site`'s coarse map each cell of its `rows` falls in (row-major: blocks
/// along x, then across y).
fn site_blocks(scene: &Scene, site: &SiteConfig, rows: &[Range<usize>]) -> SiteBlocks {
    let (nx, _) = scene.grid_size();
    let (cell, origin) = (scene.grid.cell_size_m, scene.grid.origin_m);
    let [bx, by] = site.site_map_cells;
    let (x0, y0) = (site.site_x_m[0], site.site_y_m[0]);
    let (wx, wy) = ((site.site_x_m[1] - x0) / bx as f64, (site.site_y_m[1] - y0) / by as f64);
    let mut block = Vec::new();
    let mut count = vec![0u32; bx * by];
    for row in rows {
        for i in row.clone() {
            let x = origin[0] + ((i % nx) as f64 + 0.5) * cell;
            let y = origin[1] + ((i / nx) as f64 + 0.5) * cell;
            let ix = (((x - x0) / wx) as usize).min(bx - 1);
            let iy = (((y - y0) / wy) as usize).min(by - 1);
            let b = ix * by + iy;
            block.push(b as u32);
            count[b] += 1;
        }
    }
    SiteBlocks { block, count }
}

/// One grading episode's state over a scene's soil world.
#[derive(Clone, Debug)]
pub struct GradingTask {
    /// The soil.
    pub world: SoilWorld,
    /// The task's configuration.
    pub config: TaskConfig,
    /// What every episode of the scene shares (the lane among it).
    template: Arc<TaskTemplate>,
    /// What carries the blade: the scene's vehicle or the point mass.
    carrier: Box<dyn Carrier>,
    stall_run: usize,
    initial_error: f64,
    error: f64,
    last: StepInfo,
    /// The terrain seed of this episode.
    seed: u64,
    /// The (clipped) actions since the reset, in order: with `seed` and the scene they
    /// determine the episode's state (`GradingTask::replay`).
    actions: Vec<Action>,
    /// The target grade (a site's is drawn by the seed; a lane's is level).
    target: TargetGrade,
    /// The target's height at each lane (or site) cell, in the template's row order.
    cell_target: Vec<f64>,
    /// A site's coarse map: the mean of surface minus target per block, m.
    site_map: Vec<f64>,
}

impl GradingTask {
    /// A new episode of `scene` (which must have a `[task]`) with terrain from `seed`.
    pub fn new(scene: &Scene, seed: u64, base_dir: Option<&std::path::Path>) -> SimResult<Self> {
        Ok(Self::start(Arc::new(TaskTemplate::new(scene, base_dir)?), seed))
    }

    /// A new episode of `template`'s scene with terrain from `seed`.
    pub fn start(template: Arc<TaskTemplate>, seed: u64) -> Self {
        let (scene, plan) = template.choice(seed);
        let world = SoilWorld::build(scene, plan, seed);
        let carrier = template.carrier(scene, plan, &world);
        let mut task = Self {
            carrier,
            stall_run: 0,
            initial_error: 0.0,
            error: 0.0,
            last: StepInfo::default(),
            world,
            config: template.config.clone(),
            template,
            seed,
            actions: Vec::new(),
            target: TargetGrade::level(0.0),
            cell_target: Vec::new(),
            site_map: Vec::new(),
        };
        task.begin();
        task
    }

    /// Starts a new episode with terrain from `seed` in place: the state, bit for bit, of
    /// [`Self::start`] with the same template and seed. Nothing in it can fail on input
    /// (the template checked the scene and read its files), and the old episode's world
    /// is freed, or its grid reused, before the new one is allocated, so a reset holds
    /// one episode's state at a time (`config::scene::STATE_BUDGET_BYTES`). Should it panic
    /// part way, the episode is unusable until reset again.
    pub fn reset(&mut self, seed: u64) {
        let template = Arc::clone(&self.template);
        let (scene, plan) = template.choice(seed);
        self.world.rebuild(scene, plan, seed);
        self.carrier = template.carrier(scene, plan, &self.world);
        self.seed = seed;
        self.actions.clear();
        self.begin();
    }

    /// The episode's start: a site's piles dumped and its target drawn, no stall, the
    /// grade errors and the report of the terrain now.
    fn begin(&mut self) {
        self.stall_run = 0;
        self.last = StepInfo::default();
        self.target = match &self.config.site {
            Some(site) => {
                let site = site.clone();
                self.dump_piles(&site)
            }
            None => TargetGrade::level(self.config.target_height_m),
        };
        let nx = self.world.grid.nx();
        let (cell, origin) = (self.world.grid.cell_size(), self.world.grid.origin());
        let target = self.target;
        self.cell_target.clear();
        for row in &self.template.lane {
            self.cell_target
                .extend(row.clone().map(|i| target.at(origin[0] + ((i % nx) as f64 + 0.5) * cell)));
        }
        let (volume, rms) = self.grade_errors();
        self.update_site_map();
        self.error = volume;
        self.initial_error = volume.max(1e-9);
        self.last.volume_error = volume;
        self.last.rms_error = rms;
        self.last.speed = self.carrier.speed();
        self.last.ledger = self.world.ledger();
    }

    /// Dumps `site`'s piles (their count, sizes and places drawn from the seed) and draws
    /// its target grade: a plane through the site's mean surface after dumping, so that
    /// cut and fill balance, with a slope along x in `[-grade_slope_max, grade_slope_max]`
    /// (through the site's centre, so the balance holds). A pile is a cone of the top
    /// stratum's loose soil at its angle of repose, deposited as disturbed soil.
    fn dump_piles(&mut self, site: &SiteConfig) -> TargetGrade {
        let mut rng = Rng::new(self.seed).fork(0x5173);
        let [lo, hi] = site.pile_count;
        let count = lo + (rng.next_u64() % (hi - lo + 1) as u64) as usize;
        let m = &self.world.materials[0];
        let (tan, e) = (m.tan_repose, m.loose_void_ratio);
        let g = &mut self.world.grid;
        let (cell, origin, nx, ny) = (g.cell_size(), g.origin(), g.nx(), g.ny());
        let area = g.cell_area();
        let margin = site.pile_margin_m;
        for _ in 0..count {
            let volume = rng.uniform(site.pile_volume_m3[0], site.pile_volume_m3[1]);
            let cx = rng.uniform(site.site_x_m[0] + margin, site.site_x_m[1] - margin);
            let cy = rng.uniform(site.site_y_m[0] + margin, site.site_y_m[1] - margin);
            // A cone V = pi r^2 h / 3 with h = r tan(repose).
            let r = (3.0 * volume / (std::f64::consts::PI * tan)).cbrt();
            let ix0 = (((cx - r - origin[0]) / cell).floor().max(0.0)) as usize;
            let iy0 = (((cy - r - origin[1]) / cell).floor().max(0.0)) as usize;
            let ix1 = ((((cx + r - origin[0]) / cell).ceil()) as usize).min(nx);
            let iy1 = ((((cy + r - origin[1]) / cell).ceil()) as usize).min(ny);
            for iy in iy0..iy1 {
                for ix in ix0..ix1 {
                    let [x, y] = g.cell_center(ix, iy);
                    let bulk = (r - (x - cx).hypot(y - cy)) * tan;
                    if bulk > 0.0 {
                        g.deposit(g.index(ix, iy), bulk * area / (1.0 + e), 0, e);
                    }
                }
            }
        }
        let surface = g.surface();
        let mean = self.template.lane.iter().map(|row| surface[row.clone()].iter().sum::<f64>()).sum::<f64>()
            / self.template.lane_cells as f64;
        let slope = rng.uniform(-site.grade_slope_max, site.grade_slope_max);
        TargetGrade { z0: mean, slope, x_ref: 0.5 * (site.site_x_m[0] + site.site_x_m[1]) }
    }

    /// The episode of `scene` with terrain from `seed` after `actions`: the same state,
    /// bit for bit, as the episode that was reset with `seed` and stepped with them (the
    /// core is deterministic). Costs one step per action.
    pub fn replay(
        scene: &Scene,
        seed: u64,
        actions: &[Action],
        base_dir: Option<&std::path::Path>,
    ) -> SimResult<Self> {
        let mut task = Self::new(scene, seed, base_dir)?;
        for a in actions {
            task.step(*a);
        }
        Ok(task)
    }

    /// [`Self::replay`] in place: resets with `seed` ([`Self::reset`]) and steps `actions`.
    pub fn replay_in_place(&mut self, seed: u64, actions: &[Action]) {
        self.reset(seed);
        for a in actions {
            self.step(*a);
        }
    }

    /// What every episode of the scene shares.
    pub fn template(&self) -> &Arc<TaskTemplate> {
        &self.template
    }

    /// The terrain seed the episode was reset with.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The actions since the reset (clipped to [-1, 1]), in order.
    pub fn actions(&self) -> &[Action] {
        &self.actions
    }

    /// Values in an action: 2 (lift, pitch) on a lane, 4 (left and right belts, lift,
    /// pitch) on a site.
    pub fn action_len(&self) -> usize {
        if self.config.site.is_some() {
            4
        } else {
            2
        }
    }

    /// The target grade.
    pub fn target(&self) -> TargetGrade {
        self.target
    }

    /// The target grade's height under every grid cell, (ny, nx) row-major, m.
    pub fn target_heights(&self) -> Vec<f64> {
        let g = &self.world.grid;
        let t = self.target;
        (0..g.ny()).flat_map(|iy| (0..g.nx()).map(move |ix| t.at(g.cell_center(ix, iy)[0]))).collect()
    }

    /// The blade's carrier.
    pub fn carrier(&self) -> &dyn Carrier {
        self.carrier.as_ref()
    }

    /// The blade's pose now.
    pub fn pose(&self) -> BladePose {
        self.carrier.pose()
    }

    /// Volume error to the target over the lane or site (m^3, `sum |h - target| dA`) and
    /// RMS height error (m), in one pass over its cells.
    pub fn grade_errors(&self) -> (f64, f64) {
        let surface = self.world.grid.surface();
        let lane = &self.template.lane;
        if self.config.site.is_none() {
            // A level target: eight partial sums per row (`sum_map`), the sums of old.
            let t = self.target.z0;
            let (abs, sq) = lane.iter().fold((0.0, 0.0), |(a, q), row| {
                let h = &surface[row.clone()];
                (a + sum_map(h, |z| (z - t).abs()), q + sum_map(h, |z| (z - t) * (z - t)))
            });
            return (abs * self.world.grid.cell_area(), (sq / self.template.lane_cells as f64).sqrt());
        }
        let mut targets = self.cell_target.iter();
        let (mut abs, mut sq) = (0.0, 0.0);
        for row in lane {
            let t = targets.by_ref().take(row.len());
            let (a, q) = surface[row.clone()].iter().zip(t).fold((0.0, 0.0), |(a, q), (z, t)| {
                let d = z - t;
                (a + d.abs(), q + d * d)
            });
            abs += a;
            sq += q;
        }
        (abs * self.world.grid.cell_area(), (sq / self.template.lane_cells as f64).sqrt())
    }

    /// A site's coarse map: the mean of surface minus target over each block, m.
    fn update_site_map(&mut self) {
        let Some(blocks) = &self.template.blocks else { return };
        self.site_map.clear();
        self.site_map.resize(blocks.count.len(), 0.0);
        let surface = self.world.grid.surface();
        let cells = self.template.lane.iter().flat_map(Clone::clone);
        for ((i, t), b) in cells.zip(&self.cell_target).zip(&blocks.block) {
            self.site_map[*b as usize] += surface[i] - t;
        }
        for (v, n) in self.site_map.iter_mut().zip(&blocks.count) {
            *v /= f64::from((*n).max(1));
        }
    }

    /// The soil ledger.
    pub fn ledger(&self) -> Ledger {
        self.world.ledger()
    }

    /// The last step's report.
    pub fn last(&self) -> &StepInfo {
        &self.last
    }

    /// One env step under `action`: (lift, pitch) rate commands in [-1, 1] on a lane,
    /// (left belt, right belt, lift, pitch) on a site (clipped). Non-finite actions are
    /// the caller's to refuse (the binding raises), and so is one of the wrong length.
    ///
    /// # Panics
    /// If the action's length is not [`Self::action_len`].
    pub fn step(&mut self, action: impl Into<Action>) -> StepInfo {
        self.step_until(action, || false).unwrap_or(self.last)
    }

    /// [`Self::step`], asking `stop` before each physics step: when it answers true the
    /// step ends there and returns None, the episode part way through it (reset it: its
    /// actions no longer replay to its state).
    pub fn step_until(&mut self, action: impl Into<Action>, stop: impl Fn() -> bool) -> Option<StepInfo> {
        let action = action.into().clipped();
        assert_eq!(
            action.len,
            self.action_len(),
            "an action of {} values on a task of {}",
            action.len,
            self.action_len()
        );
        self.actions.push(action);
        let a = action.as_slice();
        let c = &self.config;
        // A site's belts: 1 is the task's speed, as a fraction of the top belt speed.
        let (lift, pitch, commanded) = match &c.site {
            Some(_) => {
                let top = self.carrier.top_belt_speed();
                let belts = [a[0], a[1]].map(|b| (b * c.speed_m_s / top).clamp(-1.0, 1.0));
                self.carrier.set_belts(belts).expect("a site's carrier has belts (checked by the template)");
                (a[2], a[3], 0.5 * (a[0] + a[1]) * c.speed_m_s)
            }
            None => (a[0], a[1], c.speed_m_s),
        };
        let mut stalled_steps = 0;
        let mut force = [0.0; 3];
        for _ in 0..c.frame_skip {
            if stop() {
                return None;
            }
            force = self.carrier.step(&mut self.world, lift, pitch);
            // Stalled: well short of a commanded travel (a turn on the spot commands none).
            let along = self.carrier.speed() * commanded.signum();
            if commanded.abs() > 0.1 * c.speed_m_s && along < c.stall_speed_fraction * commanded.abs() {
                stalled_steps += 1;
            }
        }
        let (error, rms) = self.grade_errors();
        self.update_site_map();
        let c = &self.config;
        let stalled = stalled_steps * 2 > c.frame_skip;
        self.stall_run = if stalled { self.stall_run + 1 } else { 0 };
        let edge = self.carrier.edge();
        let tipped = self.carrier.tipped();
        let (out_of_bounds, leveled) = match &c.site {
            Some(site) => {
                let m = site.bounds_margin_m;
                let inside = |v: f64, r: [f64; 2]| v >= r[0] - m && v <= r[1] + m;
                (
                    !(inside(edge[0], site.site_x_m) && inside(edge[1], site.site_y_m)),
                    rms <= site.tolerance_rms_m,
                )
            }
            None => (false, false),
        };
        let failed = tipped || out_of_bounds;
        let reward = Reward {
            progress: (self.error - error) / self.initial_error,
            stall: if stalled { -c.stall_penalty } else { 0.0 },
            effort: -c.effort_penalty * a.iter().map(|v| v * v).sum::<f64>(),
            time: c.site.as_ref().map_or(0.0, |s| -s.time_penalty),
            fail: match &c.site {
                Some(s) if failed => -s.fail_penalty,
                _ => 0.0,
            },
        };
        self.error = error;
        // A lane ends at its end or after a stall that lasted, a site when it is level;
        // either when the machine rolled or pitched over (only the rigid one can) or left
        // the site.
        let terminated = match &c.site {
            Some(_) => leveled || failed,
            None => edge[0] >= c.lane_end_x_m || self.stall_run >= c.stall_steps || tipped,
        };
        self.last = StepInfo {
            reward,
            terminated,
            stalled,
            blade_force: force,
            speed: self.carrier.speed(),
            volume_error: error,
            rms_error: rms,
            ledger: self.world.ledger(),
            out_of_bounds,
            leveled,
        };
        Some(self.last)
    }

    /// Length of the observation vector: the height map, a site's coarse map, then the
    /// proprioception.
    pub fn observation_len(&self) -> usize {
        let c = &self.config;
        match &c.site {
            Some(site) => {
                c.map_ahead * c.map_across
                    + site.site_map_cells[0] * site.site_map_cells[1]
                    + SITE_PROPRIO_LEN
            }
            None => c.map_ahead * c.map_across + PROPRIO_LEN,
        }
    }

    /// Writes the observation into `out` (length [`Self::observation_len`]):
    /// - the height map, row-major (along travel, across), of the surface relative to the
    ///   target grade, m, clipped to +-[`MAP_CLIP_M`], at `map_ahead` points from
    ///   `map_behind_m` behind the edge forward every `map_spacing_m`, and `map_across`
    ///   points evenly across the blade's width (on a site: every `map_spacing_m` across,
    ///   centred on the edge, left positive, in the machine's heading frame);
    /// - on a site, its coarse map: the mean of surface minus target over each of
    ///   `site_map_cells` blocks, row-major (along x, across y), clipped likewise;
    /// - proprioception: edge height above the ground just ahead, edge height above the
    ///   target (m), pitch (rad), lift rate (m/s), pitch rate (rad/s), speed over the
    ///   commanded one (a site's: over the task's speed), stall ratio (soil resistance
    ///   over the drawbar pull), the soil's force along travel and up over the drawbar
    ///   pull, and the tracks' mean slip (0 on the point-mass carrier); on a site then the
    ///   heading's cosine and sine, the edge's place on the site (-1 to 1 from one side to
    ///   the other, along x and y), the belt commands and the chassis' pitch and roll
    ///   (rad: on a rigid machine, how near it is to tipping); each clipped to
    ///   +-[`MAP_CLIP_M`].
    pub fn observe(&self, out: &mut [f64]) {
        let c = &self.config;
        let g = &self.world.grid;
        let target = self.target;
        let clip = |v: f64| v.clamp(-MAP_CLIP_M, MAP_CLIP_M);
        let edge = self.carrier.edge();
        let yaw = self.carrier.pose().yaw;
        let (sy, cy) = yaw.sin_cos();
        let half = 0.5 * self.world.blade.width;
        for i in 0..c.map_ahead {
            let ahead = -c.map_behind_m + i as f64 * c.map_spacing_m;
            for j in 0..c.map_across {
                // A lane's map is along x from the edge and across the lane's y; a site's
                // in the machine's frame.
                let (x, y) = match (&c.site, c.map_across) {
                    (Some(_), n) => {
                        let across = (j as f64 - 0.5 * (n - 1) as f64) * c.map_spacing_m;
                        (edge[0] + ahead * cy - across * sy, edge[1] + ahead * sy + across * cy)
                    }
                    (None, 1) => (edge[0] + ahead, 0.0),
                    (None, n) => (edge[0] + ahead, -half + 2.0 * half * j as f64 / (n - 1) as f64),
                };
                out[i * c.map_across + j] = clip(g.sample(x, y) - target.at(x));
            }
        }
        let mut base = c.map_ahead * c.map_across;
        for (k, v) in self.site_map.iter().enumerate() {
            out[base + k] = clip(*v);
        }
        base += self.site_map.len();
        let f = self.last.blade_force;
        let p = c.max_drawbar_pull_n;
        let rates = self.carrier.rates();
        // The soil's force along the heading and the ground just ahead of the edge (on a
        // lane: along +x, on its centreline).
        let (fx, ground) = match &c.site {
            Some(_) => (f[0] * cy + f[1] * sy, g.sample(edge[0] + 0.1 * cy, edge[1] + 0.1 * sy)),
            None => (f[0], g.sample(edge[0] + 0.1, 0.0)),
        };
        let speed = self.carrier.speed();
        let proprio = [
            edge[2] - ground,
            edge[2] - target.at(edge[0]),
            self.carrier.pitch(),
            rates[0],
            rates[1],
            speed / c.speed_m_s,
            fx.max(0.0) / p,
            fx / p,
            f[2] / p,
            self.carrier.mean_slip(),
        ];
        for (k, v) in proprio.into_iter().enumerate() {
            out[base + k] = clip(v);
        }
        if let Some(site) = &c.site {
            let place = |v: f64, r: [f64; 2]| (2.0 * v - r[0] - r[1]) / (r[1] - r[0]);
            let belts = self.carrier.belts().unwrap_or([0.0; 2]);
            let scale = self.carrier.top_belt_speed() / c.speed_m_s;
            let [chassis_pitch, chassis_roll] = self.carrier.attitude();
            let more = [
                cy,
                sy,
                place(edge[0], site.site_x_m),
                place(edge[1], site.site_y_m),
                belts[0] * scale,
                belts[1] * scale,
                chassis_pitch,
                chassis_roll,
            ];
            for (k, v) in more.into_iter().enumerate() {
                out[base + PROPRIO_LEN + k] = clip(v);
            }
        }
    }

    /// The edge's position, m.
    pub fn edge(&self) -> [f64; 3] {
        self.carrier.edge()
    }

    /// Env steps a blade at the commanded speed needs to cross the lane.
    pub fn lane_steps(&self) -> usize {
        let c = &self.config;
        let step_m = c.speed_m_s * self.world.scene.dt_s * c.frame_skip as f64;
        ((c.lane_end_x_m - c.lane_start_x_m) / step_m).ceil() as usize
    }
}
