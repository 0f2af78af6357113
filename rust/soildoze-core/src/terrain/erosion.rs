//! Erosion: soil that cannot hold its own weight slides until it can (seed, "Compaction
//! and Erosion", after Holz 2009); DESIGN.md step 7.
//!
//! # Model
//!
//! A cell gives soil to a lower neighbour when their height difference `d` over their
//! distance `r` (one cell along an axis, `sqrt 2` cells along a diagonal: all 8
//! neighbours, so a face stands the same whichever way it points) is steeper than its top
//! layer allows:
//!
//! - **Disturbed soil** (cut, deposited, eroded: loose) runs to its angle of repose:
//!   `d <= r tan(alpha_r)`.
//! - **Undisturbed soil** (the scene's strata) stands to its cohesive limit, by limit
//!   equilibrium of a plane slip through the toe of the face (Culmann): a face of height
//!   `H` and angle `beta` stands while `H <= H_c(beta) = (4 c / gamma) sin(beta) cos(phi) /
//!   (1 - cos(beta - phi))`, which for a vertical cut is the critical height
//!   `4 c / gamma tan(45 deg + phi / 2)` and for `beta <= phi` is unbounded. Inverted, a face
//!   of height `H` stands up to `theta(H)` (closed form in [`ErosionMaterial::tan_standing`]):
//!   90 deg while `H` is below the critical height, tending to `phi` for tall faces, `phi`
//!   for any height when `c = 0`. The face of an edge is the run of steps steeper than
//!   `phi` through it, followed up and down along the edge's direction; every step of it
//!   is held to `theta(H)`, and never to less than the loose soil's repose. `c`, `phi` and
//!   `gamma` are the material's at the stratum's void ratio, computed once per material
//!   ([`ErosionMaterial`]).
//!
//! Soil that slides lands on the lower neighbours (or runs on, see below) as a loose, disturbed layer at the
//! material's loosest void ratio, `e_max`; the face it came from keeps its flag, so a cut
//! in clay that stands stays undisturbed. Solids move exactly: what one column loses, its
//! neighbours gain, the last share taking the remainder.
//!
//! # Solver
//!
//! An avalanche sweep over a work list rather than passes over blocks: only cells that
//! something marked ([`Erosion::mark`]) or that a slide changed are visited. A visit of a
//! cell finds the lower neighbours it is too steep towards and moves, from its top layer,
//! what puts the cell and all of them at their limit together (a water-filling of the
//! excesses: one solve, not one pair at a time), scaled by `2 rate` (so `rate = 0.5`
//! settles it). Soil handed to a neighbour that is itself at repose towards a lower one
//! runs on down the face, cell by cell, to where it can rest: it reaches the toe in one
//! visit instead of one cell per visit, which is what keeps a growing windrow cheap. The
//! donor, its neighbours now too steep towards it and any cell left too steep by what
//! came to rest on it are queued for the next round; nothing else can have got steeper.
//! `max_iterations` rounds run per [`Erosion::step`]; what is left waits for the next
//! step. Rounds visit cells in the order they were queued, marks row by row: no hash map,
//! nothing but the inputs decides, so two runs give the same bits. Most visits end after
//! eight height comparisons against the gentlest limit of any material.
//!
//! # Departures
//!
//! - The face height is measured along the edge's grid direction, not along the true fall
//!   line; a slope made of gentle and steep steps is judged by its steep runs only.
//! - Strength is the stratum's as laid down: compaction densifies undisturbed soil (it
//!   would stand higher) but its cut faces keep the limit of the original state.
//! - Eight directions bound the slope between neighbours, not the plane's gradient: a face
//!   pointing between an axis and a diagonal may stand up to 8 % steeper in tangent
//!   (38 deg repose: 40.2 deg at 22.5 deg from an axis), axis and diagonal faces exactly.
//! - A visit takes from one layer only (the next one may have another limit); a failed
//!   face relaxes step by step to `theta(H)` instead of shearing off one wedge. No tension
//!   cracks, no pore pressure, no time scale beyond `rate` and `max_iterations`.
//! - Visits are sequential (Gauss-Seidel), so a symmetric pile relaxes to a pile that is
//!   symmetric to a few millimetres, not bit for bit; soil running down a face follows
//!   the neighbour that bounds it (ties: the first in [`NEIGHBOURS`]' order).

use std::f64::consts::{FRAC_PI_2, PI, SQRT_2};

use super::grid::{CellRect, Grid};
use crate::soil::SoilMaterial;

/// An excess height difference at or below this fraction of the cell size counts as at
/// the limit. Relaxation at `rate < 0.5` closes the excess geometrically, so without a
/// floor it would never stop; 5e-3 of a 0.05 m cell is 0.25 mm (a slope 0.3 deg steeper
/// than its limit), below anything a vehicle or a camera sees, and it spares the visits
/// that would move less.
pub const EXCESS_TOLERANCE: f64 = 5e-3;

/// The 8 neighbours as (dx, dy, distance in cells), axes first, in the fixed order every
/// visit uses.
pub const NEIGHBOURS: [(isize, isize, f64); 8] = [
    (-1, 0, 1.0),
    (1, 0, 1.0),
    (0, -1, 1.0),
    (0, 1, 1.0),
    (-1, -1, SQRT_2),
    (1, -1, SQRT_2),
    (-1, 1, SQRT_2),
    (1, 1, SQRT_2),
];

/// Longest run of steps, cells each way, followed to measure a face's height. A vertical
/// cut is one step; 64 cells of 0.05 m are 3.2 m of face.
const MAX_FACE_STEPS: usize = 64;

/// Most cells loose soil runs over before it is dumped where it is (and that cell queued).
const MAX_RUN: usize = 32;

/// How hard one call of [`Erosion::step`] relaxes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErosionParams {
    /// Rounds of visits per call (>= 1): how far a slide can run in one step, in cells.
    pub max_iterations: usize,
    /// Fraction of a cell's local equilibrium moved per visit is `2 rate`, in (0, 0.5]:
    /// 0.5 settles a cell and its lower neighbours in one visit, less relaxes gradually.
    pub rate: f64,
}

impl ErosionParams {
    /// Checked parameters; the error names the field, what it must be and what arrived.
    pub fn new(max_iterations: usize, rate: f64) -> Result<Self, String> {
        if max_iterations == 0 {
            return Err("max_iterations: expected at least 1, got 0".to_owned());
        }
        if !(rate > 0.0 && rate <= 0.5) {
            return Err(format!("rate: expected a fraction in (0, 0.5], got {rate}"));
        }
        Ok(Self { max_iterations, rate })
    }
}

/// What erosion needs of one material, computed once: its loose soil's repose and the
/// limit equilibrium of its undisturbed soil.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErosionMaterial {
    /// tan(angle of repose) of the loose, disturbed soil.
    pub tan_repose: f64,
    /// Void ratio eroded soil lands at: the loosest, `e_max`, as for soil poured on a slope.
    pub loose_void_ratio: f64,
    /// Friction angle `phi` of the undisturbed soil, rad.
    pub friction_angle: f64,
    /// tan(phi): steps steeper than this make up a face.
    pub tan_friction: f64,
    /// The least any undisturbed face stands at, tan(max(phi, repose)): undisturbed soil
    /// stands at least as steep as the same soil loose.
    pub tan_floor: f64,
    /// `4 c / gamma` of the undisturbed soil, m: the scale of every critical height.
    pub cohesive_height: f64,
    /// Critical height of a vertical cut, `4 c / gamma tan(45 deg + phi / 2)`, m.
    pub critical_height: f64,
}

impl ErosionMaterial {
    /// `material`'s constants, its undisturbed soil at void ratio `undisturbed_void_ratio`
    /// (the stratum's).
    pub fn new(material: &SoilMaterial, undisturbed_void_ratio: f64) -> Self {
        let p = material.properties(undisturbed_void_ratio);
        Self::from_strength(
            material.erosion.angle_of_repose_deg.to_radians().tan(),
            material.density.void_ratio_max,
            p.friction_angle,
            p.cohesion,
            p.unit_weight,
        )
    }

    /// Constants from the strength itself: `tan_repose`, the loose void ratio, friction
    /// angle `phi` (rad), cohesion `c` (Pa) and unit weight `gamma` (N/m^3).
    pub fn from_strength(
        tan_repose: f64,
        loose_void_ratio: f64,
        friction_angle: f64,
        cohesion: f64,
        unit_weight: f64,
    ) -> Self {
        let cohesive_height = 4.0 * cohesion / unit_weight;
        Self {
            tan_repose,
            loose_void_ratio,
            friction_angle,
            tan_friction: friction_angle.tan(),
            tan_floor: friction_angle.tan().max(tan_repose),
            cohesive_height,
            critical_height: cohesive_height * (0.25 * PI + 0.5 * friction_angle).tan(),
        }
    }

    /// Culmann's critical height of an undisturbed face at `beta` rad from the horizontal,
    /// m: infinite at or below `phi`.
    pub fn critical_height_at(&self, beta: f64) -> f64 {
        let phi = self.friction_angle;
        if beta <= phi {
            return f64::INFINITY;
        }
        self.cohesive_height * beta.sin() * phi.cos() / (1.0 - (beta - phi).cos())
    }

    /// tan of the steepest angle an undisturbed face `height` m high stands at, `theta` with
    /// `H_c(theta) = height` (infinite while `height` is at most the critical height; never
    /// below tan(repose)).
    pub fn tan_standing(&self, height: f64) -> f64 {
        if height <= self.critical_height {
            return f64::INFINITY;
        }
        let phi = self.friction_angle;
        let theta = if self.cohesive_height > 0.0 {
            // sin(theta) = k (1 - cos(theta - phi)), k = H / (h0 cos phi); with psi = theta - phi
            // it reads cos(phi) sin(psi) + (sin(phi) + k) cos(psi) = k, whose root on the
            // branch where H_c falls with the angle is psi = pi - asin(k / R) - atan2(B, A).
            let k = height / (self.cohesive_height * phi.cos());
            let (a, b) = (phi.cos(), phi.sin() + k);
            phi + (PI - (k / a.hypot(b)).asin() - b.atan2(a))
        } else {
            phi
        };
        theta.clamp(phi, FRAC_PI_2).tan().max(self.tan_repose)
    }
}

/// The erosion solver: its materials, the cells waiting to be visited and scratch state,
/// sized once for one grid.
#[derive(Clone, Debug)]
pub struct Erosion {
    nx: usize,
    ny: usize,
    materials: Vec<ErosionMaterial>,
    /// The gentlest limit of any material, tan: a drop below it never moves soil.
    gentlest: f64,
    /// Cells to visit next round, in the order they were queued.
    pending: Vec<u32>,
    /// The round being visited (kept to reuse its allocation).
    current: Vec<u32>,
    /// Cells that could not give because a held neighbour blocked them: visited next call.
    deferred: Vec<u32>,
    /// Per cell: in `pending` or `deferred` (never twice).
    queued: Vec<bool>,
    /// Cells a tool holds in place: no soil flows into or out of them.
    held: Vec<bool>,
    /// Index offsets of [`NEIGHBOURS`] for a cell off the grid's border.
    offsets: [isize; 8],
    /// Per cell: on the grid's border (some neighbour is missing). Looked up rather than
    /// derived from the cell's column and row, which costs an integer division.
    border: Vec<bool>,
}

impl Erosion {
    /// A solver for an `nx` by `ny` grid whose layers index `materials`.
    pub fn new(nx: usize, ny: usize, materials: Vec<ErosionMaterial>) -> Self {
        assert!(nx * ny <= u32::MAX as usize, "grid too large for the work list");
        let gentlest = materials.iter().map(|m| m.tan_repose).fold(f64::INFINITY, f64::min);
        Self {
            nx,
            ny,
            materials,
            gentlest,
            pending: Vec::with_capacity(4 * (nx + ny)),
            current: Vec::with_capacity(4 * (nx + ny)),
            deferred: Vec::new(),
            queued: vec![false; nx * ny],
            held: vec![false; nx * ny],
            offsets: NEIGHBOURS.map(|(dx, dy, _)| dy * nx as isize + dx),
            border: (0..nx * ny)
                .map(|i| i % nx == 0 || i % nx + 1 == nx || i < nx || i + nx >= nx * ny)
                .collect(),
        }
    }

    /// The materials' constants, in the grid's material order.
    pub fn materials(&self) -> &[ErosionMaterial] {
        &self.materials
    }

    /// tan of the gentlest slope any material's soil stands at (the loosest repose): a
    /// steeper step may erode, a gentler one never does.
    pub fn gentlest_tan(&self) -> f64 {
        self.gentlest
    }

    /// Cells whose soil a tool holds in place (a blade's face holds the wedge ahead of its
    /// edge): no soil flows into or out of them, and a cell they block waits for the next
    /// call. The caller sets the ones it needs before [`Erosion::step`] and clears them
    /// after; all start clear.
    pub fn held_mut(&mut self) -> &mut [bool] {
        &mut self.held
    }

    /// Queues every cell of `rect` (clipped to the grid), row by row, for the next visit:
    /// the cells whose heights something changed and their neighbours.
    pub fn mark(&mut self, rect: CellRect) {
        let (ix1, iy1) = (rect.ix1.min(self.nx), rect.iy1.min(self.ny));
        for iy in rect.iy0..iy1 {
            for ix in rect.ix0..ix1 {
                self.queue(iy * self.nx + ix);
            }
        }
    }

    /// Number of cells waiting to be visited.
    pub fn pending(&self) -> usize {
        self.pending.len() + self.deferred.len()
    }

    #[inline]
    fn queue(&mut self, i: usize) {
        if !self.queued[i] {
            self.queued[i] = true;
            self.pending.push(i as u32);
        }
    }

    /// Visits the queued cells for up to `params.max_iterations` rounds, each slide queuing
    /// its neighbourhood for the next round. Returns the number of visits that moved soil.
    pub fn step(&mut self, grid: &mut Grid, params: &ErosionParams) -> usize {
        assert_eq!((grid.nx(), grid.ny()), (self.nx, self.ny), "Erosion was built for another grid size");
        debug_assert!(params.rate > 0.0 && params.rate <= 0.5, "rate must be in (0, 0.5]");
        let mut moved = 0;
        for _ in 0..params.max_iterations {
            if self.pending.is_empty() {
                break;
            }
            std::mem::swap(&mut self.pending, &mut self.current);
            let mut current = std::mem::take(&mut self.current);
            for &i in &current {
                let i = i as usize;
                self.queued[i] = false;
                if self.visit(grid, i, params.rate) {
                    moved += 1;
                }
            }
            current.clear();
            self.current = current;
        }
        // Blocked cells wait for the tool to let go; they stay marked as queued.
        self.pending.append(&mut self.deferred);
        moved
    }

    /// One visit of cell `i`: moves soil to the lower neighbours it is too steep towards.
    /// Returns true if it moved any.
    fn visit(&mut self, grid: &mut Grid, i: usize, rate: f64) -> bool {
        if self.held[i] {
            self.defer(i);
            return false;
        }
        let l = grid.cell_size();
        let tol = EXCESS_TOLERANCE * l;
        let h = grid.height(i);
        let inner = !self.border[i];
        let (ix, iy) = if inner { (0, 0) } else { self.xy(i) };
        // Most visits end here: no neighbour is lower by more than the gentlest limit of any
        // soil allows, decided from the heights alone (before reading the column).
        let gentle = NEIGHBOURS.map(|(_, _, dist)| dist * l * self.gentlest + tol);
        let mut steep = [false; 8];
        let mut any = false;
        if inner {
            let s = grid.surface();
            for k in 0..8 {
                steep[k] = h - s[i.wrapping_add_signed(self.offsets[k])] > gentle[k];
                any |= steep[k];
            }
        } else {
            for k in 0..8 {
                if let Some(j) = self.around(i, (ix, iy), k, inner) {
                    steep[k] = h - grid.height(j) > gentle[k];
                    any |= steep[k];
                }
            }
        }
        if !any {
            return false;
        }
        // Bare bedrock does not erode.
        let Some(&top) = grid.top(i) else { return false };
        let mat = self.materials[top.material as usize];
        // (receiver, excess) of the lower neighbours beyond the limit.
        let mut rec = [(0usize, 0.0f64); 8];
        let mut n = 0;
        let mut blocked = false;
        for (k, &(dx, dy, dist)) in NEIGHBOURS.iter().enumerate() {
            if !steep[k] {
                continue;
            }
            let j = self.around(i, (ix, iy), k, inner).expect("a steep neighbour exists");
            let r = dist * l;
            let d = h - grid.height(j);
            let tan_limit =
                if top.disturbed { mat.tan_repose } else { self.standing_tan(grid, &mat, i, j, (dx, dy), r) };
            let excess = d - r * tan_limit;
            if !(excess > tol) {
                continue;
            }
            if self.held[j] {
                blocked = true;
                continue;
            }
            rec[n] = (j, excess);
            n += 1;
        }
        if blocked {
            self.defer(i);
        }
        if n == 0 {
            return false;
        }
        let rec = &mut rec[..n];
        // Largest excess first; ties keep the neighbour order (a stable sort).
        rec.sort_by(|a, b| b.1.total_cmp(&a.1));
        // The receivers rise by `bulking` m per metre the donor loses.
        let bulking = (1.0 + mat.loose_void_ratio) / (1.0 + top.void_ratio);
        let lowered = (2.0 * rate * settling_drop(rec, bulking)).min(top.thickness);
        if !(lowered > 0.0) {
            return false;
        }
        // Share the gain `bulking * lowered` so the largest remaining excesses are equal.
        let gain = bulking * lowered;
        let mu = common_excess(rec, lowered, gain);
        let mut shares = [0.0f64; 8];
        let mut total = 0.0;
        for (s, &(_, e)) in shares.iter_mut().zip(rec.iter()) {
            *s = (e - lowered - mu).max(0.0);
            total += *s;
        }
        if !(total > 0.0) {
            return false;
        }
        // Take from the top layer only (the one below may stand to another limit).
        let area = grid.cell_area();
        let solid = grid.edit_column(i, |col| {
            let t = col.last_mut().expect("the column has a top layer");
            let taken = lowered.min(t.thickness);
            t.thickness = if taken >= t.thickness { 0.0 } else { t.thickness - taken };
            taken * area / (1.0 + t.void_ratio)
        });
        let mut left = solid;
        let last = (0..n).rev().find(|&k| shares[k] > 0.0).expect("a receiver has a share");
        for k in 0..=last {
            if shares[k] <= 0.0 {
                continue;
            }
            let s = if k == last { left } else { solid * (shares[k] / total) };
            left -= s;
            self.run_out(grid, rec[k].0, s, top.material);
        }
        // Visit again: the donor (it may still be too steep) and the neighbours now too
        // steep towards it (it is lower). Nothing else got steeper: a cell the soil came to
        // rest on was queued by `run_out` if it was left too steep.
        self.queue(i);
        let h = grid.height(i);
        for (k, &gentle) in gentle.iter().enumerate() {
            if let Some(j) = self.around(i, (ix, iy), k, inner) {
                if grid.height(j) - h > gentle {
                    self.queue(j);
                }
            }
        }
        true
    }

    /// Lays `solid` m^3 of loose `material` on cell `start`, or, where that cell is already
    /// at its limit towards a neighbour (it can hold nothing more at repose), lets it run on
    /// to the neighbour that bounds it, for at most [`MAX_RUN`] cells. Soil thus rolls down
    /// a face already at repose to its toe in one visit rather than one cell per visit; it
    /// spreads from where it stops as any other soil does. A cell left steeper than its
    /// limit is queued.
    fn run_out(&mut self, grid: &mut Grid, start: usize, solid: f64, material: u16) {
        let mat = self.materials[material as usize];
        let (e, l) = (mat.loose_void_ratio, grid.cell_size());
        let tol = EXCESS_TOLERANCE * l;
        let thickness = solid * (1.0 + e) / grid.cell_area();
        let rise = NEIGHBOURS.map(|(_, _, dist)| dist * l * mat.tan_repose);
        let mut c = start;
        let mut room = f64::INFINITY;
        for _ in 0..MAX_RUN {
            let next;
            (room, next) = self.room_at(grid, c, &rise);
            match next {
                Some(n) if room <= tol => c = n,
                _ => break,
            }
        }
        grid.deposit(c, solid, material, e);
        // Only the cell itself can have got too steep: its neighbours' drops to it shrank.
        if thickness > room + tol {
            self.queue(c);
        }
    }

    /// The room above cell `c` at repose, the least over its neighbours of their height
    /// plus their `rise` at repose less its own, and the neighbour that bounds it; held
    /// cells do not count.
    #[inline]
    fn room_at(&self, grid: &Grid, c: usize, rise: &[f64; 8]) -> (f64, Option<usize>) {
        let h = grid.height(c);
        let inner = !self.border[c];
        let at = if inner { (0, 0) } else { self.xy(c) };
        if inner {
            // The common case, without bounds or held tests in the loop: held cells are
            // few, so test only the one found and fall back if it is held.
            let s = grid.surface();
            let (mut room, mut best) = (f64::INFINITY, 0);
            for (k, (&off, &rise)) in self.offsets.iter().zip(rise).enumerate() {
                let r = rise + s[c.wrapping_add_signed(off)] - h;
                // Selects, not branches: which neighbour bounds the room is unpredictable.
                let lower = r < room;
                best = if lower { k } else { best };
                room = if lower { r } else { room };
            }
            let n = c.wrapping_add_signed(self.offsets[best]);
            if !self.held[n] {
                return (room, Some(n));
            }
        }
        let (mut room, mut next) = (f64::INFINITY, None);
        for (k, &rise) in rise.iter().enumerate() {
            let Some(n) = self.around(c, at, k, inner) else { continue };
            let r = rise + grid.height(n) - h;
            if !self.held[n] && r < room {
                (room, next) = (r, Some(n));
            }
        }
        (room, next)
    }

    /// Neighbour `k` of [`NEIGHBOURS`] of cell `i` at (ix, iy); `interior` when the cell is
    /// off the border (every neighbour exists: no bounds to check, and (ix, iy) unused).
    #[inline(always)]
    fn around(&self, i: usize, (ix, iy): (isize, isize), k: usize, interior: bool) -> Option<usize> {
        if interior {
            Some(i.wrapping_add_signed(self.offsets[k]))
        } else {
            self.neighbour(ix, iy, NEIGHBOURS[k].0, NEIGHBOURS[k].1)
        }
    }

    /// Column and row of cell `i`.
    #[inline]
    fn xy(&self, i: usize) -> (isize, isize) {
        ((i % self.nx) as isize, (i / self.nx) as isize)
    }

    #[inline]
    fn neighbour(&self, ix: isize, iy: isize, dx: isize, dy: isize) -> Option<usize> {
        let (x, y) = (ix + dx, iy + dy);
        (x >= 0 && y >= 0 && (x as usize) < self.nx && (y as usize) < self.ny)
            .then(|| y as usize * self.nx + x as usize)
    }

    fn defer(&mut self, i: usize) {
        if !self.queued[i] {
            self.queued[i] = true;
            self.deferred.push(i as u32);
        }
    }

    /// tan of the limit of undisturbed donor `i` towards its lower neighbour `j`, offset
    /// `(dx, dy)` at distance `r` m: the standing angle of the face through the edge, its
    /// height the run of steps steeper than `phi` followed down from `j` and up from `i`.
    fn standing_tan(
        &self,
        grid: &Grid,
        mat: &ErosionMaterial,
        i: usize,
        j: usize,
        (dx, dy): (isize, isize),
        r: f64,
    ) -> f64 {
        if mat.critical_height <= 0.0 {
            // Cohesionless: phi whatever the height.
            return mat.tan_floor;
        }
        let steep = r * mat.tan_friction;
        let mut face = grid.height(i) - grid.height(j);
        for (start, sign) in [(j, 1), (i, -1)] {
            let mut k = start;
            for _ in 0..MAX_FACE_STEPS {
                let (kx, ky) = self.xy(k);
                let Some(next) = self.neighbour(kx, ky, sign * dx, sign * dy) else { break };
                // Down the face from j: k above next; up it from i: next above k.
                let step = sign as f64 * (grid.height(k) - grid.height(next));
                if !(step > steep) {
                    break;
                }
                face += step;
                k = next;
            }
        }
        mat.tan_standing(face)
    }
}

/// How far a donor must drop so that it stands exactly at its limit to every receiver it
/// still feeds, each receiver rising by `bulking` times its share of the drop: with the
/// excesses `rec` sorted largest first, `T = sum(e_j) / (bulking + m)` over the `m` largest,
/// the `m` those with `e_j > T`.
fn settling_drop(rec: &[(usize, f64)], bulking: f64) -> f64 {
    let mut sum = 0.0;
    let mut t = 0.0;
    for (m, &(_, e)) in rec.iter().enumerate() {
        if m > 0 && e <= t {
            break;
        }
        sum += e;
        t = sum / (bulking + (m + 1) as f64);
    }
    t
}

/// The excess `mu >= 0` the receivers are left with when the donor drops `lowered` and
/// they share the rise `gain`: receiver `j` gets `max(0, e_j - lowered - mu)`, the shares
/// adding up to `gain` (`rec` sorted largest excess first).
fn common_excess(rec: &[(usize, f64)], lowered: f64, gain: f64) -> f64 {
    let mut sum = 0.0;
    let mut mu = 0.0;
    for (m, &(_, e)) in rec.iter().enumerate() {
        let u = e - lowered;
        if m > 0 && u <= mu {
            break;
        }
        sum += u;
        mu = (sum - gain) / (m + 1) as f64;
    }
    mu.max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::grid::Layer;

    const CELL: f64 = 0.1;
    const E_BED: f64 = 0.6;
    const E_LOOSE: f64 = 0.85;

    fn tan33() -> f64 {
        33.0_f64.to_radians().tan()
    }

    /// Loose soil of repose 33 deg whose undisturbed soil stands at 33 deg too
    /// (cohesionless, phi 33 deg).
    fn sandy() -> ErosionMaterial {
        ErosionMaterial::from_strength(tan33(), E_LOOSE, 33f64.to_radians(), 0.0, 16_000.0)
    }

    /// An `nx` by `ny` grid on flat bedrock at 0 with a 0.5 m base of material 0.
    fn flat(nx: usize, ny: usize) -> Grid {
        let mut g = Grid::new(nx, ny, CELL, [0.0, 0.0], vec![0.0; nx * ny]);
        for i in 0..nx * ny {
            g.push_layer(i, Layer { thickness: 0.5, void_ratio: E_BED, material: 0, disturbed: false });
        }
        g
    }

    fn spike(g: &mut Grid, ix: usize, iy: usize, height: f64, void_ratio: f64) {
        let i = g.index(ix, iy);
        g.push_layer(
            i,
            Layer { thickness: height, void_ratio, material: 0, disturbed: void_ratio == E_LOOSE },
        );
    }

    fn all(g: &Grid) -> CellRect {
        CellRect { ix0: 0, ix1: g.nx(), iy0: 0, iy1: g.ny() }
    }

    fn cell_rect(ix: usize, iy: usize) -> CellRect {
        CellRect { ix0: ix, ix1: ix + 1, iy0: iy, iy1: iy + 1 }
    }

    /// Marks `region`, then steps until nothing is left to visit (or `rounds` rounds).
    fn run_with(g: &mut Grid, mat: ErosionMaterial, region: CellRect, rounds: usize) -> Erosion {
        let mut er = Erosion::new(g.nx(), g.ny(), vec![mat]);
        er.mark(region);
        er.step(g, &ErosionParams::new(rounds, 0.5).unwrap());
        er
    }

    fn run(g: &mut Grid, region: CellRect, rounds: usize) -> Erosion {
        run_with(g, sandy(), region, rounds)
    }

    fn run_all(g: &mut Grid, rounds: usize) -> Erosion {
        let region = all(g);
        run(g, region, rounds)
    }

    fn run_with_all(g: &mut Grid, mat: ErosionMaterial, rounds: usize) -> Erosion {
        let region = all(g);
        run_with(g, mat, region, rounds)
    }

    /// The largest of `drop / distance - tan_limit` over all pairs of 8-neighbours, m/m.
    fn worst_excess_slope(g: &Grid, tan_limit: f64) -> f64 {
        let mut worst = f64::NEG_INFINITY;
        for iy in 0..g.ny() as isize {
            for ix in 0..g.nx() as isize {
                for &(dx, dy, dist) in &NEIGHBOURS {
                    let (x, y) = (ix + dx, iy + dy);
                    if x < 0 || y < 0 || x >= g.nx() as isize || y >= g.ny() as isize {
                        continue;
                    }
                    let d = g.height(g.index(ix as usize, iy as usize))
                        - g.height(g.index(x as usize, y as usize));
                    worst = worst.max(d / (dist * CELL) - tan_limit);
                }
            }
        }
        worst
    }

    #[test]
    fn params_are_checked_by_field() {
        assert!(ErosionParams::new(10, 0.5).is_ok());
        assert!(ErosionParams::new(0, 0.5).unwrap_err().starts_with("max_iterations"));
        for bad in [0.0, -0.1, 0.51, f64::NAN] {
            assert!(ErosionParams::new(10, bad).unwrap_err().starts_with("rate"), "{bad}");
        }
    }

    #[test]
    fn material_constants_come_from_the_presets() {
        let sand = SoilMaterial::preset("sand").unwrap();
        let m = ErosionMaterial::new(&sand, 0.675);
        assert!((m.tan_repose - tan33()).abs() < 1e-15);
        assert_eq!(m.loose_void_ratio, 0.85);
        // Clay at its own density: c 30 kPa, phi 22 deg; its vertical cut stands about 10 m.
        let clay = SoilMaterial::preset("clay").unwrap();
        let e = clay.void_ratio_at(clay.density.relative_density);
        let p = clay.properties(e);
        let m = ErosionMaterial::new(&clay, e);
        let expected = 4.0 * p.cohesion / p.unit_weight * (45f64.to_radians() + 0.5 * p.friction_angle).tan();
        assert!((m.critical_height - expected).abs() < 1e-12 * expected);
        assert!(m.critical_height > 9.0 && m.critical_height < 11.0, "{}", m.critical_height);
        // Gravel has no cohesion: any face steeper than phi fails.
        let gravel = SoilMaterial::preset("gravel").unwrap();
        let m = ErosionMaterial::new(&gravel, 0.5);
        assert_eq!(m.critical_height, 0.0);
        assert!((m.tan_standing(1e-3) - 0.8693).abs() < 1e-12);
    }

    #[test]
    fn the_standing_angle_inverts_culmanns_critical_height() {
        let m = ErosionMaterial::from_strength(0.3, 1.0, 25f64.to_radians(), 10_000.0, 18_000.0);
        // A vertical cut's critical height is Culmann's at 90 deg.
        assert!((m.critical_height_at(FRAC_PI_2) - m.critical_height).abs() < 1e-12 * m.critical_height);
        assert_eq!(m.tan_standing(0.99 * m.critical_height), f64::INFINITY);
        for deg in [30.0, 40.0, 55.0, 70.0, 85.0, 89.9] {
            let beta = f64::to_radians(deg);
            let h = m.critical_height_at(beta);
            assert!(h > m.critical_height, "{deg}");
            let tan = m.tan_standing(h);
            assert!((tan.atan() - beta).abs() < 1e-9, "{deg} deg: {} deg", tan.atan().to_degrees());
        }
        // Very tall faces tend to phi; never below repose.
        assert!((m.tan_standing(1e9).atan() - 25f64.to_radians()).abs() < 1e-4);
        let weak = ErosionMaterial::from_strength(0.8, 1.0, 25f64.to_radians(), 10.0, 18_000.0);
        assert_eq!(weak.tan_standing(100.0), 0.8);
    }

    #[test]
    fn a_tall_column_spreads_into_a_cone_at_repose_alike_along_axes_and_diagonals() {
        let mut g = flat(41, 41);
        spike(&mut g, 20, 20, 3.0, E_LOOSE);
        let before = g.solid_volume();
        let er = run(&mut g, cell_rect(20, 20), 100_000);
        assert_eq!(er.pending(), 0, "converged");
        assert!(((g.solid_volume() - before) / before).abs() < 1e-12);
        // The stop rule leaves every excess at or below the tolerance (plus rounding).
        let worst = worst_excess_slope(&g, tan33());
        assert!(worst <= EXCESS_TOLERANCE + 1e-9, "{worst}");
        // It is a cone, not a flattened pile: its flanks stand at repose. 0.03 m^3 in a
        // cone of slope tan 33 deg has a radius of 0.35 m and stands 0.23 m high; a pile
        // flattened by overshoot would stand far lower.
        assert!(worst > -0.05, "{worst}");
        let h = |ix: usize, iy: usize| g.height(g.index(ix, iy)) - 0.5;
        assert!(h(20, 20) > 3.0 * CELL * tan33(), "{}", h(20, 20));
        // Isotropic: at the same distance along an axis and a diagonal, the same height to
        // within one cell's rise at repose.
        for k in 1..8 {
            let (axis, diag) = (
                h(20 + k, 20),
                h(20 + (k as f64 / SQRT_2).round() as usize, 20 + (k as f64 / SQRT_2).round() as usize),
            );
            let r_diag = SQRT_2 * (k as f64 / SQRT_2).round();
            let expect = (k as f64 - r_diag) * CELL * tan33();
            assert!(
                (diag - axis - expect).abs() <= CELL * tan33() + 1e-9,
                "k {k}: axis {axis}, diagonal {diag}"
            );
        }
    }

    #[test]
    fn a_ridge_along_the_diagonal_settles_at_repose_across_it() {
        // A loose ridge along the diagonal ix + iy = 20, 0.6 m high: the 4-neighbour rule left it
        // at atan(sqrt 2 tan 33 deg) = 42.6 deg; 8 neighbours put it at 33 deg.
        let n = 21;
        let mut g = flat(n, n);
        for iy in 0..n {
            for ix in 0..n {
                if (ix + iy) as isize - 20 == 0 {
                    spike(&mut g, ix, iy, 0.6, E_LOOSE);
                }
            }
        }
        run_all(&mut g, 100_000);
        let mut steepest = 0.0_f64;
        for iy in 2..n - 3 {
            for ix in 2..n - 3 {
                let hh = |x: usize, y: usize| g.height(g.index(x, y));
                let gx =
                    ((hh(ix + 1, iy) - hh(ix, iy)) + (hh(ix + 1, iy + 1) - hh(ix, iy + 1))) / (2.0 * CELL);
                let gy =
                    ((hh(ix, iy + 1) - hh(ix, iy)) + (hh(ix + 1, iy + 1) - hh(ix + 1, iy))) / (2.0 * CELL);
                steepest = steepest.max(gx.hypot(gy).atan().to_degrees());
            }
        }
        assert!((steepest - 33.0).abs() < 3.0, "{steepest}");
    }

    #[test]
    fn solids_are_conserved_even_when_soil_bulks() {
        let mut g = flat(25, 25);
        // Dense loose-flagged soil (e = 0.6) landing loose (e = 0.85) grows in volume, not
        // in solids.
        let i = g.index(12, 12);
        g.push_layer(i, Layer { thickness: 2.0, void_ratio: E_BED, material: 0, disturbed: true });
        spike(&mut g, 5, 7, 1.0, E_LOOSE);
        let before = g.solid_volume();
        run_all(&mut g, 100_000);
        let after = g.solid_volume();
        assert!(((after - before) / before).abs() < 1e-12, "{before} -> {after}");
        assert!(worst_excess_slope(&g, tan33()) <= EXCESS_TOLERANCE + 1e-9);
    }

    #[test]
    fn a_slope_below_its_limit_does_not_move() {
        let mut g = flat(12, 9);
        for iy in 0..9 {
            for ix in 0..12 {
                // 0.9 of repose along x, 0.4 along y: 0.92 of it along the diagonal.
                let h = (ix as f64 * 0.9 + iy as f64 * 0.4) * CELL * tan33();
                spike(&mut g, ix, iy, h + 0.01, E_LOOSE);
            }
        }
        let before = g.clone();
        let er = run_all(&mut g, 100);
        assert_eq!(er.pending(), 0);
        assert_eq!(g, before);
    }

    #[test]
    fn two_runs_are_bit_identical() {
        let mut a = flat(21, 17);
        spike(&mut a, 4, 5, 1.7, E_BED);
        spike(&mut a, 6, 5, 0.9, E_LOOSE);
        spike(&mut a, 15, 11, 2.3, E_LOOSE);
        let mut b = a.clone();
        let ea = run_all(&mut a, 7);
        let eb = run_all(&mut b, 7);
        assert_eq!(ea.pending, eb.pending);
        assert_eq!(a, b);
        let bits = |g: &Grid| g.surface().iter().map(|h| h.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
    }

    #[test]
    fn a_centred_spike_relaxes_nearly_symmetrically() {
        let n = 21;
        let mut g = flat(n, n);
        spike(&mut g, 10, 10, 2.5, E_LOOSE);
        run(&mut g, cell_rect(10, 10), 100_000);
        let h = |ix: usize, iy: usize| g.height(g.index(ix, iy));
        for iy in 0..n {
            for ix in 0..n {
                let v = h(ix, iy);
                for m in [h(n - 1 - ix, iy), h(ix, n - 1 - iy), h(iy, ix)] {
                    // Sequential visits: symmetric to the stopping tolerance's order, not bits.
                    assert!((v - m).abs() < 0.05 * CELL, "({ix}, {iy}): {v} vs {m}");
                }
            }
        }
    }

    #[test]
    fn undisturbed_cohesive_faces_stand_to_their_critical_height() {
        // phi 30 deg, c 1 kPa, gamma 18 kN/m^3: a vertical cut stands 0.385 m.
        let mat = ErosionMaterial::from_strength(tan33(), E_LOOSE, 30f64.to_radians(), 1000.0, 18_000.0);
        assert!((mat.critical_height - 0.3849).abs() < 1e-3, "{}", mat.critical_height);
        let (nx, ny) = (40, 3);
        for (cut, stands) in [(0.3, true), (1.0, false)] {
            // Undisturbed soil 1.5 m deep, cut down by `cut` for ix >= 20.
            let mut g = Grid::new(nx, ny, CELL, [0.0, 0.0], vec![0.0; nx * ny]);
            for iy in 0..ny {
                for ix in 0..nx {
                    let t = if ix >= 20 { 1.5 - cut } else { 1.5 };
                    let layer = Layer { thickness: t, void_ratio: E_BED, material: 0, disturbed: false };
                    g.push_layer(g.index(ix, iy), layer);
                }
            }
            let before = g.clone();
            let er = run_with_all(&mut g, mat, 100_000);
            assert_eq!(er.pending(), 0);
            if stands {
                assert_eq!(g, before, "a {cut} m cut is below its critical height");
                continue;
            }
            assert!(((g.solid_volume() - before.solid_volume()) / before.solid_volume()).abs() < 1e-12);
            // Each run of steps steeper than phi is a face: its steps stand no steeper than
            // the angle its height allows.
            let row: Vec<f64> = (0..nx).map(|ix| g.height(g.index(ix, 1))).collect();
            let steps: Vec<f64> = row.windows(2).map(|w| w[0] - w[1]).collect();
            let steep = CELL * 30f64.to_radians().tan();
            let (mut k, mut tallest, mut at_limit) = (0, 0.0, 0.0);
            while k < steps.len() {
                let start = k;
                while k < steps.len() && steps[k] > steep {
                    k += 1;
                }
                if k == start {
                    k += 1;
                    continue;
                }
                let face: f64 = steps[start..k].iter().sum();
                let limit = mat.tan_standing(face);
                let steepest = steps[start..k].iter().copied().fold(0.0, f64::max) / CELL;
                assert!(steepest <= limit + EXCESS_TOLERANCE + 1e-9, "{face} m face: {steepest} > {limit}");
                if face > tallest {
                    (tallest, at_limit) = (face, steepest / limit);
                }
            }
            // The cut failed (it was taller than a vertical face stands) and its face now
            // stands at the limit of its height, not gentler.
            assert!(tallest > mat.critical_height && tallest <= 1.0 + 1e-9, "{tallest}");
            assert!(at_limit > 0.9, "relaxed too far: {at_limit} of the limit");
            // The crest keeps its undisturbed soil; what slid lies loose at the toe.
            assert!(!g.top(g.index(0, 1)).unwrap().disturbed);
            assert!(g.top(g.index(21, 1)).is_some_and(|l| l.disturbed), "{row:?}");
        }
    }

    #[test]
    fn undisturbed_cohesionless_soil_stands_at_its_friction_angle() {
        // phi 40 deg above a 33 deg repose: a dense sand cut stands at 40 deg, not 33.
        let mat = ErosionMaterial::from_strength(tan33(), E_LOOSE, 40f64.to_radians(), 0.0, 18_000.0);
        let (nx, ny) = (30, 3);
        let mut g = Grid::new(nx, ny, CELL, [0.0, 0.0], vec![0.0; nx * ny]);
        for iy in 0..ny {
            for ix in 0..nx {
                let t = if ix >= 10 { 0.5 } else { 1.0 };
                g.push_layer(
                    g.index(ix, iy),
                    Layer { thickness: t, void_ratio: E_BED, material: 0, disturbed: false },
                );
            }
        }
        run_with_all(&mut g, mat, 100_000);
        let row: Vec<f64> = (0..nx).map(|ix| g.height(g.index(ix, 1))).collect();
        let steepest = row.windows(2).map(|w| (w[0] - w[1]) / CELL).fold(0.0, f64::max);
        let tan40 = 40f64.to_radians().tan();
        assert!(steepest <= tan40 + EXCESS_TOLERANCE + 1e-9 && steepest > 0.95 * tan40, "{steepest}");
    }

    #[test]
    fn held_cells_neither_give_nor_take_and_wait_for_release() {
        let mut g = flat(5, 5);
        let centre = g.index(2, 2);
        let held = g.index(3, 2);
        g.push_layer(centre, Layer { thickness: 1.0, void_ratio: E_LOOSE, material: 0, disturbed: true });
        let before = g.height(held);
        let mut er = Erosion::new(5, 5, vec![sandy()]);
        er.held_mut()[held] = true;
        let params = ErosionParams::new(20, 0.5).unwrap();
        er.mark(all(&g));
        er.step(&mut g, &params);
        assert_eq!(g.height(held), before);
        assert!(g.height(g.index(1, 2)) > before, "the spike relaxed the other way");
        // The centre still leans on the held cell: it waits, and gives once released.
        assert!(er.pending() > 0);
        er.held_mut()[held] = false;
        er.step(&mut g, &params);
        assert!(g.height(held) > before);
    }

    #[test]
    fn nothing_goes_below_bedrock_and_no_cell_overshoots() {
        // Bedrock steeper than repose under 2 cm of soil: the soil slides off the top.
        let (nx, ny) = (16, 3);
        let bedrock: Vec<f64> = (0..nx * ny).map(|i| (i % nx) as f64 * 2.0 * CELL).collect();
        let mut g = Grid::new(nx, ny, CELL, [0.0, 0.0], bedrock);
        for i in 0..nx * ny {
            g.push_layer(i, Layer { thickness: 0.02, void_ratio: E_LOOSE, material: 0, disturbed: true });
        }
        let before = g.solid_volume();
        run_all(&mut g, 100_000);
        for i in 0..nx * ny {
            assert!(g.height(i) >= g.bedrock()[i], "cell {i} below bedrock");
            assert!(g.column(i).iter().all(|l| l.thickness > 0.0));
        }
        assert!(g.column(nx - 1).is_empty(), "the top cell keeps {:?}", g.column(nx - 1));
        assert!(((g.solid_volume() - before) / before).abs() < 1e-12);

        // A one-cell pit in a ring of tall loose cells, fed from all eight: round by round
        // it fills, never rising above the ring that feeds it, and nothing rises above the
        // highest cell there was.
        let mut g = flat(5, 5);
        for iy in 1..4 {
            for ix in 1..4 {
                if (ix, iy) != (2, 2) {
                    spike(&mut g, ix, iy, 1.0, E_LOOSE);
                }
            }
        }
        let mut er = Erosion::new(5, 5, vec![sandy()]);
        er.mark(all(&g));
        let one = ErosionParams::new(1, 0.5).unwrap();
        for round in 0..50 {
            er.step(&mut g, &one);
            let pit = g.height(g.index(2, 2));
            let ring = NEIGHBOURS.map(|(dx, dy, _)| g.height(g.index((2 + dx) as usize, (2 + dy) as usize)));
            assert!(pit <= ring.iter().copied().fold(0.0, f64::max) + 1e-12, "round {round}: {pit} {ring:?}");
            assert!(g.surface().iter().all(|&h| h <= 1.5 + 1e-12), "round {round}");
        }
        assert_eq!(er.pending(), 0);
        assert!(g.height(g.index(2, 2)) > 0.5 + 2.0 * CELL * tan33());
    }

    #[test]
    fn only_the_marked_neighbourhood_is_visited() {
        let mut g = flat(60, 20);
        spike(&mut g, 10, 10, 1.5, E_LOOSE);
        spike(&mut g, 50, 10, 1.5, E_LOOSE);
        let er = run(&mut g, cell_rect(10, 10), 100_000);
        assert_eq!(er.pending(), 0);
        // The far spike was never visited.
        assert_eq!(g.height(g.index(50, 10)), 2.0);
        for iy in 0..20 {
            for ix in 30..60 {
                if (ix, iy) != (50, 10) {
                    assert_eq!(g.height(g.index(ix, iy)), 0.5, "({ix}, {iy})");
                }
            }
        }
        // Nothing marked: nothing to do.
        let mut er = Erosion::new(60, 20, vec![sandy()]);
        assert_eq!(er.step(&mut g, &ErosionParams::new(10, 0.5).unwrap()), 0);
    }
}
