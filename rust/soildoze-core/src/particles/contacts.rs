//! The contact passes of a substep: particle pairs, the grid under each particle and the
//! blade's moving plate, each with Coulomb friction on the relative displacement.

// The kernels index several per-particle arrays (and xyz components) in one loop.
#![allow(clippy::needless_range_loop)]

use super::*;

impl Particles {
    pub(super) fn mass(&self, i: usize) -> f64 {
        self.solid[i] * self.materials[self.material[i] as usize].unit_weight / GRAVITY
    }

    /// One pass over the contact pairs: a stabilising pass (`STAB`) on the start
    /// positions, or a solving pass on the predicted ones.
    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    pub(super) fn solve_pairs<const STAB: bool>(&mut self, r: f64, h: f64) {
        let d0 = 2.0 * r;
        let d02 = d0 * d0;
        let sep = self.config.max_separation_speed_m_s * h;
        let (pos, prev) = (&mut self.pos, &mut self.prev);
        for &Pair { i, j, share: si, mu } in &self.pairs {
            let (i, j) = (i as usize, j as usize);
            // The stabilising pass works on the start positions: it removes the overlaps
            // the step began with (moving the prediction alike), not the ones gravity's
            // prediction makes, which the later passes turn into contact velocities.
            let (pi, pj) = if STAB { (prev[i], prev[j]) } else { (pos[i], pos[j]) };
            let d = [pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2]];
            let dist2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            // Only overlaps act: the pairs carry no cohesion (module docs of `particles`).
            if dist2 >= d02 || dist2 < 1e-24 {
                continue;
            }
            let dist = dist2.sqrt();
            let inv = 1.0 / dist;
            let nrm = [d[0] * inv, d[1] * inv, d[2] * inv];
            // Shares by height (Macklin et al. 2014's mass scaling for stacks): the lower
            // particle counts as the heavier, so a pile's weight reaches the ground in a
            // few passes instead of creeping down one layer per pass.
            let sj = 1.0 - si;
            // Outside the stabilising pass an overlap is resolved no faster than the
            // separation speed limit (what is left, the next substep's stabilising
            // pass removes without adding velocity).
            let pen = if STAB { d0 - dist } else { (d0 - dist).min(sep) };
            let mut ci = [si * pen * nrm[0], si * pen * nrm[1], si * pen * nrm[2]];
            let mut cj = [sj * pen * nrm[0], sj * pen * nrm[1], sj * pen * nrm[2]];
            if !STAB {
                // Friction on the relative tangential displacement of this substep.
                let (qi, qj) = (prev[i], prev[j]);
                let rel = [
                    (pi[0] - qi[0]) - (pj[0] - qj[0]),
                    (pi[1] - qi[1]) - (pj[1] - qj[1]),
                    (pi[2] - qi[2]) - (pj[2] - qj[2]),
                ];
                let rn = rel[0] * nrm[0] + rel[1] * nrm[1] + rel[2] * nrm[2];
                let t = [rel[0] - rn * nrm[0], rel[1] - rn * nrm[1], rel[2] - rn * nrm[2]];
                let tl2 = t[0] * t[0] + t[1] * t[1] + t[2] * t[2];
                if tl2 > 0.0 {
                    let lim = mu * pen;
                    let k = if tl2 <= lim * lim { 1.0 } else { lim / tl2.sqrt() };
                    // Removes the fraction k of the slip, shared as the push is.
                    for c in 0..3 {
                        ci[c] += si * k * t[c];
                        cj[c] += sj * k * t[c];
                    }
                }
            }
            for c in 0..3 {
                pos[i][c] -= ci[c];
                pos[j][c] += cj[c];
                if STAB {
                    prev[i][c] -= ci[c];
                    prev[j][c] += cj[c];
                }
            }
        }
    }

    /// One pass against the ground planes (`ground`): a stabilising pass (`STAB`) on the
    /// start positions, or a solving pass on the predicted ones.
    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    pub(super) fn solve_ground<const STAB: bool>(&mut self, r: f64) {
        for i in 0..self.pos.len() {
            let [x0, y0, z0, gx, gy, inv] = self.ground[i];
            let nrm = [-gx * inv, -gy * inv, inv];
            let p = if STAB { self.prev[i] } else { self.pos[i] };
            let plane_z = z0 + gx * (p[0] - x0) + gy * (p[1] - y0);
            let dist = (p[2] - plane_z) * inv;
            if dist >= r {
                continue;
            }
            let pen = r - dist;
            let mut corr = [pen * nrm[0], pen * nrm[1], pen * nrm[2]];
            if !STAB {
                // Soil on soil (`ground_friction`), against the grid's motion: over a wedge
                // top the wedge's, the blade's (`riding`).
                let mu = self.materials[self.material[i] as usize].ground_friction;
                let q = self.prev[i];
                let g = if self.riding[i] { self.wedge_move } else { [0.0; 3] };
                let rel = [p[0] - q[0] - g[0], p[1] - q[1] - g[1], p[2] - q[2] - g[2]];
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
                if STAB {
                    self.prev[i][c] += corr[c];
                }
            }
        }
    }

    /// Pushes the particles out of the blade plate at `b1` (friction against its motion
    /// since `b0`). Adds to `slice_push` of the slice each contact is in front of the mass
    /// times correction, kg m (times 1/h, the impulse the blade gives the particles), and
    /// the moment about `about` of its negative (the particles on the blade), each at its
    /// contact point on the plate, kg m^2. Contacts in particle order: the sums are
    /// reproducible.
    #[inline(never)] // out of line: fewer instructions (callgrind), a profile per pass
    pub(super) fn solve_blade(&mut self, r: f64, b0: &BladeBox, b1: &BladeBox, about: [f64; 3]) {
        let (e, up, lat, nrm) = b1.frame();
        let (e0, _, _, nrm0) = b0.frame();
        let half = 0.5 * b1.width;
        let w_s = b1.width / self.slices as f64;
        let t = b1.thickness;
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let blade_move = [e[0] - e0[0], e[1] - e0[1], e[2] - e0[2]];
        for k in 0..self.near_blade.len() {
            let i = self.near_blade[k] as usize;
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
            // The contact's point on the plate, in its (up, lateral, normal) frame.
            let (dir_local, pen, at) = if out2 > 1e-24 {
                let o = out2.sqrt();
                if o >= r {
                    continue;
                }
                ([du / o, dl / o, dw / o], r - o, [cu, cl, cw])
            } else {
                // Centre inside the plate: out through the face it was in front of or
                // behind at the substep's start.
                let q = self.prev[i];
                let dq = [q[0] - e0[0], q[1] - e0[1], q[2] - e0[2]];
                let w0 = dot(&dq, &nrm0);
                if w0 >= -0.5 * t {
                    ([0.0, 0.0, 1.0], r - w, [cu, cl, 0.0])
                } else {
                    ([0.0, 0.0, -1.0], w + t + r, [cu, cl, -t])
                }
            };
            let dir = [
                dir_local[0] * up[0] + dir_local[1] * lat[0] + dir_local[2] * nrm[0],
                dir_local[0] * up[1] + dir_local[1] * lat[1] + dir_local[2] * nrm[1],
                dir_local[0] * up[2] + dir_local[1] * lat[2] + dir_local[2] * nrm[2],
            ];
            let mut corr = [pen * dir[0], pen * dir[1], pen * dir[2]];
            // Friction against the blade's own motion: the soil-steel friction tan(delta).
            let mu = self.materials[self.material[i] as usize].tool_friction;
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
            let mut on_blade = [0.0; 3];
            // The slice the contact is in front of.
            let ks = (((at[1] + half) / w_s) as usize).min(self.slices - 1);
            let acc = &mut self.slice_push[ks];
            for c in 0..3 {
                self.pos[i][c] += corr[c];
                acc[c] += m * corr[c];
                on_blade[c] = -m * corr[c];
            }
            let arm: [f64; 3] =
                std::array::from_fn(|c| e[c] + at[0] * up[c] + at[1] * lat[c] + at[2] * nrm[c] - about[c]);
            acc[3] += arm[1] * on_blade[2] - arm[2] * on_blade[1];
            acc[4] += arm[2] * on_blade[0] - arm[0] * on_blade[2];
            acc[5] += arm[0] * on_blade[1] - arm[1] * on_blade[0];
        }
    }
}

/// Height and gradient of the grid's bilinear surface at (x, y).
pub(super) fn ground_plane(grid: &Grid, x: f64, y: f64) -> (f64, f64, f64) {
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
