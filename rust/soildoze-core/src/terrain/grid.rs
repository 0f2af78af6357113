//! The height grid: per cell a column of soil layers on bedrock.
//!
//! Cells are row-major `(ny, nx)`, index `iy * nx + ix`, centres at
//! `origin + (i + 0.5) * cell_size` (docs/design.md). Each column holds layers from the bottom
//! up, each with a thickness, a void ratio, a material and whether it is disturbed (loose
//! soil the blade or erosion moved) or undisturbed (the scene's strata). The soil ledger
//! counts solid volume, `thickness * cell_area / (1 + e)`.

use crate::soil::state::solid_volume;

/// One soil layer of a column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layer {
    /// Thickness, m (> 0).
    pub thickness: f64,
    /// Void ratio `e`.
    pub void_ratio: f64,
    /// Index of the layer's material in the scene's material list.
    pub material: u16,
    /// True for soil that was moved (cut, deposited, eroded); false for the scene's strata.
    pub disturbed: bool,
}

impl Layer {
    /// Solid thickness (thickness / (1 + e)), m: solid volume per unit cell area.
    pub fn solid_thickness(&self) -> f64 {
        self.thickness / (1.0 + self.void_ratio)
    }
}

/// An axis-aligned block of cells `[ix0, ix1) x [iy0, iy1)`, for marking what changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellRect {
    /// First column.
    pub ix0: usize,
    /// One past the last column.
    pub ix1: usize,
    /// First row.
    pub iy0: usize,
    /// One past the last row.
    pub iy1: usize,
}

impl CellRect {
    /// True when the block holds no cell.
    pub fn is_empty(&self) -> bool {
        self.ix0 >= self.ix1 || self.iy0 >= self.iy1
    }

    /// The smallest block holding both.
    pub fn union(&self, other: &CellRect) -> CellRect {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        CellRect {
            ix0: self.ix0.min(other.ix0),
            ix1: self.ix1.max(other.ix1),
            iy0: self.iy0.min(other.iy0),
            iy1: self.iy1.max(other.iy1),
        }
    }

    /// The block grown by `n` cells on every side, clipped to `nx` by `ny`.
    pub fn grown(&self, n: usize, nx: usize, ny: usize) -> CellRect {
        if self.is_empty() {
            return *self;
        }
        CellRect {
            ix0: self.ix0.saturating_sub(n),
            ix1: (self.ix1 + n).min(nx),
            iy0: self.iy0.saturating_sub(n),
            iy1: (self.iy1 + n).min(ny),
        }
    }

    /// The empty block.
    pub const EMPTY: CellRect = CellRect { ix0: 0, ix1: 0, iy0: 0, iy1: 0 };
}

/// The height grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    nx: usize,
    ny: usize,
    cell: f64,
    origin: [f64; 2],
    bedrock: Vec<f64>,
    columns: Vec<Vec<Layer>>,
    /// Surface height per cell, kept equal to bedrock + the column's thickness.
    surface: Vec<f64>,
    /// Solid thickness per cell (the column's `thickness / (1 + e)` summed, bottom first),
    /// kept with `surface`: the ledger then sums one contiguous array, not every layer.
    solid: Vec<f64>,
}

impl Grid {
    /// A grid of `nx` by `ny` cells of `cell_size` m with its corner at `origin`, every
    /// column empty on a bedrock at `bedrock` (row-major, `nx * ny` values).
    pub fn new(nx: usize, ny: usize, cell_size: f64, origin: [f64; 2], bedrock: Vec<f64>) -> Self {
        assert_eq!(bedrock.len(), nx * ny, "bedrock must hold nx * ny heights");
        Self {
            nx,
            ny,
            cell: cell_size,
            origin,
            surface: bedrock.clone(),
            bedrock,
            columns: vec![Vec::new(); nx * ny],
            solid: vec![0.0; nx * ny],
        }
    }

    /// Makes this grid the one `Grid::new(nx, ny, cell_size, origin, vec![bedrock; nx * ny])`
    /// gives, keeping its allocations: every column keeps its room for layers, so the
    /// terrain of a new episode on a grid of the same size is laid without allocating.
    pub fn reset_flat(&mut self, nx: usize, ny: usize, cell_size: f64, origin: [f64; 2], bedrock: f64) {
        let n = nx * ny;
        (self.nx, self.ny, self.cell, self.origin) = (nx, ny, cell_size, origin);
        for v in [&mut self.bedrock, &mut self.surface] {
            v.clear();
            v.resize(n, bedrock);
        }
        self.solid.clear();
        self.solid.resize(n, 0.0);
        self.columns.truncate(n);
        for col in &mut self.columns {
            col.clear();
        }
        self.columns.resize_with(n, Vec::new);
    }

    /// Recomputes the surface and the solid thickness of column `i` after an edit.
    fn refresh(&mut self, i: usize) {
        let col = &self.columns[i];
        self.surface[i] = self.bedrock[i] + col.iter().map(|l| l.thickness).sum::<f64>();
        self.solid[i] = col.iter().map(Layer::solid_thickness).sum::<f64>();
    }

    /// Number of columns (x).
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Number of rows (y).
    pub fn ny(&self) -> usize {
        self.ny
    }

    /// Cell size, m.
    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    /// Area of one cell, m^2.
    pub fn cell_area(&self) -> f64 {
        self.cell * self.cell
    }

    /// World (x, y) of the grid's corner.
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// Linear index of cell (ix, iy).
    #[inline]
    pub fn index(&self, ix: usize, iy: usize) -> usize {
        iy * self.nx + ix
    }

    /// World (x, y) of the centre of cell (ix, iy).
    #[inline]
    pub fn cell_center(&self, ix: usize, iy: usize) -> [f64; 2] {
        [self.origin[0] + (ix as f64 + 0.5) * self.cell, self.origin[1] + (iy as f64 + 0.5) * self.cell]
    }

    /// The cell holding world point (x, y), if it is on the grid.
    #[inline]
    pub fn cell_at(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fx = (x - self.origin[0]) / self.cell;
        let fy = (y - self.origin[1]) / self.cell;
        if fx >= 0.0 && fy >= 0.0 && fx < self.nx as f64 && fy < self.ny as f64 {
            Some((fx as usize, fy as usize))
        } else {
            None
        }
    }

    /// Surface heights, row-major.
    pub fn surface(&self) -> &[f64] {
        &self.surface
    }

    /// Bedrock elevation under world (x, y), m; minus infinity off the grid (nothing
    /// stops a tool there).
    pub fn bedrock_at(&self, x: f64, y: f64) -> f64 {
        self.cell_at(x, y).map_or(f64::NEG_INFINITY, |(ix, iy)| self.bedrock()[self.index(ix, iy)])
    }

    /// Bedrock heights, row-major.
    pub fn bedrock(&self) -> &[f64] {
        &self.bedrock
    }

    /// Surface height of cell `i`.
    #[inline]
    pub fn height(&self, i: usize) -> f64 {
        self.surface[i]
    }

    /// The layers of cell `i`, bottom first.
    pub fn column(&self, i: usize) -> &[Layer] {
        &self.columns[i]
    }

    /// Surface height at world (x, y), bilinear between cell centres, clamped at the edges.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> f64 {
        let fx = ((x - self.origin[0]) / self.cell - 0.5).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((y - self.origin[1]) / self.cell - 0.5).clamp(0.0, (self.ny - 1) as f64);
        let (ix, iy) =
            ((fx as usize).min(self.nx.saturating_sub(2)), (fy as usize).min(self.ny.saturating_sub(2)));
        let (tx, ty) = (fx - ix as f64, fy - iy as f64);
        let ix1 = (ix + 1).min(self.nx - 1);
        let iy1 = (iy + 1).min(self.ny - 1);
        let h00 = self.surface[iy * self.nx + ix];
        let h10 = self.surface[iy * self.nx + ix1];
        let h01 = self.surface[iy1 * self.nx + ix];
        let h11 = self.surface[iy1 * self.nx + ix1];
        let a = h00 + tx * (h10 - h00);
        let b = h01 + tx * (h11 - h01);
        a + ty * (b - a)
    }

    /// Puts a layer on top of column `i` (merging it with a top layer of the same kind).
    pub fn push_layer(&mut self, i: usize, layer: Layer) {
        self.stack(i, layer);
        self.refresh(i);
    }

    /// Puts `layers` on column `i`, bottom first, as [`Self::push_layer`] one by one would
    /// (the column's totals summed once, not after each: a reset builds every column so).
    pub fn push_layers(&mut self, i: usize, layers: impl IntoIterator<Item = Layer>) {
        for layer in layers {
            self.stack(i, layer);
        }
        self.refresh(i);
    }

    /// [`Self::push_layer`] without updating the column's totals.
    fn stack(&mut self, i: usize, layer: Layer) {
        if !(layer.thickness > 0.0) {
            return;
        }
        let col = &mut self.columns[i];
        match col.last_mut() {
            Some(top)
                if top.material == layer.material
                    && top.disturbed == layer.disturbed
                    && top.void_ratio == layer.void_ratio =>
            {
                top.thickness += layer.thickness;
            }
            _ => col.push(layer),
        }
    }

    /// Deposits `solid` m^3 of `material` on cell `i` as loose soil at void ratio
    /// `void_ratio` (its thickness is `solid (1 + e) / cell_area`).
    pub fn deposit(&mut self, i: usize, solid: f64, material: u16, void_ratio: f64) {
        let thickness = solid * (1.0 + void_ratio) / self.cell_area();
        self.push_layer(i, Layer { thickness, void_ratio, material, disturbed: true });
    }

    /// Removes everything above height `z` from column `i` (never below bedrock), calling
    /// `take(material, solid_m3, void_ratio)` for each removed piece, top first. Returns
    /// the solid volume removed, m^3.
    pub fn cut_to(&mut self, i: usize, z: f64, mut take: impl FnMut(u16, f64, f64)) -> f64 {
        let z = z.max(self.bedrock[i]);
        let mut excess = self.surface[i] - z;
        if !(excess > 0.0) {
            return 0.0;
        }
        let area = self.cell_area();
        let col = &mut self.columns[i];
        let mut removed = 0.0;
        while excess > 0.0 {
            let Some(top) = col.last_mut() else { break };
            let cut = top.thickness.min(excess);
            let solid = solid_volume(cut * area, top.void_ratio);
            take(top.material, solid, top.void_ratio);
            removed += solid;
            excess -= cut;
            if cut >= top.thickness {
                col.pop();
            } else {
                top.thickness -= cut;
            }
        }
        self.refresh(i);
        removed
    }

    /// Removes up to `thickness` m from the top of column `i`, top layer first, calling
    /// `take` as [`Grid::cut_to`] does. Returns the solid volume removed, m^3.
    pub fn take_top(&mut self, i: usize, thickness: f64, take: impl FnMut(u16, f64, f64)) -> f64 {
        let z = self.surface[i] - thickness;
        self.cut_to(i, z, take)
    }

    /// Mutable access to the layers of column `i`, bottom first; the surface is
    /// recomputed when the closure returns. For compaction, which changes thickness and
    /// void ratio together.
    pub fn edit_column<R>(&mut self, i: usize, f: impl FnOnce(&mut Vec<Layer>) -> R) -> R {
        let r = f(&mut self.columns[i]);
        self.columns[i].retain(|l| l.thickness > 0.0);
        self.refresh(i);
        r
    }

    /// Total solid volume in the grid, m^3 (the grid's share of the soil ledger).
    pub fn solid_volume(&self) -> f64 {
        // Sum per column first (kept in `solid`), then over columns.
        sum_map(&self.solid, |v| v) * self.cell_area()
    }

    /// The top layer of cell `i`, if the column is not empty.
    pub fn top(&self, i: usize) -> Option<&Layer> {
        self.columns[i].last()
    }

    /// The layer of cell `i` at height `z` (the top one above the column, the bottom one
    /// below it), if the column is not empty.
    pub fn layer_at(&self, i: usize, z: f64) -> Option<&Layer> {
        let mut base = self.bedrock[i];
        let col = &self.columns[i];
        for l in col {
            if z < base + l.thickness {
                return Some(l);
            }
            base += l.thickness;
        }
        col.last()
    }

    /// The block of cells that a world-space box `[x0, x1] x [y0, y1]` touches, clipped
    /// to the grid (empty if it misses).
    pub fn rect_of(&self, x0: f64, x1: f64, y0: f64, y1: f64) -> CellRect {
        let to_i = |v: f64, o: f64, n: usize| (((v - o) / self.cell).floor().max(0.0) as usize).min(n);
        let r = CellRect {
            ix0: to_i(x0, self.origin[0], self.nx),
            ix1: to_i(x1, self.origin[0], self.nx - 1) + 1,
            iy0: to_i(y0, self.origin[1], self.ny),
            iy1: to_i(y1, self.origin[1], self.ny - 1) + 1,
        };
        if x1 < self.origin[0] || y1 < self.origin[1] {
            CellRect::EMPTY
        } else {
            r
        }
    }
}

/// `sum f(v)` over `values` in eight interleaved partial sums, combined in a fixed order,
/// so the same values always give the same bits. A single running sum makes each addition
/// wait for the one before (that latency was the whole cost of the ledger's and the grade
/// error's passes over the grid every env step); eight independent ones overlap and
/// vectorise.
pub fn sum_map(values: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let mut acc = [0.0; 8];
    let chunks = values.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += f(v);
        }
    }
    let head = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    rest.iter().fold(head, |t, &v| t + f(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_layer_grid() -> Grid {
        let mut g = Grid::new(4, 3, 0.1, [0.0, 0.0], vec![-1.0; 12]);
        for i in 0..12 {
            g.push_layer(i, Layer { thickness: 0.8, void_ratio: 0.6, material: 0, disturbed: false });
            g.push_layer(i, Layer { thickness: 0.2, void_ratio: 0.9, material: 1, disturbed: false });
        }
        g
    }

    #[test]
    fn a_reset_grid_equals_a_new_one_and_keeps_its_columns_room() {
        let mut g = two_layer_grid();
        g.deposit(5, 0.001, 2, 1.0);
        let room: Vec<usize> = g.columns.iter().map(Vec::capacity).collect();
        g.reset_flat(4, 3, 0.1, [0.0, 0.0], -2.0);
        assert_eq!(g, Grid::new(4, 3, 0.1, [0.0, 0.0], vec![-2.0; 12]));
        assert_eq!(g.columns.iter().map(Vec::capacity).collect::<Vec<_>>(), room);
        // Another shape: as new too.
        g.reset_flat(2, 5, 0.2, [1.0, -1.0], 0.5);
        assert_eq!(g, Grid::new(2, 5, 0.2, [1.0, -1.0], vec![0.5; 10]));
    }

    #[test]
    fn surface_follows_layers_and_cut_conserves_solids() {
        let mut g = two_layer_grid();
        assert!((g.height(5) - 0.0).abs() < 1e-15);
        let before = g.solid_volume();
        let mut taken = Vec::new();
        let removed = g.cut_to(5, -0.3, |m, s, e| taken.push((m, s, e)));
        // 0.2 m of material 1 then 0.1 m of material 0.
        assert_eq!(taken.len(), 2);
        assert_eq!((taken[0].0, taken[1].0), (1, 0));
        assert!((taken[0].1 - 0.2 * 0.01 / 1.9).abs() < 1e-15);
        assert!((taken[1].1 - 0.1 * 0.01 / 1.6).abs() < 1e-15);
        assert!((g.height(5) + 0.3).abs() < 1e-12);
        assert!((g.solid_volume() + removed - before).abs() < 1e-15);
        // Depositing it back restores the solids (the thickness differs: loose soil bulks).
        for (m, s, _) in taken {
            g.deposit(5, s, m, 1.0);
        }
        assert!((g.solid_volume() - before).abs() < 1e-15 * before.max(1.0));
        assert!(g.height(5) > -0.3);
    }

    #[test]
    fn sum_map_equals_a_plain_sum_to_round_off_at_every_length() {
        let v: Vec<f64> = (0..1003).map(|i| ((i * 7919) % 1000) as f64 * 1e-3 - 0.3).collect();
        for n in [0, 1, 7, 8, 9, 64, 1003] {
            let plain: f64 = v[..n].iter().map(|x| x * x).sum();
            let fast = sum_map(&v[..n], |x| x * x);
            assert!((fast - plain).abs() <= 1e-12 * plain.abs().max(1.0), "{n}: {fast} {plain}");
        }
    }

    #[test]
    fn kept_solid_volume_equals_the_layers_sum_bit_for_bit() {
        let fresh = |g: &Grid| {
            let columns: Vec<f64> = (0..g.nx() * g.ny())
                .map(|i| g.column(i).iter().map(Layer::solid_thickness).sum::<f64>())
                .collect();
            sum_map(&columns, |v| v) * g.cell_area()
        };
        let mut g = two_layer_grid();
        assert_eq!(g.solid_volume(), fresh(&g));
        g.cut_to(3, -0.45, |_, _, _| {});
        g.take_top(7, 0.13, |_, _, _| {});
        g.deposit(3, 1.7e-3, 1, 0.95);
        g.edit_column(5, |col| {
            col[0].thickness *= 0.9;
            col[0].void_ratio = 0.44;
            col[1].thickness = 0.0;
        });
        g.cut_to(0, -5.0, |_, _, _| {});
        assert_eq!(g.solid_volume(), fresh(&g));
    }

    #[test]
    fn cutting_stops_at_bedrock() {
        let mut g = two_layer_grid();
        g.cut_to(0, -5.0, |_, _, _| {});
        assert_eq!(g.height(0), -1.0);
        assert!(g.column(0).is_empty());
        assert_eq!(g.cut_to(0, -5.0, |_, _, _| {}), 0.0);
    }

    #[test]
    fn bilinear_sample_is_exact_on_a_plane() {
        let mut g = Grid::new(5, 4, 0.5, [1.0, -1.0], vec![-2.0; 20]);
        for iy in 0..4 {
            for ix in 0..5 {
                let [x, y] = g.cell_center(ix, iy);
                let i = g.index(ix, iy);
                g.push_layer(
                    i,
                    Layer {
                        thickness: 2.0 + 0.1 * x - 0.2 * y,
                        void_ratio: 0.7,
                        material: 0,
                        disturbed: false,
                    },
                );
            }
        }
        for (x, y) in [(1.6, -0.6), (2.3, 0.2), (2.9, 0.4)] {
            assert!((g.sample(x, y) - (0.1 * x - 0.2 * y)).abs() < 1e-12);
        }
        assert_eq!(g.cell_at(1.0, -1.0), Some((0, 0)));
        assert_eq!(g.cell_at(3.49, 0.99), Some((4, 3)));
        assert_eq!(g.cell_at(3.5, 0.0), None);
    }

    #[test]
    fn layer_lookup_by_height() {
        let g = two_layer_grid();
        assert_eq!(g.layer_at(0, -0.5).unwrap().material, 0);
        assert_eq!(g.layer_at(0, -0.1).unwrap().material, 1);
        assert_eq!(g.layer_at(0, 3.0).unwrap().material, 1);
    }
}
