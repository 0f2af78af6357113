//! The soil world: the height grid, the scene's materials, a blade, its pile and the
//! subsystems the scene lists, stepped in the design's order (`docs/design.md`: blade
//! forces, carving, particles, pile, erosion, compaction). A subsystem the scene leaves out
//! is `None`: not allocated, not stepped.
//!
//! The blade's wrench of a step is the slices' (the FEE at this pose, and the sliding
//! friction of the pile beyond each wedge's top, `tool::pile`) plus, with particles, the
//! reaction of the particles the blade shoved during the step (`particles`): the loose soil
//! pushed along costs what it resists with, whichever carries it.

use crate::config::{CtlConfig, Scene};
use crate::error::SimResult;
use crate::particles::{BladeBox, Particles};
use crate::rng::Rng;
use crate::soil::{SceneMaterial, SoilMaterial};
use crate::terrain::compaction::{compact_cell, CompactionModel, Footprint};
use crate::terrain::erosion::{Erosion, ErosionMaterial, ErosionParams, NEIGHBOURS};
use crate::terrain::grid::{CellRect, Grid, Layer};
use crate::terrain::procgen;
use crate::terrain::profile::ProfileSampling;
use crate::tool::blade::{Blade, BladePose, BladeWrench, FeeSampling};
use crate::tool::pile::{Pile, PileSection};
use crate::tool::surcharge::{PileSurcharge, Surcharge};

/// The soil ledger: solid volume by where it is, m^3. `total` is constant over any run.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Ledger {
    /// Solids in the grid.
    pub grid: f64,
    /// Solids in the blade's pile.
    pub pile: f64,
    /// Solids in particles.
    pub particles: f64,
    /// Solids that left the domain.
    pub spilled: f64,
}

impl Ledger {
    /// Everything: grid + pile + particles + spilled.
    pub fn total(&self) -> f64 {
        self.grid + self.pile + self.particles + self.spilled
    }
}

/// Ground-truth maps of the top layer of every cell, row-major `(ny, nx)`.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PropertyMaps {
    /// Internal friction angle, rad.
    pub friction_angle: Vec<f64>,
    /// Cohesion, Pa.
    pub cohesion: Vec<f64>,
    /// Moist unit weight, N/m^3.
    pub unit_weight: Vec<f64>,
    /// Void ratio.
    pub void_ratio: Vec<f64>,
    /// Relative density in [0, 1].
    pub relative_density: Vec<f64>,
    /// Material index (into the scene's strata order); -1 where only bedrock is left.
    pub material: Vec<i32>,
    /// 1 where the top layer is disturbed soil.
    pub disturbed: Vec<u8>,
}

/// The soil world of a scene.
#[derive(Clone, Debug)]
pub struct SoilWorld {
    /// The scene it was built from.
    pub scene: Scene,
    /// The scene's materials, in strata order.
    pub materials: Vec<SceneMaterial>,
    /// The height grid.
    pub grid: Grid,
    /// The blade.
    pub blade: Blade,
    /// The blade's surcharge pile.
    pub pile: Pile,
    spilled: f64,
    /// The erosion solver (it keeps the cells to visit: those next to whatever changed)
    /// and its parameters.
    erosion: Option<(Erosion, ErosionParams)>,
    compaction: Option<(Vec<CompactionModel>, Vec<SoilMaterial>)>,
    prev_pose: Option<BladePose>,
    /// Soil particles, when the scene has them.
    pub particles: Option<Particles>,
}

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StepReport {
    /// The soil's wrench (tool on soil, world; torque of the force on the blade about the
    /// cutting edge's centre): the slices' (FEE and the pile's sliding friction) plus the
    /// particles' reaction, `particles`.
    pub wrench: BladeWrench,
    /// The particles' share of `wrench`: the blade's impulse on them this step over dt
    /// (zero without particles).
    pub particles: BladeWrench,
    /// The pile's sliding friction summed over the slices, N along travel (in `wrench`).
    pub pile_drag: f64,
    /// Solids carved from the grid this step, m^3.
    pub carved: f64,
}

/// What building a scene's world reads from files, read and checked once
/// ([`SoilWorld::plan`]): the strata's materials and the machine whose blade the world
/// carries. A world built from it ([`SoilWorld::build`], [`SoilWorld::rebuild`]) cannot
/// fail on input: only the seed is left to choose.
#[derive(Clone, Debug)]
pub struct WorldPlan {
    materials: Vec<SceneMaterial>,
    machine: Option<CtlConfig>,
}

impl WorldPlan {
    /// The scene's machine (`[vehicle]`), when it has one.
    pub fn machine(&self) -> Option<&CtlConfig> {
        self.machine.as_ref()
    }

    /// The blade's width, height and thickness, m: the machine's, or the scene's without one.
    pub fn blade_size(&self, scene: &Scene) -> (f64, f64, f64) {
        match &self.machine {
            Some(cfg) => (cfg.blade.width_m, cfg.blade.height_m, cfg.blade.thickness_m),
            None => (scene.blade.width_m, scene.blade.height_m, scene.blade.thickness_m),
        }
    }
}

impl SoilWorld {
    /// Builds the world of `scene`, its terrain generated from `seed`. Relative paths to
    /// material files are taken from `base_dir`.
    pub fn new(scene: &Scene, seed: u64, base_dir: Option<&std::path::Path>) -> SimResult<Self> {
        Ok(Self::build(scene, &Self::plan(scene, base_dir)?, seed))
    }

    /// Reads and checks what a world of `scene` needs from files (its materials, its
    /// machine), relative paths from `base_dir`.
    pub fn plan(scene: &Scene, base_dir: Option<&std::path::Path>) -> SimResult<WorldPlan> {
        let materials: Vec<SceneMaterial> = crate::soil::scene_material::strata_materials(scene, base_dir)?
            .into_iter()
            .map(|m| SceneMaterial::new(m, scene))
            .collect();
        let machine = scene.vehicle.as_ref().map(|v| CtlConfig::load(&v.model)).transpose()?;
        Ok(WorldPlan { materials, machine })
    }

    /// The world of `scene` from its `plan`, its terrain generated from `seed`.
    pub fn build(scene: &Scene, plan: &WorldPlan, seed: u64) -> Self {
        let empty = Grid::new(0, 0, scene.grid.cell_size_m, scene.grid.origin_m, Vec::new());
        Self::assemble(scene, plan, seed, empty)
    }

    /// Makes this world the one [`Self::build`] gives for `scene`, `plan` and `seed`, bit
    /// for bit, in place: the subsystems it does not reuse are freed before the new ones
    /// are allocated, and the grid keeps its allocations (a column its room for layers), so
    /// a reset holds one world at a time, not two, and a grid of the same size allocates
    /// nothing. Should it panic part way, the world is unusable until rebuilt again.
    pub fn rebuild(&mut self, scene: &Scene, plan: &WorldPlan, seed: u64) {
        self.particles = None;
        self.erosion = None;
        self.compaction = None;
        let grid = std::mem::replace(&mut self.grid, Grid::new(0, 0, 1.0, [0.0; 2], Vec::new()));
        *self = Self::assemble(scene, plan, seed, grid);
    }

    /// The world of `scene` on `grid`'s storage (reshaped to the scene's).
    fn assemble(scene: &Scene, plan: &WorldPlan, seed: u64, mut grid: Grid) -> Self {
        let materials = plan.materials.clone();
        let (nx, ny) = scene.grid_size();
        let cell = scene.grid.cell_size_m;
        let origin = scene.grid.origin_m;
        let rng = Rng::new(seed);
        let surface = procgen::heights(&scene.terrain, nx, ny, cell, origin, rng.fork(1).next_u64());
        let lowest = surface.iter().copied().fold(f64::INFINITY, f64::min);
        let bedrock = lowest - scene.grid.bedrock_depth_m;
        grid.reset_flat(nx, ny, cell, origin, bedrock);
        // Strata from the top down; each cell's column is built bottom first.
        let strata: Vec<(f64, u16, f64)> = scene
            .soil
            .layers
            .iter()
            .zip(&materials)
            .enumerate()
            .map(|(k, (l, m))| {
                let rd = l.relative_density.unwrap_or(m.material.density.relative_density);
                (l.thickness_m.unwrap_or(f64::INFINITY), k as u16, m.material.void_ratio_at(rd))
            })
            .collect();
        let mut bounds = Vec::with_capacity(strata.len());
        for (i, &z) in surface.iter().enumerate() {
            bounds.clear();
            let mut top = z;
            for &(t, m, e) in &strata {
                let bottom = (top - t).max(bedrock);
                bounds.push((bottom, top, m, e));
                top = bottom;
            }
            if let Some(last) = bounds.last_mut() {
                last.0 = bedrock; // the last stratum reaches bedrock
            }
            grid.push_layers(
                i,
                bounds.iter().rev().map(|&(bottom, top, m, e)| Layer {
                    thickness: top - bottom,
                    void_ratio: e,
                    material: m,
                    disturbed: false,
                }),
            );
        }
        drop(surface);
        let b = &scene.blade;
        let f = &scene.fee;
        let spacing = if f.sample_spacing_m > 0.0 { f.sample_spacing_m } else { cell };
        let start = if f.profile_start_m > 0.0 { f.profile_start_m } else { 1.5 * cell };
        let sampling = FeeSampling {
            profile: ProfileSampling {
                start,
                spacing,
                cutoff: f.cutoff_distance_m.max(start + spacing),
                lambda: f.weight_lambda,
            },
            steps: f.sampling_steps as u64,
            min_distance: f.min_sampling_distance_m,
            keep_alive: f.keep_alive,
            keep_alive_separation: f.keep_alive_separation_m,
        };
        // A machine's blade has the machine's geometry; the scene still sets the slicing.
        let (width, height, thickness) = plan.blade_size(scene);
        let blade = Blade::new(width, height, thickness, b.slices, sampling, materials[0].heuristics.filter);
        let erosion = scene.erosion.as_ref().map(|e| {
            let params = ErosionParams::new(e.max_iterations, e.rate).expect("validated by the scene");
            // Material k is stratum k: its undisturbed soil is at that stratum's void ratio.
            let mats = materials.iter().zip(&strata).map(|(m, s)| ErosionMaterial::new(&m.material, s.2));
            (Erosion::new(nx, ny, mats.collect()), params)
        });
        let compaction = scene.compaction.as_ref().map(|_| {
            let mats: Vec<SoilMaterial> = materials.iter().map(|m| m.material.clone()).collect();
            (mats.iter().map(CompactionModel::from_material).collect(), mats)
        });
        let particles =
            scene.particles.as_ref().map(|c| Particles::new(c, &materials, b.slices, rng.fork(4)));
        Self {
            particles,
            scene: scene.clone(),
            pile: Pile::new(b.slices, materials.len()),
            materials,
            grid,
            blade,
            spilled: 0.0,
            erosion,
            compaction,
            prev_pose: None,
        }
    }

    /// True when the scene has erosion.
    pub fn has_erosion(&self) -> bool {
        self.erosion.is_some()
    }

    /// True when the scene has compaction.
    pub fn has_compaction(&self) -> bool {
        self.compaction.is_some()
    }

    /// The soil ledger now.
    pub fn ledger(&self) -> Ledger {
        Ledger {
            grid: self.grid.solid_volume(),
            pile: self.pile.total(),
            particles: self.particles.as_ref().map_or(0.0, Particles::solid_total),
            spilled: self.spilled + self.particles.as_ref().map_or(0.0, Particles::spilled),
        }
    }

    /// One physics step of the blade at `pose` moving at `velocity` (world, m/s).
    pub fn step(&mut self, pose: BladePose, velocity: [f64; 3]) -> StepReport {
        if let Some(particles) = &mut self.particles {
            particles.update_surcharge(&BladeBox::of(&self.blade, &pose));
        }
        let pile = PileSurcharge {
            pile: &self.pile,
            materials: &self.materials,
            slice_width: self.blade.slice_width(),
        };
        let surcharge: &dyn Surcharge = match &self.particles {
            // With particles: the weight of the particles over the wedge's top.
            Some(particles) => particles,
            None => &pile,
        };
        let wrench = self.blade.soil_forces(&pose, velocity, &self.grid, &self.materials, surcharge);
        let pile_drag = self.blade.slices.iter().map(|s| s.diag.pile_drag).sum();
        let mut reaction = BladeWrench::default();
        let prev = self.prev_pose.unwrap_or(pose);
        let f = pose.forward();
        let travel = ((pose.edge[0] - prev.edge[0]) * f[0] + (pose.edge[1] - prev.edge[1]) * f[1]).max(0.0);
        let carved = self.carve(&pose, travel);
        if let Some(particles) = &mut self.particles {
            let (from, to) = (BladeBox::of(&self.blade, &prev), BladeBox::of(&self.blade, &pose));
            let depths: Vec<f64> = self.blade.slices.iter().map(|s| s.diag.depth).collect();
            particles.spawn(&to, &depths);
            let dt = self.scene.dt_s;
            let report = particles.step(&mut self.grid, Some(&from), Some(&to), dt);
            // Newton's third law: the blade receives what it gave the particles this step,
            // as a force over the step (tool on soil: the blade's impulse on them over dt)
            // and the moment of their force on it about the edge. It joins this step's
            // wrench, not the next one's: the carriers read the wrench only after `step`
            // returns, so the reaction of the sweep from the last pose to this one reaches
            // them with the FEE of this pose and no lag, the step's report balances its own
            // momentum exchange, and no reaction outlives a reset or a jump of the pose.
            reaction = BladeWrench {
                force: report.blade_impulse.map(|j| j / dt),
                torque: report.blade_moment.map(|m| m / dt),
            };
            self.mark_dirty(report.changed);
        }
        self.move_pile(&pose, travel, velocity);
        // The blade's face holds the soil ahead of its edge and the plate the trench under
        // it: no slumping across the blade. Nothing to visit, nothing to hold.
        let held = match &self.erosion {
            Some((erosion, _)) if erosion.pending() > 0 => self.footprint_cells_band(
                &pose,
                self.blade.thickness + self.grid.cell_size(),
                self.grid.cell_size(),
            ),
            _ => Vec::new(),
        };
        if let Some((erosion, params)) = &mut self.erosion {
            for &(i, _) in &held {
                erosion.held_mut()[i] = true;
            }
            // The solver visits the cells marked since the last step (and what their slides
            // touch) in the order they were marked: reproducible.
            erosion.step(&mut self.grid, params);
            for &(i, _) in &held {
                erosion.held_mut()[i] = false;
            }
        }
        if let Some((models, mats)) = &self.compaction {
            // The blade's downward push on the soil (the slices' FEE; the particles' reaction
            // is on the face) bears on the ground through each cutting slice's wedge: over
            // the wedge's base, the failure plane's run `d cot(beta)` ahead of the edge,
            // across the slice; it spreads below as from that run by the cutting width.
            let w_s = self.blade.slice_width();
            let bearing: Vec<Option<(f64, f64)>> = self
                .blade
                .slices
                .iter()
                .map(|s| {
                    let (push, d, beta) = (-s.force[1], s.diag.depth, s.diag.beta);
                    (push > 0.0 && d > 0.0 && beta > 0.0).then(|| {
                        let run = d / beta.tan().max(1e-3);
                        (push / (w_s * run), run)
                    })
                })
                .collect();
            let width = bearing.iter().flatten().count() as f64 * w_s;
            let reach = bearing.iter().flatten().map(|b| b.1).fold(0.0, f64::max);
            if reach > 0.0 {
                let f = pose.forward();
                let mut settled = Vec::new();
                for (i, k) in self.footprint_cells_band(&pose, 0.0, reach) {
                    let Some((pressure, run)) = bearing[k] else { continue };
                    let (ix, iy) = (i % self.grid.nx(), i / self.grid.nx());
                    let [cx, cy] = self.grid.cell_center(ix, iy);
                    if (cx - pose.edge[0]) * f[0] + (cy - pose.edge[1]) * f[1] > run {
                        continue;
                    }
                    let footprint = Footprint::rectangle(run, width);
                    if compact_cell(&mut self.grid, i, pressure, footprint, models, mats) != 0.0 {
                        settled.push(i);
                    }
                }
                for i in settled {
                    if self.steep_next_to(i, &pose) {
                        let (ix, iy) = (i % self.grid.nx(), i / self.grid.nx());
                        self.mark_dirty(CellRect { ix0: ix, ix1: ix + 1, iy0: iy, iy1: iy + 1 });
                    }
                }
            }
        }
        self.prev_pose = Some(pose);
        let total = BladeWrench {
            force: std::array::from_fn(|c| wrench.force[c] + reaction.force[c]),
            torque: std::array::from_fn(|c| wrench.torque[c] + reaction.torque[c]),
        };
        StepReport { wrench: total, particles: reaction, pile_drag, carved }
    }

    /// Cells (index, slice) whose centres lie within `behind` m behind the edge and within
    /// the blade's width.
    fn footprint_cells(&self, pose: &BladePose, behind: f64) -> Vec<(usize, usize)> {
        self.footprint_cells_band(pose, behind, 0.0)
    }

    /// Cells (index, slice) whose centres lie from `behind` m behind the edge to `ahead` m
    /// ahead of it, within the blade's width.
    fn footprint_cells_band(&self, pose: &BladePose, behind: f64, ahead: f64) -> Vec<(usize, usize)> {
        let (f, lat) = (pose.forward(), pose.lateral());
        let half = 0.5 * self.blade.width;
        let (ex, ey) = (pose.edge[0], pose.edge[1]);
        let corners = [
            [ex + half * lat[0] + ahead * f[0], ey + half * lat[1] + ahead * f[1]],
            [ex - half * lat[0] + ahead * f[0], ey - half * lat[1] + ahead * f[1]],
            [ex + half * lat[0] - behind * f[0], ey + half * lat[1] - behind * f[1]],
            [ex - half * lat[0] - behind * f[0], ey - half * lat[1] - behind * f[1]],
        ];
        let (x0, x1) =
            corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, c| (a.0.min(c[0]), a.1.max(c[0])));
        let (y0, y1) =
            corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, c| (a.0.min(c[1]), a.1.max(c[1])));
        let rect = self.grid.rect_of(x0, x1, y0, y1);
        let w_s = self.blade.slice_width();
        let n = self.blade.slices.len();
        let mut out = Vec::new();
        for iy in rect.iy0..rect.iy1 {
            for ix in rect.ix0..rect.ix1 {
                let [cx, cy] = self.grid.cell_center(ix, iy);
                let (dx, dy) = (cx - ex, cy - ey);
                let s = dx * f[0] + dy * f[1];
                let l = dx * lat[0] + dy * lat[1];
                if s <= ahead && s >= -behind && l >= -half && l < half {
                    let k = (((l + half) / w_s) as usize).min(n - 1);
                    out.push((self.grid.index(ix, iy), k));
                }
            }
        }
        out
    }

    /// Carving (docs/design.md, step 5): the soil above the cutting edge in the strip the blade
    /// swept this step (its thickness plus its travel) leaves the grid for the pile of the
    /// slice it lies in. Returns the solids carved, m^3.
    fn carve(&mut self, pose: &BladePose, travel: f64) -> f64 {
        let cells = self.footprint_cells(pose, self.blade.thickness + travel);
        let z = pose.edge[2];
        let mut carved = 0.0;
        for (i, k) in cells {
            if self.grid.height(i) > z {
                carved += if let Some(particles) = &mut self.particles {
                    self.grid.cut_to(i, z, |m, s, _| particles.add_carved(k, m as usize, s))
                } else {
                    let pile = &mut self.pile;
                    self.grid.cut_to(i, z, |m, s, _| pile.add(k, m as usize, s))
                };
                // Only a cut that leaves a step steeper than any repose can erode: the
                // blade's ends and changes of its height, not the flat floor between.
                if self.erosion.is_some() && self.steep_next_to(i, pose) {
                    let (ix, iy) = (i % self.grid.nx(), i / self.grid.nx());
                    self.mark_dirty(CellRect { ix0: ix, ix1: ix + 1, iy0: iy, iy1: iy + 1 });
                }
            }
        }
        carved
    }

    /// Queues the cells of `rect` and their neighbours for erosion's next step.
    fn mark_dirty(&mut self, rect: CellRect) {
        if let Some((erosion, _)) = &mut self.erosion {
            if !rect.is_empty() {
                erosion.mark(rect.grown(1, self.grid.nx(), self.grid.ny()));
            }
        }
    }

    /// True when cell `i` differs from one of its 8 neighbours by more than the gentlest
    /// slope any soil stands at allows over their distance (1 or sqrt 2 cells), as erosion
    /// judges them. Neighbours ahead of the blade's edge do not count: the face holds that
    /// soil.
    fn steep_next_to(&self, i: usize, pose: &BladePose) -> bool {
        let Some((erosion, _)) = &self.erosion else { return false };
        let (nx, ny) = (self.grid.nx() as isize, self.grid.ny() as isize);
        let rise = self.grid.cell_size() * erosion.gentlest_tan();
        let h = self.grid.height(i);
        let (ix, iy) = ((i % self.grid.nx()) as isize, (i / self.grid.nx()) as isize);
        let f = pose.forward();
        NEIGHBOURS.iter().any(|&(dx, dy, dist)| {
            let (x, y) = (ix + dx, iy + dy);
            if x < 0 || y < 0 || x >= nx || y >= ny {
                return false;
            }
            let j = self.grid.index(x as usize, y as usize);
            if (self.grid.height(j) - h).abs() <= dist * rise {
                return false;
            }
            let [cx, cy] = self.grid.cell_center(x as usize, y as usize);
            (cx - pose.edge[0]) * f[0] + (cy - pose.edge[1]) * f[1] <= 0.0
        })
    }

    /// The pile's section in front of slice `k`, `None` when it holds no soil.
    pub fn pile_section(&self, k: usize) -> Option<PileSection> {
        self.pile.section(k, &self.materials, self.blade.slice_width())
    }

    /// Puts `solid` m^3 of material `m` as loose soil on the cell at world (x, y), or
    /// counts it as spilled when (x, y) is off the grid.
    fn deposit_at(&mut self, x: f64, y: f64, m: usize, solid: f64) {
        match self.grid.cell_at(x, y) {
            Some((ix, iy)) => {
                let i = self.grid.index(ix, iy);
                self.grid.deposit(i, solid, m as u16, self.materials[m].loose_void_ratio);
                self.mark_dirty(CellRect { ix0: ix, ix1: ix + 1, iy0: iy, iy1: iy + 1 });
            }
            None => self.spilled += solid,
        }
    }

    /// Moves the fraction `frac` of slice `k`'s pile to the ground: over a patch from
    /// `along.0` to `along.0 + along.1` ahead of (x, y) along `f` and `across` m to either
    /// side along `lat`, evenly or, where `taper` says so (along, across), thinning out
    /// towards +f and towards +lat like a windrow's free slope.
    #[allow(clippy::too_many_arguments)]
    fn pile_to_ground(
        &mut self,
        k: usize,
        frac: f64,
        (x, y): (f64, f64),
        (f, lat): ([f64; 2], [f64; 2]),
        along: (f64, f64),
        across: f64,
        taper: (bool, bool),
    ) {
        let cell = self.grid.cell_size();
        let n_a = ((along.1 / cell).ceil() as usize).max(1);
        let n_c = ((2.0 * across / cell).ceil() as usize).max(1);
        let (step_a, step_c) = (along.1 / n_a as f64, 2.0 * across / n_c as f64);
        let w_a = |j: usize| if taper.0 { (n_a - j) as f64 - 0.5 } else { 1.0 };
        let w_c = |i: usize| if taper.1 { (n_c - i) as f64 - 0.5 } else { 1.0 };
        let total: f64 = (0..n_a).map(w_a).sum::<f64>() * (0..n_c).map(w_c).sum::<f64>();
        let mut parts = Vec::new();
        self.pile.take_fraction(k, frac, |m, s| parts.push((m, s)));
        for (m, s) in parts {
            for j in 0..n_a {
                let a = along.0 + (j as f64 + 0.5) * step_a;
                for i in 0..n_c {
                    let c = -across + (i as f64 + 0.5) * step_c;
                    let share = s * w_a(j) * w_c(i) / total;
                    self.deposit_at(x + a * f[0] + c * lat[0], y + a * f[1] + c * lat[1], m, share);
                }
            }
        }
    }

    /// The pile's motion: soil evens out between slices, spills over the top behind the
    /// blade, leaves a windrow at each end as the blade advances, and is left on the
    /// ground when the blade lifts above it or backs away.
    fn move_pile(&mut self, pose: &BladePose, travel: f64, velocity: [f64; 3]) {
        let n = self.blade.slices.len();
        if self.pile.total() <= 0.0 {
            return;
        }
        let w_s = self.blade.slice_width();
        let cell = self.grid.cell_size();
        let (f, lat) = (pose.forward(), pose.lateral());
        // Lateral exchange, from a snapshot of the sections (no sweep-order bias).
        let ex = self.scene.pile.lateral_exchange;
        if ex > 0.0 && n > 1 {
            let areas: Vec<f64> = (0..n).map(|k| self.pile_section(k).map_or(0.0, |s| s.area)).collect();
            for k in 0..n - 1 {
                let (a, b) = (areas[k], areas[k + 1]);
                if a > b && a > 0.0 {
                    self.pile.transfer(k, k + 1, ex * 0.5 * (a - b) / a);
                } else if b > a && b > 0.0 {
                    self.pile.transfer(k + 1, k, ex * 0.5 * (b - a) / b);
                }
            }
        }
        let top = self.blade.height * pose.angle.sin();
        let back = self.blade.height * pose.angle.cos() + self.blade.thickness + 0.5 * cell;
        let backing = velocity[0] * f[0] + velocity[1] * f[1] < 0.0;
        for k in 0..n {
            let Some(PileSection { area, height: h, reach: b, .. }) = self.pile_section(k) else {
                continue;
            };
            let [x, y] = self.blade.slice_xy(pose, k);
            let depth = self.blade.slices[k].diag.depth;
            if backing || depth < -h {
                self.release_slice(k, x, y, f, b);
                continue;
            }
            // Spreading: the edge, above the ground by -depth, strikes the load off at its
            // height: the pile fills the strip the slice passed this step up to the edge.
            if self.scene.pile.spread_under_edge && travel > 0.0 && depth < 0.0 {
                let frac = (-depth * travel / area).min(1.0);
                self.pile_to_ground(k, frac, (x, y), (f, lat), (-travel, travel), 0.5 * w_s, (false, false));
            }
            // What is left after spreading (all of it without).
            let Some(PileSection { area, tan_repose: tan, reach: b, .. }) = self.pile_section(k) else {
                continue;
            };
            // Over the top: what stands above the blade falls behind it.
            let max_area = top * top / (2.0 * tan);
            if area > max_area {
                let frac = (area - max_area) / area;
                self.pile_to_ground(
                    k,
                    frac,
                    (x, y),
                    (f, lat),
                    (-back - cell, cell),
                    0.5 * w_s,
                    (false, false),
                );
            }
            // Over the ends: each end leaves a windrow of the pile's section per metre.
            if travel > 0.0 && (k == 0 || k == n - 1) {
                let side = if k == 0 { -1.0 } else { 1.0 };
                // The windrow's section spans the pile's reach b sideways, beside the end,
                // and is laid down where the blade is now.
                let out = 0.5 * w_s + 0.5 * b.max(cell);
                let at = (x + side * out * lat[0], y + side * out * lat[1]);
                let frac = (travel / w_s).min(1.0) * if n == 1 { 2.0 } else { 1.0 };
                // Tapering outwards (along side * lat): a triangular section at repose.
                let outward = [side * lat[0], side * lat[1]];
                self.pile_to_ground(
                    k,
                    frac.min(1.0),
                    at,
                    (f, outward),
                    (-0.5 * cell, cell),
                    0.5 * b.max(cell),
                    (false, true),
                );
            }
        }
    }

    /// Leaves slice `k`'s pile on the ground ahead of (x, y) as a windrow of reach `b`.
    fn release_slice(&mut self, k: usize, x: f64, y: f64, f: [f64; 2], b: f64) {
        let lat = [-f[1], f[0]];
        let half = 0.5 * self.blade.slice_width();
        self.pile_to_ground(k, 1.0, (x, y), (f, lat), (0.0, b), half, (true, false));
    }

    /// Leaves the whole pile on the ground ahead of the blade (the blade lifts away).
    pub fn release_pile(&mut self, pose: &BladePose) {
        let f = pose.forward();
        for k in 0..self.blade.slices.len() {
            if let Some(section) = self.pile_section(k) {
                let [x, y] = self.blade.slice_xy(pose, k);
                self.release_slice(k, x, y, f, section.reach);
            }
        }
    }

    /// The material index and properties of the top soil at world (x, y), if the cell is
    /// on the grid and not bare bedrock.
    pub fn soil_at(&self, x: f64, y: f64) -> Option<(usize, crate::soil::SoilProperties)> {
        let (ix, iy) = self.grid.cell_at(x, y)?;
        let l = self.grid.top(self.grid.index(ix, iy))?;
        let m = l.material as usize;
        Some((m, self.materials[m].material.properties(l.void_ratio)))
    }

    /// Compacts the cell at world (x, y) under a bearing `pressure` (Pa) of a strip
    /// footprint `width` m wide, when the scene has compaction.
    pub fn load_cell(&mut self, x: f64, y: f64, pressure: f64, width: f64) {
        let Some((models, mats)) = &self.compaction else { return };
        let Some((ix, iy)) = self.grid.cell_at(x, y) else { return };
        let i = self.grid.index(ix, iy);
        if compact_cell(&mut self.grid, i, pressure, Footprint::strip(width), models, mats) != 0.0 {
            self.mark_dirty(CellRect { ix0: ix, ix1: ix + 1, iy0: iy, iy1: iy + 1 });
        }
    }

    /// Compacts every cell whose centre lies in the `length` by `width` m rectangle centred
    /// at world `centre`, its length along heading `yaw`, under a bearing `pressure` (Pa)
    /// spread as from that rectangle (a track's footprint), when the scene has compaction.
    pub fn load_area(&mut self, centre: [f64; 2], yaw: f64, length: f64, width: f64, pressure: f64) {
        let Some((models, mats)) = &self.compaction else { return };
        if !(pressure > 0.0) {
            return;
        }
        let (s, c) = yaw.sin_cos();
        let (hl, hw) = (0.5 * length, 0.5 * width);
        let (ex, ey) = (hl * c.abs() + hw * s.abs(), hl * s.abs() + hw * c.abs());
        let rect = self.grid.rect_of(centre[0] - ex, centre[0] + ex, centre[1] - ey, centre[1] + ey);
        let footprint = Footprint::rectangle(length, width);
        let mut settled = Vec::new();
        for iy in rect.iy0..rect.iy1 {
            for ix in rect.ix0..rect.ix1 {
                let [x, y] = self.grid.cell_center(ix, iy);
                let (dx, dy) = (x - centre[0], y - centre[1]);
                let (u, v) = (dx * c + dy * s, -dx * s + dy * c);
                if u.abs() > hl || v.abs() > hw {
                    continue;
                }
                let i = self.grid.index(ix, iy);
                if compact_cell(&mut self.grid, i, pressure, footprint, models, mats) != 0.0 {
                    settled.push((ix, iy));
                }
            }
        }
        for (ix, iy) in settled {
            self.mark_dirty(CellRect { ix0: ix, ix1: ix + 1, iy0: iy, iy1: iy + 1 });
        }
    }

    /// Forgets the blade's motion history (a new run from a new pose).
    pub fn reset_blade(&mut self) {
        self.blade.reset();
        self.prev_pose = None;
    }

    /// Ground-truth maps of the top layer's properties.
    pub fn property_maps(&self) -> PropertyMaps {
        let n = self.grid.nx() * self.grid.ny();
        let mut p = PropertyMaps::default();
        for i in 0..n {
            match self.grid.top(i) {
                Some(l) => {
                    let m = &self.materials[l.material as usize].material;
                    let props = m.properties(l.void_ratio);
                    p.friction_angle.push(props.friction_angle);
                    p.cohesion.push(props.cohesion);
                    p.unit_weight.push(props.unit_weight);
                    p.void_ratio.push(l.void_ratio);
                    p.relative_density.push(props.relative_density);
                    p.material.push(l.material as i32);
                    p.disturbed.push(l.disturbed as u8);
                }
                None => {
                    p.friction_angle.push(0.0);
                    p.cohesion.push(0.0);
                    p.unit_weight.push(0.0);
                    p.void_ratio.push(0.0);
                    p.relative_density.push(0.0);
                    p.material.push(-1);
                    p.disturbed.push(0);
                }
            }
        }
        p
    }
}
