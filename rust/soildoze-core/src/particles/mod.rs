//! Soil particles: the disturbed soil of the hybrid heightfield-particle model (seed,
//! "Particles"; Holz 2009, 2014).
//!
//! Soil the blade carves becomes particles in front of the blade, in the slice it came
//! from; particles collide with the height grid, the blade and each other, with friction
//! and cohesion taken from the soil material at its loose void ratio; the particles in
//! front of a slice make its surcharge `Q`; particles at rest on the grid merge back into
//! it as loose soil, and particles that leave the grid's domain are counted as spilled.
//!
//! The solver is position based (Macklin et al. 2014, "Unified particle physics"; Holz
//! 2014, "Parallel Particles"): per substep, gravity and a prediction, two stabilising
//! passes that remove overlaps without adding velocity, then Gauss-Seidel passes over the
//! contacts (particle pairs found anew each substep over the particles sorted by cell,
//! `neighbours`; the grid as a local plane under each particle; the blade as a moving
//! box), each with Coulomb friction on the substep's relative displacement; velocities are
//! the positions' differences. Every loop runs in a fixed order (the particles' and the
//! search's, which depend on the positions and the previous order only), so the same
//! inputs give the same bits; the pairs are solved in waves that share no particle, which
//! gives the search's order's results bit for bit without a chain of dependent pairs. A
//! step allocates nothing once its buffers have grown (but to cull at the particle limit).
//! Cost is linear in the number of particles.
//!
//! Two-way with the blade: each blade contact's correction of a substep, times the
//! particle's mass over the substep, is the impulse the blade gives that particle (the
//! velocity is the motion over the substep). The step sums them, and their moments about
//! the cutting edge, into [`ParticleReport`]; the world gives the blade the equal and
//! opposite force, impulse / dt (`SoilWorld::step`), so the blade feels the soil it shoves
//! (Newton's third law per step). Only the blade contacts count: the ground's friction on
//! a shoved heap reaches the blade through the particles pressed against it.
//!
//! Friction (a departure from one friction per material): between particles it is the
//! friction at which a poured pile of them stands at the soil's angle of repose (Repose,
//! below; these particles do not roll); on the grid it is `ground_friction_scale`
//! tan(phi) (1), the soil's own: the grid is the soil's continuum, a particle sliding on it
//! shears soil on soil, and its smooth bilinear surface has no grains to interlock with
//! (the pairs' geometry interlocks, so they need less). The particle-grid and
//! particle-blade contacts, not the pairs, decide what a heap shoved along the ground
//! resists with: a blade skimming 5.1 kN of 25 mm sand particles (2 x 2) feels 0.27
//! tan(phi) W, and 0.44 at the task's 0.07 m, 1 x 1 (`tests/particles.rs`; with the pairs'
//! friction on the grid too it was 0.29 at the task's settings, CHANGELOG.md). The grid's
//! friction barely moves poured piles (8 seeds: sand 34.9 to 35.7, gravel 36.6 to 36.5 deg
//! under the pairs' former friction). Over a slice's FEE wedge
//! top (the length the blade asked `Q` over) the grid's soil is the wedge, which moves
//! with the blade: the ground contacts there take friction against the blade's motion
//! (the wedge's, taken as the blade's), so the surcharge rides on the wedge as the pile
//! model's does; against the still grid, tan(phi) held it back and heaped it over the
//! wedge (`Q` 1.20x the pile model's on the 0.1 m cut, blade force 1.11x; 1.04x and 1.03x
//! riding). Two passes transmit only part of the resistance of a heap 20 particles deep
//! to the blade: at 25 mm, 2 substeps x 4 passes, the skimming blade feels 0.33 tan(phi) W.
//!
//! Repose (issue 20): the particles are the disturbed soil, the clods and grains the
//! blade broke loose, and a heap of them should stand at the soil's
//! `angle_of_repose_deg` `alpha`, as the grid's disturbed soil does under erosion. Poured
//! piles of 3,000 particles (1.2 to 1.4 m high) at SoilDozeParticles-v0's settings (0.07 m,
//! 1 substep x 1 pass; `tests/particles.rs`' `pour`), 6 to 12 seeds each:
//!
//! - Cohesionless, the flank rises with the pairs' friction `mu` as `tan(theta) =
//!   tan(28.9 deg) + 1.31 mu` (`frictionless_repose_deg`, `repose_friction_gain`; fitted
//!   to 28.8, 31.5, 34.0, 37.8, 39.4, 40.8 deg at mu 0 to 0.25 in steps of 0.05, 12 seeds
//!   from 100 each, with the contacts in the order of the search that finds them anew
//!   each substep; 28.3 deg, and 28.1 to 40.4, in the former neighbour list's order; at
//!   25 mm, 2 x 2, 27.1, 34.9, 39.1 at mu 0, 0.12, 0.2 in that order): frictionless
//!   particles stand at 29 deg by their packing alone. The line holds to a degree up to
//!   mu 0.25; beyond it bends down (42.7 deg at 0.3, 48.5 at 0.5, the former order).
//! - The pairs' former friction, 0.2 tan(phi_loose), squeezed the presets' loose phi
//!   (18 to 36 deg) into mu 0.065 to 0.145, piles at 32.9 to 36.5 deg: sand 35.5 against
//!   its 33, gravel 36.5 against 38, loam and clay without cohesion 34.2 and 32.9 against
//!   36 and 40.
//! - The former cohesive pull, the loose soil's cohesion `c(e_max)` over `pi r^2` (3 kPa,
//!   1.3 g per loam particle; 12 kPa, 5.1 g per clay one), added 12 and 15 deg (46.0 and
//!   47.9). That cohesion is the intact soil's at its loosest, and by Culmann a face of it
//!   stands vertical up to `H_c = 4 c / gamma tan(45 deg + phi / 2)`: 1.28 m of loam and
//!   4.4 m of clay, as tall as the heaps or taller, so they stood steep. Disturbed soil has
//!   lost those bonds (the cut broke them between the clods): inverting Culmann, a 1.3 m
//!   heap of the loose `phi` stands at `alpha` with `c_d = gamma H (1 - cos(alpha - phi)) /
//!   (4 sin(alpha) cos(phi))`, 0.14 kPa for loam and 0.59 kPa for clay (5 % of `c(e_max)`),
//!   whose critical heights, 0.06 and 0.21 m, are half a particle and a pair: at the scale of
//!   the heaps what holds disturbed soil is the clods' interlock, which the repose
//!   measures. A pull of that `c_d` on top of friction at `alpha` still raised the piles
//!   2.2 (loam) and 3.3 (clay) deg: at every contact it holds a particle against its
//!   weight, wherever it is on the flank.
//!
//! So the pairs carry the repose as friction, the relation above inverted at `alpha`
//! ([`pair_friction`]: sand 0.074, loam 0.133, gravel 0.175, clay 0.219), and no cohesion,
//! the same for every heap height as the grid's disturbed soil (erosion's repose rule).
//! Measured at the task's settings, 24 seeds (9 to 20, 200 to 211): sand 33.2, gravel
//! 38.9, loam 35.9, clay 39.9 deg (repose 33, 38, 36, 40; sd 1.2 to 1.5 deg a pour),
//! single pours within 3.6 deg.
//! Departure: a heap of loose soil with its `c_d` stands steeper than `alpha` below
//! 1.3 m and shallower above; these heaps stand at `alpha` at any height, and
//! cohesive particles do not clump. Cohesion stays where the soil is intact: the grid's
//! FEE and erosion's cohesive limit.
//!
//! Volume: every particle carries an exact solid volume and a material. Carved solids
//! wait per slice and material until they make a full particle (`4/3 pi r^3 / packing`
//! of bulk at the material's loose void ratio); what waits is counted in the ledger, and
//! a slice that carves nothing in a step spawns what waits as one smaller particle.

// The kernels index several per-particle arrays (and xyz components) in one loop.
#![allow(clippy::needless_range_loop)]

mod contacts;
mod merge;
pub mod neighbours;
mod spawn;
mod surcharge;

use crate::config::{Cull, ParticlesConfig};
use crate::rng::Rng;
use crate::soil::state::GRAVITY;
use crate::soil::SceneMaterial;
use crate::terrain::grid::{CellRect, Grid};
use crate::tool::blade::{Blade, BladePose};
use crate::tool::surcharge::Surcharge;
use contacts::ground_plane;
use neighbours::CellGrid;

/// Packing fraction of the particles' random loose packing: a particle stands for
/// `4/3 pi r^3 / PACKING` of bulk soil.
pub const PACKING: f64 = 0.6;

/// Per-material particle constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleMaterial {
    /// Solid volume of a full particle, m^3.
    pub solid: f64,
    /// Void ratio the particle's soil has (and takes back into the grid).
    pub void_ratio: f64,
    /// Contact friction coefficient between particles: the friction at which a poured
    /// pile of them stands at the soil's angle of repose (`(tan(alpha) -
    /// tan(frictionless_repose_deg)) / repose_friction_gain`, at least 0; module docs).
    pub friction: f64,
    /// Contact friction coefficient against the grid: `ground_friction_scale` tan(phi) at
    /// the loose void ratio (soil sliding on soil; module docs).
    pub ground_friction: f64,
    /// Friction coefficient against the blade: tan(delta), the soil-tool friction the FEE
    /// uses (the scene's override or the material's).
    pub tool_friction: f64,
    /// Weight per solid volume, N/m^3.
    pub unit_weight: f64,
}

/// The blade as the particles see it: a plate `height` up the face, `width` across and
/// `thickness` behind the face, at a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BladeBox {
    /// The pose.
    pub pose: BladePose,
    /// Face length, m.
    pub height: f64,
    /// Width, m.
    pub width: f64,
    /// Plate thickness, m.
    pub thickness: f64,
}

impl BladeBox {
    /// The plate of `blade` that the particles collide with, at `pose`.
    pub fn of(blade: &Blade, pose: &BladePose) -> Self {
        Self { pose: *pose, height: blade.height, width: blade.width, thickness: blade.thickness }
    }

    fn frame(&self) -> ([f64; 3], [f64; 3], [f64; 3], [f64; 3]) {
        let p = &self.pose;
        let f = p.forward();
        let (s, c) = p.angle.sin_cos();
        let up = p.face();
        let lat = p.lateral();
        (p.edge, up, [lat[0], lat[1], 0.0], [s * f[0], s * f[1], c])
    }

    fn lerp(a: &BladeBox, b: &BladeBox, t: f64) -> BladeBox {
        let l = |x: f64, y: f64| x + (y - x) * t;
        BladeBox {
            pose: BladePose {
                edge: [
                    l(a.pose.edge[0], b.pose.edge[0]),
                    l(a.pose.edge[1], b.pose.edge[1]),
                    l(a.pose.edge[2], b.pose.edge[2]),
                ],
                yaw: l(a.pose.yaw, b.pose.yaw),
                angle: l(a.pose.angle, b.pose.angle),
            },
            ..*b
        }
    }
}

/// What the particles did in one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleReport {
    /// Particles spawned.
    pub spawned: usize,
    /// Particles merged into the grid (at rest or over the limit).
    pub merged: usize,
    /// Particles that left the domain.
    pub spilled: usize,
    /// Impulse of the blade on the particles over the step, world, N s: the blade
    /// contacts' corrections times the particles' masses over the substep, summed over
    /// every pass of every substep ([`ParticleReport::contact_impulse`]), less in each
    /// slice the share of the particles whose weight the slice's FEE already carries as
    /// its surcharge `Q` (module docs). The blade receives its negative (`SoilWorld::step`).
    pub blade_impulse: [f64; 3],
    /// Angular impulse, about the cutting edge's centre at the step's end, of the
    /// particles' force on the blade, world, N m s (each contact at its point on the plate),
    /// with the same shares left out as `blade_impulse`.
    pub blade_moment: [f64; 3],
    /// Everything the blade's contacts gave the particles over the step, N s (what they
    /// received: Newton's third law holds for it contact by contact).
    pub contact_impulse: [f64; 3],
    /// Mean force of the blade on the particles, world, N: `blade_impulse / dt`.
    pub blade_force: [f64; 3],
    /// The cells of the grid that changed (merges).
    pub changed: CellRect,
}

impl Default for ParticleReport {
    fn default() -> Self {
        Self {
            spawned: 0,
            merged: 0,
            spilled: 0,
            blade_impulse: [0.0; 3],
            blade_moment: [0.0; 3],
            contact_impulse: [0.0; 3],
            blade_force: [0.0; 3],
            changed: CellRect::EMPTY,
        }
    }
}

/// The particle system.
#[derive(Clone, Debug)]
pub struct Particles {
    /// Its options.
    pub config: ParticlesConfig,
    /// Per-material constants, in the scene's strata order.
    pub materials: Vec<ParticleMaterial>,
    /// Positions, m.
    pub pos: Vec<[f64; 3]>,
    /// Velocities, m/s.
    pub vel: Vec<[f64; 3]>,
    /// Solid volume carried, m^3.
    pub solid: Vec<f64>,
    /// Material index.
    pub material: Vec<u16>,
    /// Time at rest on the grid, s.
    rest: Vec<f64>,
    /// Spawn order (for oldest-first culling).
    birth: Vec<u64>,
    next_birth: u64,
    prev: Vec<[f64; 3]>,
    /// Ground plane under each particle for the current substep: (x, y, height, dh/dx,
    /// dh/dy) at (x, y) of the prediction, and `1 / |(-dh/dx, -dh/dy, 1)|`.
    ground: Vec<[f64; 6]>,
    /// Per particle for the current substep: over a slice's FEE wedge top, where the grid's
    /// soil moves with the blade, by `wedge_move` over the substep (module docs).
    riding: Vec<bool>,
    wedge_move: [f64; 3],

    /// Solids waiting to become particles, per slice and material, m^3.
    pending: Vec<f64>,
    /// Slices that carved this step.
    fed: Vec<bool>,
    slices: usize,
    spilled: f64,
    /// Per substep, the pairs within the contact range at the prediction, with the first
    /// particle's share of a push (the mass scaling by height) and the pair's friction.
    pairs: Vec<Pair>,
    /// Per substep, the particles near the blade's plate.
    near_blade: Vec<u32>,
    /// The mass scaling's logistic, tabulated ([`stack_table`]).
    stack_table: Vec<f64>,

    rng: Rng,
    /// Per slice, the weight in front of it binned by distance ahead of the edge.
    q_bins: Vec<f64>,
    q_bin: f64,
    q_slice_width: f64,
    /// The last step's report.
    pub last: ParticleReport,
    spawned_now: usize,
    /// Scratch for reordering and merging.
    scratch: Scratch,
    /// Per slice, the blade contacts' impulse on the particles this step (N s) and its
    /// angular impulse about the edge (the particles on the blade, N m s), and within the
    /// current substep the mass times correction (kg m) and its moment (kg m^2).
    slice_impulse: Vec<[f64; 6]>,
    slice_push: Vec<[f64; 6]>,
    /// Per slice, the FEE wedge's top length the blade asked `Q` over this step, m (0 when
    /// it asked none); the particles there are the blade's surcharge.
    wedge_tops: WedgeTops,
}

/// The wedge tops the blade reads `Q` over ([`Surcharge::surcharge`] takes `&self`): f64
/// bits in atomics, so the particles stay `Sync`.
#[derive(Debug, Default)]
struct WedgeTops(Vec<std::sync::atomic::AtomicU64>);

impl Clone for WedgeTops {
    fn clone(&self) -> Self {
        Self((0..self.0.len()).map(|k| std::sync::atomic::AtomicU64::new(self.get(k).to_bits())).collect())
    }
}

impl WedgeTops {
    fn new(n: usize) -> Self {
        Self((0..n).map(|_| std::sync::atomic::AtomicU64::new(0)).collect())
    }
    fn get(&self, k: usize) -> f64 {
        f64::from_bits(self.0[k].load(std::sync::atomic::Ordering::Relaxed))
    }
    fn set(&self, k: usize, v: f64) {
        self.0[k].store(v.to_bits(), std::sync::atomic::Ordering::Relaxed);
    }
}

/// Reused buffers of the reorder and of the merge.
#[derive(Clone, Debug, Default)]
struct Scratch {
    keys: Vec<(u64, u32)>,
    sorted_keys: Vec<u64>,
    perm: Vec<u32>,
    f3: Vec<[f64; 3]>,
    f1: Vec<f64>,
    u16: Vec<u16>,
    u64: Vec<u64>,
    gone: Vec<bool>,
    cells: neighbours::Cells,
    found: Vec<(u32, u32)>,
    /// Per particle, the wave after its last pair's (`contact_pairs_within`).
    next_wave: Vec<u32>,
    /// Pairs per wave, then where each wave starts.
    waves: Vec<u32>,
    /// The pairs with their waves, in the search's order.
    unsorted: Vec<(u32, Pair)>,
}

/// Mass scaling of stacked pairs: a pair one diameter apart in height shares a push
/// `1 / (1 + e^-STACK_SCALE)` to the upper particle (0.9 for ln 9).
const STACK_SCALE: f64 = 2.197_224_577_336_219_6;

/// The logistic of the mass scaling tabulated over `-STACK_RANGE..STACK_RANGE` of its
/// argument in `STACK_STEPS` intervals, read by linear interpolation (within 7e-6 of it;
/// clamped beyond, where it is within 0.0025 of 0 or 1): no exponential per pair.
const STACK_RANGE: f64 = 6.0;
const STACK_STEPS: usize = 512;

/// The tabulated logistic `1 / (1 + e^-x)` (`STACK_RANGE`).
fn stack_table() -> Vec<f64> {
    (0..=STACK_STEPS)
        .map(|k| {
            let x = -STACK_RANGE + 2.0 * STACK_RANGE * k as f64 / STACK_STEPS as f64;
            1.0 / (1.0 + (-x).exp())
        })
        .collect()
}

/// The pairs' contact friction at which a poured pile stands at `repose_deg`: the measured
/// `tan(theta) = tan(frictionless_repose_deg) + repose_friction_gain * mu` inverted, at
/// least 0 (a repose below the frictionless pile's is out of reach; module docs).
pub fn pair_friction(config: &ParticlesConfig, repose_deg: f64) -> f64 {
    let base = config.frictionless_repose_deg.to_radians().tan();
    ((repose_deg.to_radians().tan() - base) / config.repose_friction_gain).max(0.0)
}

/// Stabilising passes per substep (before the `iterations` solving passes).
const STABILISING_PASSES: usize = 2;

/// Bins of the surcharge lookup per slice.
const Q_BINS: usize = 64;

/// Pairs closer than `2 r (1 + CONTACT_MARGIN)` at a substep's prediction are the ones its
/// passes check: a pass moves particles, so a pair just apart at the prediction may touch
/// in a later pass (0.1, the range the cohesive pull had, under which the repose
/// calibration was measured).
const CONTACT_MARGIN: f64 = 0.1;

/// A contact pair of a substep: particles `i < j` (indices into the sorted arrays), the
/// share of a push `i` takes (the mass scaling by height, `j` takes the rest) and the
/// pair's contact friction.
#[derive(Clone, Copy, Debug)]
struct Pair {
    i: u32,
    j: u32,
    share: f64,
    mu: f64,
}

impl Particles {
    /// An empty system for `slices` blade slices and the scene's materials.
    pub fn new(config: &ParticlesConfig, materials: &[SceneMaterial], slices: usize, rng: Rng) -> Self {
        let r = config.radius_m;
        let bulk = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3) / PACKING;
        let mats = materials
            .iter()
            .map(|m| {
                let e = m.loose_void_ratio;
                let props = m.material.properties(e);
                let solid = bulk / (1.0 + e);
                ParticleMaterial {
                    solid,
                    void_ratio: e,
                    friction: pair_friction(config, m.material.erosion.angle_of_repose_deg),
                    ground_friction: config.ground_friction_scale * props.friction_angle.tan(),
                    tool_friction: m.tool_friction_angle.tan(),
                    unit_weight: m.solid_unit_weight,
                }
            })
            .collect::<Vec<_>>();
        Self {
            config: config.clone(),
            pending: vec![0.0; slices * mats.len()],
            fed: vec![false; slices],
            materials: mats,
            pos: Vec::new(),
            vel: Vec::new(),
            solid: Vec::new(),
            material: Vec::new(),
            rest: Vec::new(),
            birth: Vec::new(),
            next_birth: 0,
            prev: Vec::new(),
            ground: Vec::new(),
            riding: Vec::new(),
            wedge_move: [0.0; 3],
            slices,
            spilled: 0.0,
            pairs: Vec::new(),
            near_blade: Vec::new(),
            stack_table: stack_table(),
            rng,
            q_bins: vec![0.0; slices * Q_BINS],
            q_bin: 1.0,
            q_slice_width: 1.0,
            last: ParticleReport::default(),
            spawned_now: 0,
            scratch: Scratch::default(),
            slice_impulse: vec![[0.0; 6]; slices],
            slice_push: vec![[0.0; 6]; slices],
            wedge_tops: WedgeTops::new(slices),
        }
    }

    /// Number of particles alive.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when no particle is alive.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Pairs within the contact range at the last substep (the solver's work per pass).
    pub fn contact_pairs(&self) -> usize {
        self.pairs.len()
    }

    /// Solids in particles and waiting to become particles, m^3 (the ledger's share).
    pub fn solid_total(&self) -> f64 {
        self.solid.iter().sum::<f64>() + self.pending.iter().sum::<f64>()
    }

    /// Solids that left the domain as particles, m^3.
    pub fn spilled(&self) -> f64 {
        self.spilled
    }

    /// Kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.vel
            .iter()
            .zip(&self.solid)
            .zip(&self.material)
            .map(|((v, s), &m)| {
                0.5 * s * self.materials[m as usize].unit_weight / GRAVITY
                    * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            })
            .sum()
    }

    /// Adds one particle (material `m`, `solid` m^3) at `p` with velocity `v`.
    pub fn push(&mut self, p: [f64; 3], v: [f64; 3], m: u16, solid: f64) {
        self.pos.push(p);
        self.prev.push(p);
        self.vel.push(v);
        self.solid.push(solid);
        self.material.push(m);
        self.rest.push(0.0);
        self.birth.push(self.next_birth);
        self.next_birth += 1;
    }

    /// One physics step of `dt` s: the particles move against the grid and the blade
    /// (from `blade_from` to `blade_to` over the step), then the ones at rest on the grid
    /// merge into it, the ones off its domain spill, and the count is brought to the
    /// limit. Returns what it did (also kept in `last`): the cells of the grid that changed
    /// and the blade's impulse on the particles, which the blade must receive back.
    pub fn step(
        &mut self,
        grid: &mut Grid,
        blade_from: Option<&BladeBox>,
        blade_to: Option<&BladeBox>,
        dt: f64,
    ) -> ParticleReport {
        let mut report =
            ParticleReport { spawned: std::mem::take(&mut self.spawned_now), ..Default::default() };
        // Moments are taken about one point for the whole step, the edge where it ends.
        let about = blade_to.map_or([0.0; 3], |b| b.pose.edge);
        if !self.pos.is_empty() {
            let subs = self.config.substeps;
            let h = dt / subs as f64;
            for sub in 0..subs {
                let blades = match (blade_from, blade_to) {
                    (Some(a), Some(b)) => Some((
                        BladeBox::lerp(a, b, sub as f64 / subs as f64),
                        BladeBox::lerp(a, b, (sub + 1) as f64 / subs as f64),
                    )),
                    (None, Some(b)) => Some((*b, *b)),
                    _ => None,
                };
                self.substep(grid, blades.as_ref(), about, h);
            }
        }
        self.sum_blade_impulse(&mut report);
        report.blade_force = report.blade_impulse.map(|j| j / dt);
        report.changed = self.merge_and_spill(grid, dt, &mut report);
        self.last = report;
        report
    }

    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    fn substep(&mut self, grid: &Grid, blades: Option<&(BladeBox, BladeBox)>, about: [f64; 3], h: f64) {
        let r = self.config.radius_m;
        let n = self.pos.len();
        // Predict.
        for i in 0..n {
            self.prev[i] = self.pos[i];
            let v = &mut self.vel[i];
            v[2] -= GRAVITY * h;
            for c in 0..3 {
                self.pos[i][c] += v[c] * h;
            }
        }
        // The pairs of the predicted positions within the contact range, from the
        // particles sorted by cell.
        let range = 2.0 * r * (1.0 + CONTACT_MARGIN);
        self.sort_by_cell(range);
        self.contact_pairs_within(range);
        // Ground planes under the particles.
        self.ground.clear();
        for p in &self.pos {
            let (z, gx, gy) = ground_plane(grid, p[0], p[1]);
            self.ground.push([p[0], p[1], z, gx, gy, 1.0 / (1.0 + gx * gx + gy * gy).sqrt()]);
        }

        if let Some((b0, b1)) = blades {
            self.particles_near_blade(b0, b1, r);
        }
        self.riding_on_wedges(blades, r);
        let iters = self.config.iterations;
        let stab = STABILISING_PASSES;
        // Mass times displacement of the blade's contacts, and its moment, per slice
        // (`slice_push`): over h, the impulse the blade gives the particles (a correction
        // moves the substep's end, so it adds corr / h to the velocity taken from the motion).
        for it in 0..stab + iters {
            // The first passes stabilise: they move the start positions too, so removing
            // an overlap adds no velocity.
            if it < stab {
                self.solve_pairs::<true>(r, h);
                self.solve_ground::<true>(r);
            } else {
                self.solve_pairs::<false>(r, h);
                self.solve_ground::<false>(r);
                if let Some((b0, b1)) = blades {
                    self.solve_blade(r, b0, b1, about);
                }
            }
        }
        // Velocities from the motion, damped and limited.
        let damp = (1.0 - self.config.damping_per_s * h).max(0.0);
        let vmax = self.config.max_speed_m_s;
        let sleep2 = self.config.sleep_speed_m_s * self.config.sleep_speed_m_s;
        for i in 0..n {
            let (p, q) = (self.pos[i], self.prev[i]);
            let mut v = [(p[0] - q[0]) / h * damp, (p[1] - q[1]) / h * damp, (p[2] - q[2]) / h * damp];
            let s2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            if s2 < sleep2 {
                // Sleeping (Macklin et al. 2014): a particle slower than the threshold
                // stays where it was, so the solver's residual does not make it creep.
                self.pos[i] = q;
                self.vel[i] = [0.0; 3];
                continue;
            }
            if s2 > vmax * vmax {
                let k = vmax / s2.sqrt();
                v = [v[0] * k, v[1] * k, v[2] * k];
            }
            self.vel[i] = v;
        }
        for (acc, push) in self.slice_impulse.iter_mut().zip(self.slice_push.iter_mut()) {
            for c in 0..6 {
                acc[c] += push[c] / h;
            }
            *push = [0.0; 6];
        }
    }

    /// Which particles lie over a slice's FEE wedge top (`riding`: within the top length
    /// the blade asked `Q` over this step, ahead of the edge and across the slice), and the
    /// wedge's motion over the substep, taken as the blade's (`wedge_move`).
    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    fn riding_on_wedges(&mut self, blades: Option<&(BladeBox, BladeBox)>, r: f64) {
        self.riding.clear();
        self.riding.resize(self.pos.len(), false);
        let Some((b0, b1)) = blades else { return };
        if (0..self.slices).all(|k| !(self.wedge_tops.get(k) > 0.0)) {
            return;
        }
        let pose = &b1.pose;
        let (f, lat) = (pose.forward(), pose.lateral());
        let w_s = b1.width / self.slices as f64;
        let half = 0.5 * b1.width;
        self.wedge_move = std::array::from_fn(|c| b1.pose.edge[c] - b0.pose.edge[c]);
        for (i, p) in self.pos.iter().enumerate() {
            let (dx, dy) = (p[0] - pose.edge[0], p[1] - pose.edge[1]);
            let along = dx * f[0] + dy * f[1];
            let across = dx * lat[0] + dy * lat[1] + half;
            if along < -r || across < 0.0 || across >= b1.width {
                continue;
            }
            let k = ((across / w_s) as usize).min(self.slices - 1);
            self.riding[i] = along <= self.wedge_tops.get(k);
        }
    }

    /// Sums the slices' blade impulses into `report`: all of it into `contact_impulse`;
    /// into `blade_impulse` and `blade_moment` each slice's less the share of the particles
    /// in front of it that lie over its FEE wedge's top, whose weight its `Q` carries. Clears
    /// the step's per-slice sums and wedge tops.
    fn sum_blade_impulse(&mut self, report: &mut ParticleReport) {
        for k in 0..self.slices {
            let j = std::mem::replace(&mut self.slice_impulse[k], [0.0; 6]);
            let l1 = self.wedge_tops.get(k);
            self.wedge_tops.set(k, 0.0);
            let bins = &self.q_bins[k * Q_BINS..(k + 1) * Q_BINS];
            let front: f64 = bins.iter().sum();
            let in_q =
                if l1 > 0.0 && front > 0.0 { (self.weight_over(k, l1) / front).clamp(0.0, 1.0) } else { 0.0 };
            for c in 0..3 {
                report.contact_impulse[c] += j[c];
                report.blade_impulse[c] += (1.0 - in_q) * j[c];
                report.blade_moment[c] += (1.0 - in_q) * j[3 + c];
            }
        }
    }

    /// The pairs within `range` at the predicted positions (`pos`, sorted by cells of
    /// `range`, their keys in `scratch.sorted_keys`), with their shares of a push and
    /// contact friction, in the neighbour search's fixed order.
    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    fn contact_pairs_within(&mut self, range: f64) {
        let d0 = 2.0 * self.config.radius_m;
        let to_table = STACK_STEPS as f64 / (2.0 * STACK_RANGE);
        let table = &self.stack_table;
        let s = &mut self.scratch;
        s.cells.of(&s.sorted_keys);
        s.found.clear();
        s.cells.pairs_within(&self.pos, range, &mut s.found);
        let (prev, material, materials) = (&self.prev, &self.material, &self.materials);
        // Each pair's wave: the first after every earlier pair of either particle's. Pairs
        // of a wave share no particle, so solving the waves in turn, each in the search's
        // order, gives the passes the same results bit for bit as the search's order
        // (a pair's correction moves only its own two particles), with no chain of
        // dependent pairs for the processor to wait on.
        let n = self.pos.len();
        s.next_wave.clear();
        s.next_wave.resize(n, 0);
        s.waves.clear();
        s.unsorted.clear();
        for &(a, b) in &s.found {
            let (i, j) = (a as usize, b as usize);
            let w = s.next_wave[i].max(s.next_wave[j]);
            s.next_wave[i] = w + 1;
            s.next_wave[j] = w + 1;
            if s.waves.len() <= w as usize {
                s.waves.push(0);
            }
            s.waves[w as usize] += 1;
            let dz = prev[i][2] - prev[j][2];
            let u = ((STACK_SCALE * dz / d0).clamp(-STACK_RANGE, STACK_RANGE) + STACK_RANGE) * to_table;
            let k = (u as usize).min(STACK_STEPS - 1);
            let share = table[k] + (table[k + 1] - table[k]) * (u - k as f64);
            let mu =
                0.5 * (materials[material[i] as usize].friction + materials[material[j] as usize].friction);
            s.unsorted.push((w, Pair { i: a, j: b, share, mu }));
        }
        // Stable counting sort by wave.
        let mut start = 0;
        for c in s.waves.iter_mut() {
            let k = *c;
            *c = start;
            start += k;
        }
        self.pairs.clear();
        self.pairs.resize(s.unsorted.len(), Pair { i: 0, j: 0, share: 0.0, mu: 0.0 });
        for &(w, pair) in &s.unsorted {
            let at = &mut s.waves[w as usize];
            self.pairs[*at as usize] = pair;
            *at += 1;
        }
    }

    /// Sorts the particles by the cell of size `cell` they are in (z, then y, then x; in
    /// the previous order within a cell): neighbours lie near each other in memory, and a
    /// row of cells is a run of the order (`neighbours`). Stable, so the order depends on
    /// the positions and the previous order only. Leaves the sorted keys in
    /// `scratch.sorted_keys`.
    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    fn sort_by_cell(&mut self, cell: f64) {
        let grid = CellGrid::new(cell);
        let s = &mut self.scratch;
        s.keys.clear();
        s.keys.extend(self.pos.iter().enumerate().map(|(i, p)| (grid.key(p), i as u32)));
        s.sorted_keys.clear();
        // By key, then index: the stable order, without a stable sort's buffer.
        if neighbours::sort_keys(&mut s.keys) {
            s.perm.clear();
            s.perm.extend(s.keys.iter().map(|k| k.1));
            let perm = &s.perm;
            permute(&mut self.pos, perm, &mut s.f3);
            permute(&mut self.prev, perm, &mut s.f3);
            permute(&mut self.vel, perm, &mut s.f3);
            permute(&mut self.solid, perm, &mut s.f1);
            permute(&mut self.rest, perm, &mut s.f1);
            permute(&mut self.material, perm, &mut s.u16);
            permute(&mut self.birth, perm, &mut s.u64);
        }
        s.sorted_keys.extend(s.keys.iter().map(|k| k.0));
    }

    /// The particles within reach of the blade's plate over the substep (from `b0` to
    /// `b1`), in index order.
    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    fn particles_near_blade(&mut self, b0: &BladeBox, b1: &BladeBox, r: f64) {
        let (e, up, lat, nrm) = b1.frame();
        let moved = {
            let e0 = b0.pose.edge;
            ((e[0] - e0[0]).powi(2) + (e[1] - e0[1]).powi(2) + (e[2] - e0[2]).powi(2)).sqrt()
        };
        // The passes move a particle by at most a few radii in a substep.
        let m = 2.0 * r + moved;
        let half = 0.5 * b1.width;
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        self.near_blade.clear();
        for (i, p) in self.pos.iter().enumerate() {
            let d = [p[0] - e[0], p[1] - e[1], p[2] - e[2]];
            let (u, l, w) = (dot(&d, &up), dot(&d, &lat), dot(&d, &nrm));
            if u < -m || u > b1.height + m || l.abs() > half + m || w > m || w < -b1.thickness - m {
                continue;
            }
            self.near_blade.push(i as u32);
        }
    }
}

/// Reorders `v` as `v[perm[k]]` for k in order, through `tmp`.
fn permute<T: Copy>(v: &mut Vec<T>, perm: &[u32], tmp: &mut Vec<T>) {
    tmp.clear();
    tmp.extend(perm.iter().map(|&i| v[i as usize]));
    std::mem::swap(v, tmp);
}

#[cfg(test)]
mod tests {
    use super::merge::deposit_bilinear;
    use super::*;
    use crate::terrain::grid::Layer;

    #[test]
    fn bilinear_deposit_adds_up_exactly() {
        for (x, y) in [(0.17, 0.23), (0.01, 0.01), (0.39, 0.2), (0.2, 0.2), (0.399, 0.399)] {
            let mut g = Grid::new(4, 4, 0.1, [0.0, 0.0], vec![-1.0; 16]);
            for i in 0..16 {
                g.push_layer(i, Layer { thickness: 1.0, void_ratio: 0.7, material: 0, disturbed: false });
            }
            let before = g.solid_volume();
            let (off, rect) = deposit_bilinear(&mut g, x, y, 1e-3, 0, 0.9);
            assert!(!rect.is_empty());
            assert!(((g.solid_volume() + off - before) - 1e-3).abs() < 1e-15, "{x} {y}");
        }
    }
}
