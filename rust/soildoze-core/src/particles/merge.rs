//! Particles leaving the solver: those at rest on the grid merge back into it as loose
//! soil (volume-preserving), those off the domain spill, and the count is brought to the
//! limit (never by deleting soil).

use super::*;

impl Particles {
    /// Merges the particles at rest on the grid (and the oldest or slowest beyond the
    /// limit) into it, counts the ones off the domain as spilled.
    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    pub(super) fn merge_and_spill(
        &mut self,
        grid: &mut Grid,
        dt: f64,
        report: &mut ParticleReport,
    ) -> CellRect {
        let r = self.config.radius_m;
        let n = self.pos.len();
        let mut gone = std::mem::take(&mut self.scratch.gone);
        gone.clear();
        gone.resize(n, false);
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
            // At rest: slow (most particles in flight or pushed are not: the grid is not
            // sampled for them) and on the ground.
            let slow = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < v2;
            if slow && p[2] - r <= grid.sample(p[0], p[1]) + 0.25 * r {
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
                if gone[i] {
                    continue;
                }
                self.pos[k] = self.pos[i];
                self.prev[k] = self.prev[i];
                self.vel[k] = self.vel[i];
                self.solid[k] = self.solid[i];
                self.material[k] = self.material[i];
                self.rest[k] = self.rest[i];
                self.birth[k] = self.birth[i];
                k += 1;
            }
            for v in [&mut self.pos, &mut self.prev, &mut self.vel] {
                v.truncate(k);
            }
            self.solid.truncate(k);
            self.material.truncate(k);
            self.rest.truncate(k);
            self.birth.truncate(k);
        }
        self.scratch.gone = gone;
        changed
    }
}

/// Deposits `solid` m^3 on the (up to) four cells around (x, y), shared bilinearly
/// between their centres; the last share is the remainder, so the shares add up exactly.
/// Returns the solid that fell off the grid (counted as spilled) and the cells changed.
pub(super) fn deposit_bilinear(
    grid: &mut Grid,
    x: f64,
    y: f64,
    solid: f64,
    m: u16,
    e: f64,
) -> (f64, CellRect) {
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
