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
//! 2014, "Parallel Particles"): per substep, gravity and a prediction, one stabilising
//! pass that removes overlaps without adding velocity, then Gauss-Seidel passes over the
//! contacts (particle pairs from a spatial hash, the grid as a local plane under each
//! particle, the blade as a moving box), each with Coulomb friction on the substep's
//! relative displacement; velocities are the positions' differences. Every loop runs in
//! index order and the neighbour search is a counting sort, so the same inputs give the
//! same bits. Cost is linear in the number of particles.
//!
//! Volume: every particle carries an exact solid volume and a material. Carved solids
//! wait per slice and material until they make a full particle (`4/3 pi r^3 / packing`
//! of bulk at the material's loose void ratio); what waits is counted in the ledger, and
//! a slice that carves nothing in a step spawns what waits as one smaller particle.

// The kernels index several per-particle arrays (and xyz components) in one loop.
#![allow(clippy::needless_range_loop)]

pub mod hash;

use crate::config::{Cull, ParticlesConfig};
use crate::rng::Rng;
use crate::soil::state::GRAVITY;
use crate::soil::SceneMaterial;
use crate::terrain::grid::{CellRect, Grid};
use crate::tool::blade::{Blade, BladePose};
use crate::tool::surcharge::Surcharge;
use hash::SpatialHash;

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
    /// Contact friction coefficient: `friction_scale` tan(phi) at the loose void ratio.
    pub friction: f64,
    /// Cohesive pull between touching particles as an acceleration, m/s^2 (cohesion at the
    /// loose void ratio over a contact of pi r^2, per particle mass).
    pub cohesion_accel: f64,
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
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ParticleReport {
    /// Particles spawned.
    pub spawned: usize,
    /// Particles merged into the grid (at rest or over the limit).
    pub merged: usize,
    /// Particles that left the domain.
    pub spilled: usize,
    /// Force of the blade on the particles, world, N (from the blade contacts' impulses).
    pub blade_force: [f64; 3],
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
    /// Ground plane under each particle for the current substep: (height, dh/dx, dh/dy)
    /// at (x, y) of the prediction.
    ground: Vec<[f64; 5]>,
    /// Solids waiting to become particles, per slice and material, m^3.
    pending: Vec<f64>,
    /// Slices that carved this step.
    fed: Vec<bool>,
    slices: usize,
    spilled: f64,
    hash: SpatialHash,
    pairs: Vec<(u32, u32)>,
    /// Per pair, the first particle's share of a push (the mass scaling by height).
    shares: Vec<f64>,
    rng: Rng,
    /// Per slice, the weight in front of it binned by distance ahead of the edge.
    q_bins: Vec<f64>,
    q_bin: f64,
    q_slice_width: f64,
    /// The last step's report.
    pub last: ParticleReport,
    spawned_now: usize,
}

/// Mass scaling of stacked pairs: a pair one diameter apart in height shares a push
/// `1 / (1 + e^-STACK_SCALE)` to the upper particle (0.9 for ln 9).
const STACK_SCALE: f64 = 2.197_224_577_336_219_6;

/// Stabilising passes per substep (before the `iterations` solving passes).
const STABILISING_PASSES: usize = 2;

/// Bins of the surcharge lookup per slice.
const Q_BINS: usize = 64;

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
                let d = &m.material.density;
                let mass = solid * d.particle_density_kg_m3 * (1.0 + d.water_content);
                ParticleMaterial {
                    solid,
                    void_ratio: e,
                    friction: config.friction_scale * props.friction_angle.tan(),
                    cohesion_accel: props.cohesion * std::f64::consts::PI * r * r / mass,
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
            slices,
            spilled: 0.0,
            hash: SpatialHash::new(),
            pairs: Vec::new(),
            shares: Vec::new(),
            rng,
            q_bins: vec![0.0; slices * Q_BINS],
            q_bin: 1.0,
            q_slice_width: 1.0,
            last: ParticleReport::default(),
            spawned_now: 0,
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

    /// Carved solids of material `m` from slice `k`: they wait to become particles.
    pub fn add_carved(&mut self, k: usize, m: usize, solid: f64) {
        let n = self.materials.len();
        self.pending[k * n + m] += solid;
        self.fed[k] = true;
    }

    /// Turns the waiting solids into particles in front of the blade's face, each in
    /// its slice, spread over the face up to the cut `depth[k]` (m) above the edge.
    pub fn spawn(&mut self, blade: &BladeBox, depths: &[f64]) -> usize {
        let n = self.materials.len();
        let r = self.config.radius_m;
        let (edge, up, lat, normal) = blade.frame();
        let w_s = blade.width / self.slices as f64;
        let s = blade.pose.angle.sin().max(0.2);
        let mut spawned = 0;
        for k in 0..self.slices {
            let fed = std::mem::replace(&mut self.fed[k], false);
            let top = (depths.get(k).copied().unwrap_or(0.0).max(2.0 * r) / s).min(blade.height);
            let lo = -0.5 * blade.width + k as f64 * w_s;
            for m in 0..n {
                let full = self.materials[m].solid;
                loop {
                    let waiting = self.pending[k * n + m];
                    let amount = if waiting >= full {
                        full
                    } else if !fed && waiting > 0.0 {
                        waiting
                    } else {
                        break;
                    };
                    self.pending[k * n + m] = if amount == waiting { 0.0 } else { waiting - amount };
                    let a = self.rng.uniform(r.min(0.5 * top), top.max(r));
                    let l = lo + self.rng.uniform(r.min(0.5 * w_s), (w_s - r).max(0.5 * w_s));
                    let off = r * 1.05;
                    let p = [
                        edge[0] + a * up[0] + l * lat[0] + off * normal[0],
                        edge[1] + a * up[1] + l * lat[1] + off * normal[1],
                        edge[2] + a * up[2] + l * lat[2] + off * normal[2],
                    ];
                    self.push(p, [0.0; 3], m as u16, amount);
                    spawned += 1;
                    self.spawned_now += 1;
                }
            }
        }
        spawned
    }

    /// Bins the particles' weight in front of each blade slice (call before the FEE).
    pub fn update_surcharge(&mut self, blade: &BladeBox) {
        self.q_bins.fill(0.0);
        let r = self.config.radius_m;
        let pose = &blade.pose;
        let (f, lat) = (pose.forward(), pose.lateral());
        let w_s = blade.width / self.slices as f64;
        self.q_slice_width = w_s;
        // Bins reach the farthest a wedge top can: a few blade heights ahead.
        self.q_bin = 3.0 * blade.height.max(4.0 * r) / Q_BINS as f64;
        let half = 0.5 * blade.width;
        for ((p, &s), &m) in self.pos.iter().zip(&self.solid).zip(&self.material) {
            if p[2] + r < pose.edge[2] {
                continue;
            }
            let (dx, dy) = (p[0] - pose.edge[0], p[1] - pose.edge[1]);
            let along = dx * f[0] + dy * f[1];
            let across = dx * lat[0] + dy * lat[1] + half;
            if along < -r || across < 0.0 || across >= blade.width {
                continue;
            }
            let bin = ((along.max(0.0) / self.q_bin) as usize).min(Q_BINS - 1);
            let k = ((across / w_s) as usize).min(self.slices - 1);
            self.q_bins[k * Q_BINS + bin] += s * self.materials[m as usize].unit_weight;
        }
    }

    /// One physics step of `dt` s: the particles move against the grid and the blade
    /// (from `blade_from` to `blade_to` over the step), then the ones at rest on the grid
    /// merge into it, the ones off its domain spill, and the count is brought to the
    /// limit. Returns the cells of the grid that changed.
    pub fn step(
        &mut self,
        grid: &mut Grid,
        blade_from: Option<&BladeBox>,
        blade_to: Option<&BladeBox>,
        dt: f64,
    ) -> CellRect {
        let mut report =
            ParticleReport { spawned: std::mem::take(&mut self.spawned_now), ..Default::default() };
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
                self.substep(grid, blades.as_ref(), h, &mut report);
            }
        }
        let changed = self.merge_and_spill(grid, dt, &mut report);
        self.last = report;
        changed
    }

    fn substep(
        &mut self,
        grid: &Grid,
        blades: Option<&(BladeBox, BladeBox)>,
        h: f64,
        report: &mut ParticleReport,
    ) {
        let cfg = self.config.clone();
        let r = cfg.radius_m;
        let n = self.pos.len();
        // Predict.
        for i in 0..n {
            let v = &mut self.vel[i];
            v[2] -= GRAVITY * h;
            self.prev[i] = self.pos[i];
            for c in 0..3 {
                self.pos[i][c] += v[c] * h;
            }
        }
        // Neighbours and ground planes of the predicted positions.
        let range = 2.0 * r * (1.0 + cfg.cohesion_range);
        let cell = range.max(2.0 * r * 1.05);
        self.hash.build(&self.pos, cell);
        self.pairs.clear();
        self.hash.pairs(&self.pos, cell, &mut self.pairs);
        let d0 = 2.0 * r;
        self.shares.clear();
        for &(a, b) in &self.pairs {
            let dz = self.prev[a as usize][2] - self.prev[b as usize][2];
            self.shares.push(1.0 / (1.0 + (-STACK_SCALE * dz / d0).exp()));
        }
        self.ground.clear();
        for p in &self.pos {
            let (z, gx, gy) = ground_plane(grid, p[0], p[1]);
            self.ground.push([p[0], p[1], z, gx, gy]);
        }
        let iters = cfg.iterations;
        let stab = STABILISING_PASSES;
        let mut blade_impulse = [0.0; 3];
        for it in 0..stab + iters {
            // The first passes stabilise: they move the start positions too, so removing
            // an overlap adds no velocity.
            let stabilise = it < stab;
            self.solve_pairs(r, h, stabilise);
            self.solve_ground(r, stabilise);
            if !stabilise {
                if let Some((b0, b1)) = blades {
                    let imp = self.solve_blade(r, b0, b1);
                    for c in 0..3 {
                        blade_impulse[c] += imp[c];
                    }
                }
            }
        }
        // Velocities from the motion, damped and limited.
        let damp = (1.0 - cfg.damping_per_s * h).max(0.0);
        let vmax = cfg.max_speed_m_s;
        let sleep2 = cfg.sleep_speed_m_s * cfg.sleep_speed_m_s;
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
        let steps = self.config.substeps as f64;
        for c in 0..3 {
            // The substep's impulse (mass times displacement over h) over the whole step.
            report.blade_force[c] += blade_impulse[c] / (h * h * steps);
        }
    }

    fn mass(&self, i: usize) -> f64 {
        self.solid[i] * self.materials[self.material[i] as usize].unit_weight / GRAVITY
    }

    fn solve_pairs(&mut self, r: f64, h: f64, stabilise: bool) {
        let d0 = 2.0 * r;
        let h2 = h * h;
        let sep = self.config.max_separation_speed_m_s * h;
        let gap = d0 * self.config.cohesion_range;
        for (q, &(a, b)) in self.pairs.iter().enumerate() {
            let (i, j) = (a as usize, b as usize);
            // The stabilising pass works on the start positions: it removes the overlaps
            // the step began with (moving the prediction alike), not the ones gravity's
            // prediction makes, which the later passes turn into contact velocities.
            let (pi, pj) = if stabilise { (self.prev[i], self.prev[j]) } else { (self.pos[i], self.pos[j]) };
            let d = [pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2]];
            let dist2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            if dist2 >= (d0 + gap) * (d0 + gap) || dist2 < 1e-24 {
                continue;
            }
            let dist = dist2.sqrt();
            let nrm = [d[0] / dist, d[1] / dist, d[2] / dist];
            let (mi, mj) =
                (&self.materials[self.material[i] as usize], &self.materials[self.material[j] as usize]);
            if dist < d0 {
                // Outside the stabilising pass an overlap is resolved no faster than the
                // separation speed limit (what is left, the next substep's stabilising
                // pass removes without adding velocity).
                let pen = if stabilise { d0 - dist } else { (d0 - dist).min(sep) };
                // Shares by height (Macklin et al. 2014's mass scaling for stacks): the
                // lower particle counts as the heavier, so a pile's weight reaches the
                // ground in a few passes instead of creeping down one layer per pass.
                let si = self.shares[q];
                let sj = 1.0 - si;
                let mut ci = [si * pen * nrm[0], si * pen * nrm[1], si * pen * nrm[2]];
                let mut cj = [sj * pen * nrm[0], sj * pen * nrm[1], sj * pen * nrm[2]];
                if !stabilise {
                    // Friction on the relative tangential displacement of this substep.
                    let mu = 0.5 * (mi.friction + mj.friction);
                    let (qi, qj) = (self.prev[i], self.prev[j]);
                    let rel = [
                        (pi[0] - qi[0]) - (pj[0] - qj[0]),
                        (pi[1] - qi[1]) - (pj[1] - qj[1]),
                        (pi[2] - qi[2]) - (pj[2] - qj[2]),
                    ];
                    let rn = rel[0] * nrm[0] + rel[1] * nrm[1] + rel[2] * nrm[2];
                    let t = [rel[0] - rn * nrm[0], rel[1] - rn * nrm[1], rel[2] - rn * nrm[2]];
                    let tl = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
                    if tl > 0.0 {
                        let k = if tl <= mu * pen { 1.0 } else { mu * pen / tl };
                        // Removes the fraction k of the slip, shared as the push is.
                        for c in 0..3 {
                            ci[c] += si * k * t[c];
                            cj[c] += sj * k * t[c];
                        }
                    }
                }
                for c in 0..3 {
                    self.pos[i][c] -= ci[c];
                    self.pos[j][c] += cj[c];
                    if stabilise {
                        self.prev[i][c] -= ci[c];
                        self.prev[j][c] += cj[c];
                    }
                }
            } else if !stabilise {
                let a = 0.5 * (mi.cohesion_accel + mj.cohesion_accel);
                if a > 0.0 {
                    let pull = (a * h2).min(0.5 * (dist - d0));
                    for c in 0..3 {
                        self.pos[i][c] += pull * nrm[c];
                        self.pos[j][c] -= pull * nrm[c];
                    }
                }
            }
        }
    }

    fn solve_ground(&mut self, r: f64, stabilise: bool) {
        for i in 0..self.pos.len() {
            let [x0, y0, z0, gx, gy] = self.ground[i];
            let inv = 1.0 / (1.0 + gx * gx + gy * gy).sqrt();
            let nrm = [-gx * inv, -gy * inv, inv];
            let p = if stabilise { self.prev[i] } else { self.pos[i] };
            let plane_z = z0 + gx * (p[0] - x0) + gy * (p[1] - y0);
            let dist = (p[2] - plane_z) * inv;
            if dist >= r {
                continue;
            }
            let pen = r - dist;
            let mut corr = [pen * nrm[0], pen * nrm[1], pen * nrm[2]];
            if !stabilise {
                let mu = self.materials[self.material[i] as usize].friction;
                let q = self.prev[i];
                let rel = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                let rn = rel[0] * nrm[0] + rel[1] * nrm[1] + rel[2] * nrm[2];
                let t = [rel[0] - rn * nrm[0], rel[1] - rn * nrm[1], rel[2] - rn * nrm[2]];
                let tl = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
                if tl > 0.0 {
                    let k = if tl <= mu * pen { 1.0 } else { mu * pen / tl };
                    for c in 0..3 {
                        corr[c] -= k * t[c];
                    }
                }
            }
            for c in 0..3 {
                self.pos[i][c] += corr[c];
                if stabilise {
                    self.prev[i][c] += corr[c];
                }
            }
        }
    }

    /// Pushes the particles out of the blade plate at `b1` (friction against its motion
    /// since `b0`); returns the impulse-like sum of mass times displacement, kg m.
    fn solve_blade(&mut self, r: f64, b0: &BladeBox, b1: &BladeBox) -> [f64; 3] {
        let (e, up, lat, nrm) = b1.frame();
        let (e0, _, _, nrm0) = b0.frame();
        let half = 0.5 * b1.width;
        let t = b1.thickness;
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let mut total = [0.0; 3];
        let blade_move = [e[0] - e0[0], e[1] - e0[1], e[2] - e0[2]];
        for i in 0..self.pos.len() {
            let p = self.pos[i];
            let d = [p[0] - e[0], p[1] - e[1], p[2] - e[2]];
            let (u, l, w) = (dot(&d, &up), dot(&d, &lat), dot(&d, &nrm));
            // Quick reject: outside the plate grown by r.
            if u < -r || u > b1.height + r || l.abs() > half + r || w > r || w < -t - r {
                continue;
            }
            let cu = u.clamp(0.0, b1.height);
            let cl = l.clamp(-half, half);
            let cw = w.clamp(-t, 0.0);
            let (du, dl, dw) = (u - cu, l - cl, w - cw);
            let out2 = du * du + dl * dl + dw * dw;
            let (dir_local, pen) = if out2 > 1e-24 {
                let o = out2.sqrt();
                if o >= r {
                    continue;
                }
                ([du / o, dl / o, dw / o], r - o)
            } else {
                // Centre inside the plate: out through the face it was in front of or
                // behind at the substep's start.
                let q = self.prev[i];
                let dq = [q[0] - e0[0], q[1] - e0[1], q[2] - e0[2]];
                let w0 = dot(&dq, &nrm0);
                if w0 >= -0.5 * t {
                    ([0.0, 0.0, 1.0], r - w)
                } else {
                    ([0.0, 0.0, -1.0], w + t + r)
                }
            };
            let dir = [
                dir_local[0] * up[0] + dir_local[1] * lat[0] + dir_local[2] * nrm[0],
                dir_local[0] * up[1] + dir_local[1] * lat[1] + dir_local[2] * nrm[1],
                dir_local[0] * up[2] + dir_local[1] * lat[2] + dir_local[2] * nrm[2],
            ];
            let mut corr = [pen * dir[0], pen * dir[1], pen * dir[2]];
            // Friction against the blade's own motion (soil-steel ~ the soil's friction).
            let mu = self.materials[self.material[i] as usize].friction;
            let q = self.prev[i];
            let rel = [p[0] - q[0] - blade_move[0], p[1] - q[1] - blade_move[1], p[2] - q[2] - blade_move[2]];
            let rn = dot(&rel, &dir);
            let tv = [rel[0] - rn * dir[0], rel[1] - rn * dir[1], rel[2] - rn * dir[2]];
            let tl = dot(&tv, &tv).sqrt();
            if tl > 0.0 {
                let k = if tl <= mu * pen { 1.0 } else { mu * pen / tl };
                for c in 0..3 {
                    corr[c] -= k * tv[c];
                }
            }
            let m = self.mass(i);
            for c in 0..3 {
                self.pos[i][c] += corr[c];
                total[c] += m * corr[c];
            }
        }
        total
    }

    /// Merges the particles at rest on the grid (and the oldest or slowest beyond the
    /// limit) into it, counts the ones off the domain as spilled.
    fn merge_and_spill(&mut self, grid: &mut Grid, dt: f64, report: &mut ParticleReport) -> CellRect {
        let r = self.config.radius_m;
        let n = self.pos.len();
        let mut gone = vec![false; n];
        let mut changed = CellRect::EMPTY;
        let v2 = self.config.merge_speed_m_s.powi(2);
        for i in 0..n {
            let p = self.pos[i];
            if grid.cell_at(p[0], p[1]).is_none() || !p[2].is_finite() {
                self.spilled += self.solid[i];
                gone[i] = true;
                report.spilled += 1;
                continue;
            }
            let v = self.vel[i];
            let on_ground = p[2] - r <= grid.sample(p[0], p[1]) + 0.25 * r;
            if on_ground && v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < v2 {
                self.rest[i] += dt;
            } else {
                self.rest[i] = 0.0;
            }
            if self.config.merge && self.rest[i] > self.config.merge_age_s {
                gone[i] = true;
            }
        }
        // Over the limit: merge the extra ones, oldest or slowest first.
        let alive = gone.iter().filter(|g| !**g).count();
        if alive > self.config.max_particles {
            let mut order: Vec<usize> = (0..n).filter(|&i| !gone[i]).collect();
            match self.config.cull {
                Cull::Oldest => order.sort_by_key(|&i| self.birth[i]),
                Cull::Slowest => order.sort_by(|&a, &b| {
                    let s = |i: usize| {
                        let v = self.vel[i];
                        v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
                    };
                    s(a).total_cmp(&s(b)).then(self.birth[a].cmp(&self.birth[b]))
                }),
            }
            for &i in &order[..alive - self.config.max_particles] {
                gone[i] = true;
            }
        }
        for i in 0..n {
            if gone[i] && grid.cell_at(self.pos[i][0], self.pos[i][1]).is_some() {
                let m = self.material[i];
                let e = self.materials[m as usize].void_ratio;
                let (sp, rect) = deposit_bilinear(grid, self.pos[i][0], self.pos[i][1], self.solid[i], m, e);
                self.spilled += sp;
                changed = changed.union(&rect);
                report.merged += 1;
            }
        }
        if gone.iter().any(|&g| g) {
            let mut k = 0;
            for i in 0..n {
                if !gone[i] {
                    self.pos[k] = self.pos[i];
                    self.prev[k] = self.prev[i];
                    self.vel[k] = self.vel[i];
                    self.solid[k] = self.solid[i];
                    self.material[k] = self.material[i];
                    self.rest[k] = self.rest[i];
                    self.birth[k] = self.birth[i];
                    k += 1;
                }
            }
            for v in [&mut self.pos, &mut self.prev, &mut self.vel] {
                v.truncate(k);
            }
            self.solid.truncate(k);
            self.material.truncate(k);
            self.rest.truncate(k);
            self.birth.truncate(k);
        }
        changed
    }
}

/// Height and gradient of the grid's bilinear surface at (x, y).
fn ground_plane(grid: &Grid, x: f64, y: f64) -> (f64, f64, f64) {
    let (nx, ny) = (grid.nx(), grid.ny());
    let cell = grid.cell_size();
    let o = grid.origin();
    let fx = ((x - o[0]) / cell - 0.5).clamp(0.0, (nx - 1) as f64);
    let fy = ((y - o[1]) / cell - 0.5).clamp(0.0, (ny - 1) as f64);
    let ix = (fx as usize).min(nx.saturating_sub(2));
    let iy = (fy as usize).min(ny.saturating_sub(2));
    let (tx, ty) = (fx - ix as f64, fy - iy as f64);
    let s = grid.surface();
    let (ix1, iy1) = ((ix + 1).min(nx - 1), (iy + 1).min(ny - 1));
    let h00 = s[iy * nx + ix];
    let h10 = s[iy * nx + ix1];
    let h01 = s[iy1 * nx + ix];
    let h11 = s[iy1 * nx + ix1];
    let a = h00 + tx * (h10 - h00);
    let b = h01 + tx * (h11 - h01);
    let z = a + ty * (b - a);
    let gx = ((h10 - h00) * (1.0 - ty) + (h11 - h01) * ty) / cell;
    let gy = (b - a) / cell;
    (z, gx, gy)
}

/// Deposits `solid` m^3 on the (up to) four cells around (x, y), shared bilinearly
/// between their centres; the last share is the remainder, so the shares add up exactly.
/// Returns the solid that fell off the grid (counted as spilled) and the cells changed.
fn deposit_bilinear(grid: &mut Grid, x: f64, y: f64, solid: f64, m: u16, e: f64) -> (f64, CellRect) {
    let cell = grid.cell_size();
    let o = grid.origin();
    let fx = (x - o[0]) / cell - 0.5;
    let fy = (y - o[1]) / cell - 0.5;
    let (bx, by) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - bx, fy - by);
    let w = [(1.0 - tx) * (1.0 - ty), tx * (1.0 - ty), (1.0 - tx) * ty, tx * ty];
    let offs = [(0, 0), (1, 0), (0, 1), (1, 1)];
    let (mut left, mut off_grid) = (solid, 0.0);
    let mut changed = CellRect::EMPTY;
    for (q, (&wq, &(ox, oy))) in w.iter().zip(&offs).enumerate() {
        let share = if q == 3 { left } else { (solid * wq).min(left) };
        left -= share;
        if share <= 0.0 {
            continue;
        }
        let (cx, cy) = (bx as i64 + ox, by as i64 + oy);
        if cx < 0 || cy < 0 || cx >= grid.nx() as i64 || cy >= grid.ny() as i64 {
            off_grid += share;
            continue;
        }
        let (cx, cy) = (cx as usize, cy as usize);
        let i = grid.index(cx, cy);
        grid.deposit(i, share, m, e);
        changed = changed.union(&CellRect { ix0: cx, ix1: cx + 1, iy0: cy, iy1: cy + 1 });
    }
    (off_grid, changed)
}

impl Surcharge for Particles {
    /// Surcharge `Q` of slice `k`, N per m of width: the weight of the particles within
    /// `l1` m ahead of the edge (the FEE wedge's top), from [`Particles::update_surcharge`].
    fn surcharge(&self, k: usize, l1: f64) -> f64 {
        if !(l1 > 0.0) || k >= self.slices {
            return 0.0;
        }
        let x = l1 / self.q_bin;
        let full = (x as usize).min(Q_BINS);
        let bins = &self.q_bins[k * Q_BINS..(k + 1) * Q_BINS];
        let mut w: f64 = bins[..full].iter().sum();
        if full < Q_BINS {
            w += bins[full] * (x - full as f64);
        }
        w / self.q_slice_width
    }
}

#[cfg(test)]
mod tests {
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
