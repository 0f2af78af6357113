//! Erosion: slopes steeper than the angle of repose relax (seed, "Compaction and Erosion",
//! after Holz 2009).
//!
//! Between 4-neighbours whose height difference exceeds `cell_size * tan(repose)` of the
//! higher cell's top material, soil slides from the higher cell to the lower one and lands
//! as a loose, disturbed layer. Each iteration is a Jacobi pass: every transfer is computed
//! from the same heights, then applied in a fixed order, so the result does not depend on
//! the scan direction and two runs give the same bits. Only a block of cells is visited,
//! growing by one cell per iteration around the cells that moved, so the cost follows the
//! work, not the map.

use super::grid::{CellRect, Grid, Layer};
use crate::soil::SoilMaterial;

/// An excess height difference at or below this fraction of the cell size counts as at
/// repose. Relaxation closes the excess geometrically, so without a floor it would never
/// stop; 1e-6 of a 0.1 m cell is 0.1 um, far below anything a vehicle or a camera sees.
pub const EXCESS_TOLERANCE: f64 = 1e-3;

/// How hard one call of [`Erosion::step`] relaxes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErosionParams {
    /// Most Jacobi passes per call (>= 1).
    pub max_iterations: usize,
    /// Fraction of a pair's excess height difference (beyond repose) moved per pass, in
    /// (0, 0.5]. The pair's difference closes by `2 * rate * excess`, so 0.5 puts a lone
    /// pair exactly at repose; above 0.5 a pair would overshoot.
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

/// `tan(angle of repose)` per material, the `repose_tan` of [`Erosion::step`].
pub fn repose_tangents(materials: &[SoilMaterial]) -> Vec<f64> {
    materials.iter().map(|m| m.erosion.angle_of_repose_deg.to_radians().tan()).collect()
}

/// The void ratio eroded soil lands at per material, the `loose_void_ratio` of
/// [`Erosion::step`]: the loosest state, `e_max`, as for any soil poured onto a slope.
pub fn loose_void_ratios(materials: &[SoilMaterial]) -> Vec<f64> {
    materials.iter().map(|m| m.density.void_ratio_max).collect()
}

/// Solid taken from a donor, waiting to be shared among its receivers.
#[derive(Clone, Copy, Debug)]
struct Piece {
    donor: usize,
    material: u16,
    solid: f64,
}

/// The erosion solver: scratch buffers sized once for one grid.
#[derive(Clone, Debug)]
pub struct Erosion {
    nx: usize,
    ny: usize,
    /// Thickness (donor's, m) moved across the edge from cell `i` to `i + 1`; negative
    /// when it moves the other way. Only edges inside the active block are meaningful.
    flow_x: Vec<f64>,
    /// The same for the edge from `i` to `i + nx`.
    flow_y: Vec<f64>,
    /// Per cell, the sum of its unscaled outgoing flows.
    out: Vec<f64>,
    /// Per donor, the factor its outgoing flows are scaled by (supply and overshoot).
    give: Vec<f64>,
    /// Per donor, the largest height gained per height lost over the layers it may give.
    bulk: Vec<f64>,
    /// Per receiver, the factor its incoming flows are scaled by (overshoot).
    take: Vec<f64>,
    /// Pieces taken this pass; keeps its capacity between calls, so it stops allocating
    /// once it has seen the largest pass.
    taken: Vec<Piece>,
    /// Cells a tool holds in place: no soil flows into or out of them.
    held: Vec<bool>,
}

impl Erosion {
    /// A solver for an `nx` by `ny` grid.
    pub fn new(nx: usize, ny: usize) -> Self {
        let n = nx * ny;
        Self {
            nx,
            ny,
            flow_x: vec![0.0; n],
            flow_y: vec![0.0; n],
            out: vec![0.0; n],
            give: vec![0.0; n],
            bulk: vec![0.0; n],
            take: vec![0.0; n],
            taken: Vec::with_capacity(4 * (nx + ny)),
            held: vec![false; n],
        }
    }

    /// Cells whose soil a tool holds in place (a blade's face holds the wedge ahead of its
    /// edge): no soil flows into or out of them. The caller sets the ones it needs before
    /// [`Erosion::step`] and clears them after; all start clear.
    pub fn held_mut(&mut self) -> &mut [bool] {
        &mut self.held
    }

    /// Relaxes the slopes in `region` grown by one cell, and around whatever moves, until
    /// nothing moves or `params.max_iterations` passes. `repose_tan[m]` is tan(angle of
    /// repose) of material `m`, `loose_void_ratio[m]` the void ratio its eroded soil lands
    /// at (see [`repose_tangents`], [`loose_void_ratios`]). Solids move exactly: what leaves
    /// one cell lands on its neighbours. Returns the block of cells that changed
    /// ([`CellRect::EMPTY`] if none): where to relax next step.
    pub fn step(
        &mut self,
        grid: &mut Grid,
        repose_tan: &[f64],
        loose_void_ratio: &[f64],
        region: CellRect,
        params: &ErosionParams,
    ) -> CellRect {
        assert_eq!((grid.nx(), grid.ny()), (self.nx, self.ny), "Erosion was built for another grid size");
        debug_assert!(params.rate > 0.0 && params.rate <= 0.5, "rate must be in (0, 0.5]");
        let mut active = region.grown(1, self.nx, self.ny);
        let mut changed = CellRect::EMPTY;
        for _ in 0..params.max_iterations {
            if active.is_empty() {
                break;
            }
            let moved = self.pass(grid, repose_tan, loose_void_ratio, &active, params.rate);
            if moved.is_empty() {
                break;
            }
            changed = changed.union(&moved);
            active = moved.grown(1, self.nx, self.ny);
        }
        changed
    }

    /// The neighbours of cell (ix, iy) inside `a`, each with the flow from this cell to it
    /// (negative when it flows in). Order: -x, +x, -y, +y.
    #[inline]
    fn links(&self, a: &CellRect, ix: usize, iy: usize) -> [Option<(usize, f64)>; 4] {
        let i = iy * self.nx + ix;
        let nx = self.nx;
        [
            (ix > a.ix0).then(|| (i - 1, -self.flow_x[i - 1])),
            (ix + 1 < a.ix1).then(|| (i + 1, self.flow_x[i])),
            (iy > a.iy0).then(|| (i - nx, -self.flow_y[i - nx])),
            (iy + 1 < a.iy1).then(|| (i + nx, self.flow_y[i])),
        ]
    }

    /// One Jacobi pass over block `a`; returns the block of cells that changed.
    fn pass(
        &mut self,
        grid: &mut Grid,
        repose_tan: &[f64],
        loose: &[f64],
        a: &CellRect,
        rate: f64,
    ) -> CellRect {
        let nx = self.nx;
        let gentlest = repose_tan.iter().copied().fold(f64::INFINITY, f64::min);
        let min_rise = grid.cell_size() * (gentlest + EXCESS_TOLERANCE);

        // 1. Unscaled flows across every edge inside the block, from the heights as they are.
        for (ix, iy) in cells(*a) {
            self.out[iy * nx + ix] = 0.0;
        }
        for (ix, iy) in cells(*a) {
            let i = iy * nx + ix;
            if ix + 1 < a.ix1 {
                let q = if self.held[i] || self.held[i + 1] {
                    0.0
                } else {
                    pair_flow(grid, i, i + 1, repose_tan, loose, rate, min_rise)
                };
                self.flow_x[i] = q;
                self.add_out(i, i + 1, q);
            }
            if iy + 1 < a.iy1 {
                let q = if self.held[i] || self.held[i + nx] {
                    0.0
                } else {
                    pair_flow(grid, i, i + nx, repose_tan, loose, rate, min_rise)
                };
                self.flow_y[i] = q;
                self.add_out(i, i + nx, q);
            }
        }

        // 2. Donor scale: give no more than lies above bedrock, and never end below a
        // neighbour fed, even if that neighbour's soil bulks as much as the worst layer.
        for (ix, iy) in cells(*a) {
            let i = iy * nx + ix;
            let total = self.out[i];
            if !(total > 0.0) {
                continue;
            }
            let h = grid.height(i);
            let avail = h - grid.bedrock()[i];
            let b = worst_bulking(grid.column(i), total.min(avail), loose);
            let mut s = (avail / total).min(1.0);
            for (j, f) in self.links(a, ix, iy).into_iter().flatten() {
                if f > 0.0 {
                    s = s.min((h - grid.height(j)) / (total + b * f));
                }
            }
            self.give[i] = s.max(0.0);
            self.bulk[i] = b;
        }

        // 3. Receiver scale: a cell fed from several sides must not end above a donor.
        for (ix, iy) in cells(*a) {
            let i = iy * nx + ix;
            let links = self.links(a, ix, iy);
            let gain: f64 = links
                .iter()
                .flatten()
                .filter(|(_, f)| *f < 0.0)
                .map(|&(j, f)| -f * self.give[j] * self.bulk[j])
                .sum();
            let mut s = 1.0_f64;
            if gain > 0.0 {
                let h = grid.height(i);
                for &(j, f) in links.iter().flatten() {
                    if f < 0.0 {
                        let donor_end = grid.height(j) - self.give[j] * self.out[j];
                        s = s.min((donor_end - h) / gain);
                    }
                }
            }
            self.take[i] = s.max(0.0);
        }

        // 4. Final flows, and the block they touch.
        let mut moved = CellRect::EMPTY;
        for (ix, iy) in cells(*a) {
            let i = iy * nx + ix;
            if ix + 1 < a.ix1 {
                self.flow_x[i] = self.scaled(i, i + 1, self.flow_x[i]);
                if self.flow_x[i] != 0.0 {
                    moved = moved.union(&CellRect { ix0: ix, ix1: ix + 2, iy0: iy, iy1: iy + 1 });
                }
            }
            if iy + 1 < a.iy1 {
                self.flow_y[i] = self.scaled(i, i + nx, self.flow_y[i]);
                if self.flow_y[i] != 0.0 {
                    moved = moved.union(&CellRect { ix0: ix, ix1: ix + 1, iy0: iy, iy1: iy + 2 });
                }
            }
        }
        if moved.is_empty() {
            return moved;
        }

        // 5. Take everything first, so no donor gives soil that landed on it this pass.
        self.taken.clear();
        for (ix, iy) in cells(moved) {
            let i = iy * nx + ix;
            let total: f64 = self.links(a, ix, iy).iter().flatten().map(|(_, f)| f.max(0.0)).sum();
            if total > 0.0 {
                let taken = &mut self.taken;
                grid.take_top(i, total, |material, solid, _| taken.push(Piece { donor: i, material, solid }));
            }
        }

        // 6. Share each piece among the donor's receivers in proportion to their flows; the
        // last one gets the remainder so the solids add up.
        for k in 0..self.taken.len() {
            let p = self.taken[k];
            let links = self.links(a, p.donor % nx, p.donor / nx);
            let total: f64 = links.iter().flatten().map(|(_, f)| f.max(0.0)).sum();
            let mut receivers = links.iter().flatten().filter(|(_, f)| *f > 0.0).count();
            let mut left = p.solid;
            let e = loose[p.material as usize];
            for &(j, f) in links.iter().flatten() {
                if f > 0.0 {
                    receivers -= 1;
                    let share = if receivers == 0 { left } else { p.solid * (f / total) };
                    left -= share;
                    grid.deposit(j, share, p.material, e);
                }
            }
        }
        moved
    }

    /// Adds flow `q` (from `i` to `j`, negative for `j` to `i`) to its donor's total.
    #[inline]
    fn add_out(&mut self, i: usize, j: usize, q: f64) {
        if q > 0.0 {
            self.out[i] += q;
        } else if q < 0.0 {
            self.out[j] -= q;
        }
    }

    /// Flow `q` from `i` to `j` scaled by its donor's and its receiver's factors.
    #[inline]
    fn scaled(&self, i: usize, j: usize, q: f64) -> f64 {
        if q > 0.0 {
            q * self.give[i] * self.take[j]
        } else if q < 0.0 {
            q * self.give[j] * self.take[i]
        } else {
            0.0
        }
    }
}

/// The cells of block `a`, row by row: the fixed order every pass visits them in.
fn cells(a: CellRect) -> impl Iterator<Item = (usize, usize)> {
    (a.iy0..a.iy1).flat_map(move |iy| (a.ix0..a.ix1).map(move |ix| (ix, iy)))
}

/// Unscaled thickness (donor's, m) moving from `i` to `j` (negative: from `j` to `i`).
fn pair_flow(
    grid: &Grid,
    i: usize,
    j: usize,
    repose_tan: &[f64],
    loose: &[f64],
    rate: f64,
    min_rise: f64,
) -> f64 {
    let d = grid.height(i) - grid.height(j);
    // Most pairs are gentler than any material's repose: decide from the heights alone,
    // before reading the donor's column.
    if d.abs() <= min_rise {
        return 0.0;
    }
    let (donor, diff, sign) = if d > 0.0 { (i, d, 1.0) } else { (j, -d, -1.0) };
    // Bare bedrock does not erode.
    let Some(top) = grid.top(donor) else { return 0.0 };
    let m = top.material as usize;
    let excess = diff - grid.cell_size() * repose_tan[m];
    if !(excess > EXCESS_TOLERANCE * grid.cell_size()) {
        return 0.0;
    }
    // The receiver rises by `bulking` per metre the donor loses; split the closure of
    // `2 rate excess` between the two accordingly.
    let bulking = (1.0 + loose[m]) / (1.0 + top.void_ratio);
    sign * 2.0 * rate * excess / (1.0 + bulking)
}

/// The largest height gained per height lost, `(1 + e_loose) / (1 + e)`, over the layers
/// within `depth` of the top of column `col`.
fn worst_bulking(col: &[Layer], depth: f64, loose: &[f64]) -> f64 {
    let mut worst = 0.0_f64;
    let mut reached = 0.0;
    for l in col.iter().rev() {
        worst = worst.max((1.0 + loose[l.material as usize]) / (1.0 + l.void_ratio));
        reached += l.thickness;
        if reached >= depth {
            break;
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    const CELL: f64 = 0.1;
    const E_BED: f64 = 0.6;
    const E_LOOSE: f64 = 0.85;

    fn tan33() -> f64 {
        33.0_f64.to_radians().tan()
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

    fn cell_rect(ix: usize, iy: usize) -> CellRect {
        CellRect { ix0: ix, ix1: ix + 1, iy0: iy, iy1: iy + 1 }
    }

    #[test]
    fn held_cells_neither_give_nor_take() {
        // A spike next to a held cell: nothing crosses into the held cell.
        let mut g = flat(5, 5);
        let centre = g.index(2, 2);
        let held = g.index(3, 2);
        g.push_layer(centre, Layer { thickness: 1.0, void_ratio: E_LOOSE, material: 0, disturbed: true });
        let before = g.height(held);
        let mut er = Erosion::new(5, 5);
        er.held_mut()[held] = true;
        let params = ErosionParams::new(20, 0.5).unwrap();
        let all = CellRect { ix0: 0, ix1: 5, iy0: 0, iy1: 5 };
        er.step(&mut g, &[tan33()], &[E_LOOSE], all, &params);
        assert_eq!(g.height(held), before);
        assert!(g.height(g.index(1, 2)) > before, "the spike relaxed the other way");
    }

    fn run(g: &mut Grid, region: CellRect, iterations: usize) -> CellRect {
        let mut er = Erosion::new(g.nx(), g.ny());
        let params = ErosionParams::new(iterations, 0.5).unwrap();
        er.step(g, &[tan33()], &[E_LOOSE], region, &params)
    }

    /// The steepest 4-neighbour height difference, m.
    fn steepest(g: &Grid) -> f64 {
        let mut worst = 0.0_f64;
        for iy in 0..g.ny() {
            for ix in 0..g.nx() {
                let h = g.height(g.index(ix, iy));
                if ix + 1 < g.nx() {
                    worst = worst.max((h - g.height(g.index(ix + 1, iy))).abs());
                }
                if iy + 1 < g.ny() {
                    worst = worst.max((h - g.height(g.index(ix, iy + 1))).abs());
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
    fn material_tables_come_from_the_presets() {
        let sand = SoilMaterial::preset("sand").unwrap();
        assert!((repose_tangents(std::slice::from_ref(&sand))[0] - tan33()).abs() < 1e-15);
        assert_eq!(loose_void_ratios(&[sand]), [0.85]);
    }

    #[test]
    fn a_tall_column_spreads_into_a_cone_at_repose() {
        let mut g = flat(31, 31);
        spike(&mut g, 15, 15, 3.0, E_LOOSE);
        let region = cell_rect(15, 15);
        let changed = run(&mut g, region, 100_000);
        // Converged: another call finds nothing to move.
        assert_eq!(run(&mut g, changed, 100_000), CellRect::EMPTY);
        // The stop rule leaves every excess at or below the tolerance (plus rounding).
        let limit = CELL * tan33();
        let steepest = steepest(&g);
        assert!(steepest <= limit + EXCESS_TOLERANCE * CELL + 1e-12, "{steepest} > {limit}");
        // It is a cone, not a flattened pile: the flanks stand at repose.
        assert!(steepest > 0.99 * limit, "{steepest}");
        // 0.03 m^3 in a square-based pyramid of slope `limit` per cell stands about 3.8
        // steps high; a pile flattened by overshoot would stand far lower.
        assert!(g.height(g.index(15, 15)) > 0.5 + 3.5 * limit, "{}", g.height(g.index(15, 15)));
        assert!(!changed.is_empty() && changed.ix1 - changed.ix0 < 31, "{changed:?}");
    }

    #[test]
    fn solids_are_conserved_even_when_soil_bulks() {
        let mut g = flat(25, 25);
        // Dense strata (e = 0.6) landing loose (e = 0.85) grows in volume, not in solids.
        spike(&mut g, 12, 12, 2.0, E_BED);
        spike(&mut g, 5, 7, 1.0, E_LOOSE);
        let before = g.solid_volume();
        let all = CellRect { ix0: 0, ix1: 25, iy0: 0, iy1: 25 };
        run(&mut g, all, 100_000);
        let after = g.solid_volume();
        assert!(((after - before) / before).abs() < 1e-12, "{before} -> {after}");
        assert!(steepest(&g) <= CELL * tan33() * (1.0 + 1e-5));
    }

    #[test]
    fn a_slope_below_repose_does_not_move() {
        let mut g = flat(12, 9);
        for iy in 0..9 {
            for ix in 0..12 {
                // 0.9 of repose along x, 0.5 along y.
                let h = (ix as f64 * 0.9 + iy as f64 * 0.5) * CELL * tan33();
                spike(&mut g, ix, iy, h + 0.01, E_LOOSE);
            }
        }
        let before = g.clone();
        let all = CellRect { ix0: 0, ix1: 12, iy0: 0, iy1: 9 };
        assert_eq!(run(&mut g, all, 100), CellRect::EMPTY);
        assert_eq!(g, before);
    }

    #[test]
    fn two_runs_are_bit_identical() {
        let mut a = flat(21, 17);
        spike(&mut a, 4, 5, 1.7, E_BED);
        spike(&mut a, 6, 5, 0.9, E_LOOSE);
        spike(&mut a, 15, 11, 2.3, E_LOOSE);
        let mut b = a.clone();
        let all = CellRect { ix0: 0, ix1: 21, iy0: 0, iy1: 17 };
        let ra = run(&mut a, all, 37);
        let rb = run(&mut b, all, 37);
        assert_eq!(ra, rb);
        assert_eq!(a, b);
        let bits = |g: &Grid| g.surface().iter().map(|h| h.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
    }

    #[test]
    fn a_centred_spike_relaxes_symmetrically() {
        let n = 21;
        let mut g = flat(n, n);
        spike(&mut g, 10, 10, 2.5, E_BED);
        let region = cell_rect(10, 10);
        // Mid-relaxation and converged.
        for iterations in [7, 100_000] {
            let mut g = g.clone();
            run(&mut g, region, iterations);
            let h = |ix: usize, iy: usize| g.height(g.index(ix, iy));
            for iy in 0..n {
                for ix in 0..n {
                    let v = h(ix, iy);
                    for (name, m) in [
                        ("x mirror", h(n - 1 - ix, iy)),
                        ("y mirror", h(ix, n - 1 - iy)),
                        ("transpose", h(iy, ix)),
                    ] {
                        assert!(
                            (v - m).abs() < 1e-12,
                            "{name} at ({ix}, {iy}), {iterations} passes: {v} vs {m}"
                        );
                    }
                }
            }
        }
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
        let all = CellRect { ix0: 0, ix1: nx, iy0: 0, iy1: ny };
        run(&mut g, all, 100_000);
        for i in 0..nx * ny {
            assert!(g.height(i) >= g.bedrock()[i], "cell {i} below bedrock");
            assert!(g.column(i).iter().all(|l| l.thickness > 0.0));
        }
        assert!(g.column(nx - 1).is_empty(), "the top cell keeps {:?}", g.column(nx - 1));
        assert!(((g.solid_volume() - before) / before).abs() < 1e-12);

        // A one-cell pit fed from four sides ends no higher than its donors after one pass.
        let mut g = flat(5, 5);
        for iy in 1..4 {
            for ix in 1..4 {
                if (ix, iy) != (2, 2) {
                    spike(&mut g, ix, iy, 1.0, E_BED);
                }
            }
        }
        run(&mut g, cell_rect(2, 2), 1);
        let pit = g.height(g.index(2, 2));
        for (ix, iy) in [(1, 2), (3, 2), (2, 1), (2, 3)] {
            assert!(pit <= g.height(g.index(ix, iy)) + 1e-12, "pit {pit} above ({ix}, {iy})");
        }
    }

    #[test]
    fn cells_outside_the_changed_block_are_untouched() {
        let mut g = flat(60, 20);
        spike(&mut g, 10, 10, 1.5, E_LOOSE);
        spike(&mut g, 50, 10, 1.5, E_LOOSE);
        let before = g.clone();
        let changed = run(&mut g, cell_rect(10, 10), 100_000);
        assert!(!changed.is_empty());
        assert!(changed.ix1 <= 30, "{changed:?}");
        for iy in 0..20 {
            for ix in 0..60 {
                let inside =
                    (changed.ix0..changed.ix1).contains(&ix) && (changed.iy0..changed.iy1).contains(&iy);
                let i = g.index(ix, iy);
                if !inside {
                    assert_eq!(g.column(i), before.column(i), "cell ({ix}, {iy})");
                    assert_eq!(g.height(i).to_bits(), before.height(i).to_bits());
                }
            }
        }
        // The far spike was never visited.
        assert_eq!(g.height(g.index(50, 10)), 2.0);
        assert_eq!(run(&mut g, CellRect::EMPTY, 10), CellRect::EMPTY);
    }
}
