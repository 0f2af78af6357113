//! The particles' neighbour search: cell lists over particles sorted by cell, rebuilt
//! every substep.
//!
//! The particles are sorted by their cell of a uniform grid (z, then y, then x, so a row
//! of cells along x is one run of the sorted order; `Particles::sort_by_cell`). The 13
//! cells of the forward half of a cell's 3x3x3 neighbourhood, and the cell itself past the
//! particle, are then five runs of the order, found by pointers that only move forward
//! as the particle's cell does: every unordered pair is visited exactly once, in a fixed
//! order, with no hashing, no allocation and no lookup that depends on anything but the
//! positions and their order. The same inputs give the same pairs in the same order.
//!
//! The sort itself is an insertion sort on the cell keys: between substeps a particle
//! changes cell rarely and moves a short way along the order, so re-sorting costs about
//! one comparison per particle (a sort of `n log n` comparisons when the order is far
//! from sorted, as after a pour). Either way the order is by key, then by the previous
//! order: unique, so the algorithm does not change it.

/// Bits of a cell index per axis in a key.
const BITS: u32 = 21;
/// The largest cell index per axis.
const MAX: i64 = (1 << BITS) - 1;

/// The key of the cell with indices `c` (each in 0..=MAX): z, then y, then x.
#[inline]
fn key(c: [i64; 3]) -> u64 {
    ((c[2] as u64) << (2 * BITS)) | ((c[1] as u64) << BITS) | c[0] as u64
}

/// The cell indices of `key`.
#[inline]
fn unkey(k: u64) -> [i64; 3] {
    let m = MAX as u64;
    [(k & m) as i64, ((k >> BITS) & m) as i64, (k >> (2 * BITS)) as i64]
}

/// `v.floor()` as an integer (saturating; NaN gives 0), without the libm call the
/// baseline x86-64 target makes for `floor`.
#[inline]
fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v {
        t - 1
    } else {
        t
    }
}

/// A uniform lattice of cells of a size, fixed in the world (cell boundaries at whole
/// multiples of the size, so a particle's cell changes only when it crosses one): the
/// cell key of a point. Indices run 2^20 cells either side of the origin (161 km at the
/// task's 0.154 m); beyond, they clamp to the last cell, which stays correct (the pairs
/// are checked by distance), only slower.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellGrid {
    inv: f64,
}

impl CellGrid {
    /// Cells of size `cell`, m.
    pub fn new(cell: f64) -> Self {
        Self { inv: 1.0 / cell }
    }

    /// The cell indices of `p` (clamped to the grid).
    #[inline]
    fn cell(&self, p: &[f64; 3]) -> [i64; 3] {
        std::array::from_fn(|c| floor_i64(p[c] * self.inv).saturating_add(1 << (BITS - 1)).clamp(0, MAX))
    }

    /// The cell key of `p`.
    #[inline]
    pub fn key(&self, p: &[f64; 3]) -> u64 {
        key(self.cell(p))
    }
}

/// Sorts `keys` (cell key, index) by key, then by index, in place: by insertion while
/// that costs at most `8 n + 64` moves, else by `sort_unstable` (the same order: the
/// pairs are distinct). Returns false when `keys` was already sorted.
pub fn sort_keys(keys: &mut [(u64, u32)]) -> bool {
    let n = keys.len();
    let mut budget = 8 * n + 64;
    let mut moved = false;
    for i in 1..n {
        let x = keys[i];
        if keys[i - 1] <= x {
            continue;
        }
        moved = true;
        let mut j = i;
        while j > 0 && keys[j - 1] > x {
            keys[j] = keys[j - 1];
            j -= 1;
        }
        keys[j] = x;
        let cost = i - j;
        if cost >= budget {
            keys.sort_unstable();
            return true;
        }
        budget -= cost;
    }
    moved
}

/// The cells of particles sorted by cell ([`Cells::of`]): each distinct key and where its
/// run of the order starts, then a sentinel (`u64::MAX`, n). Reused between substeps.
#[derive(Clone, Debug, Default)]
pub struct Cells {
    cells: Vec<(u64, u32)>,
}

impl Cells {
    /// The runs of `keys` (ascending).
    pub fn of(&mut self, keys: &[u64]) {
        self.cells.clear();
        for (i, &k) in keys.iter().enumerate() {
            if self.cells.last().map(|c| c.0) != Some(k) {
                self.cells.push((k, i as u32));
            }
        }
        self.cells.push((u64::MAX, keys.len() as u32));
    }

    /// Every pair (i, j), i < j, of `pos` closer than `range`, once, appended to `out` in
    /// a fixed order (by cell, by i within it, then by the runs of cells). `pos` must be
    /// sorted by cells of at least `range` whose runs these are.
    pub fn pairs_within(&self, pos: &[[f64; 3]], range: f64, out: &mut Vec<(u32, u32)>) {
        let r2 = range * range;
        let cells = &self.cells;
        let nc = cells.len() - 1;
        // Rows of the forward half shell besides the particle's own: (dy, dz).
        const ROWS: [(i64, i64); 4] = [(1, 0), (-1, 1), (0, 1), (1, 1)];
        let mut lo_ptr = [0usize; 4];
        let mut hi_ptr = [0usize; 4];
        let mut len = out.len();
        let mut buf = std::mem::take(out);
        for c in 0..nc {
            let (k, s) = cells[c];
            let e = cells[c + 1].1 as usize;
            let [x, y, z] = unkey(k);
            // Its own cell past each particle and the next one along x.
            let own_end = if x < MAX && cells[c + 1].0 == k + 1 { cells[c + 2].1 as usize } else { e };
            let mut runs = [(0usize, 0usize); 4];
            for (r, &(dy, dz)) in ROWS.iter().enumerate() {
                let (yy, zz) = (y + dy, z + dz);
                if !(0..=MAX).contains(&yy) || zz > MAX {
                    continue;
                }
                let (a, b) = (key([(x - 1).max(0), yy, zz]), key([(x + 1).min(MAX), yy, zz]));
                let mut lo = lo_ptr[r];
                while cells[lo].0 < a {
                    lo += 1;
                }
                let mut hi = hi_ptr[r].max(lo);
                while cells[hi].0 <= b {
                    hi += 1;
                }
                lo_ptr[r] = lo;
                hi_ptr[r] = hi;
                runs[r] = (cells[lo].1 as usize, cells[hi].1 as usize);
            }
            // Room for every candidate of the cell's particles: written unconditionally
            // and kept when close, so no branch to mispredict.
            let per = (own_end - s as usize) + runs.iter().map(|&(f, t)| t - f).sum::<usize>();
            let need = len + (e - s as usize) * per;
            if buf.len() < need {
                buf.resize(2 * need + 64, (0, 0));
            }
            for i in s as usize..e {
                let p = pos[i];
                let a = i as u32;
                len = keep_close(&mut buf, len, a, i + 1, &pos[i + 1..own_end], p, r2);
                for &(from, to) in &runs {
                    len = keep_close(&mut buf, len, a, from, &pos[from..to], p, r2);
                }
            }
        }
        buf.truncate(len);
        *out = buf;
    }
}

/// Writes (a, first + k) for every `cand[k]` closer to `p` than `sqrt(r2)` into `buf` from
/// `len` on (`buf` must have room for all of them); returns the new length.
#[inline(always)]
fn keep_close(
    buf: &mut [(u32, u32)],
    mut len: usize,
    a: u32,
    first: usize,
    cand: &[[f64; 3]],
    p: [f64; 3],
    r2: f64,
) -> usize {
    for (k, q) in cand.iter().enumerate() {
        let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        buf[len] = (a, (first + k) as u32);
        len += usize::from(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r2);
    }
    len
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// `pos` sorted by cell with their keys, as the particles sort themselves.
    fn sorted(pos: Vec<[f64; 3]>, cell: f64) -> (Vec<[f64; 3]>, Vec<u64>) {
        let grid = CellGrid::new(cell);
        let mut keys: Vec<(u64, u32)> =
            pos.iter().enumerate().map(|(i, p)| (grid.key(p), i as u32)).collect();
        sort_keys(&mut keys);
        (keys.iter().map(|k| pos[k.1 as usize]).collect(), keys.iter().map(|k| k.0).collect())
    }

    fn brute(pos: &[[f64; 3]], range: f64) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                let d: f64 = (0..3).map(|c| (pos[i][c] - pos[j][c]).powi(2)).sum();
                if d < range * range {
                    out.push((i as u32, j as u32));
                }
            }
        }
        out
    }

    #[test]
    fn finds_exactly_the_brute_force_pairs_once() {
        let mut rng = Rng::new(1);
        for (cell, range) in [(0.1, 0.09), (0.1, 0.1), (0.05, 0.05)] {
            let pos: Vec<[f64; 3]> = (0..600)
                .map(|_| [rng.uniform(-1.0, 1.0), rng.uniform(-0.5, 0.5), rng.uniform(0.0, 0.4)])
                .collect();
            let (pos, keys) = sorted(pos, cell);
            let mut cells = Cells::default();
            cells.of(&keys);
            let mut got = Vec::new();
            cells.pairs_within(&pos, range, &mut got);
            assert!(got.iter().all(|&(i, j)| i < j));
            got.sort_unstable();
            let mut dedup = got.clone();
            dedup.dedup();
            assert_eq!(got.len(), dedup.len(), "a pair was found twice");
            let want = brute(&pos, range);
            assert!(!want.is_empty());
            assert_eq!(got, want);
        }
    }

    #[test]
    fn insertion_and_full_sorts_give_the_same_order() {
        let mut rng = Rng::new(3);
        for n in [0, 1, 2, 50, 700] {
            for shuffle in [0, 3, n] {
                let mut keys: Vec<(u64, u32)> =
                    (0..n).map(|i| ((rng.next_u64() % 40) / 4 * 4, i as u32)).collect();
                keys.sort_unstable();
                // A few (or all) moved to random keys.
                for _ in 0..shuffle.min(n) {
                    let i = (rng.next_u64() % n as u64) as usize;
                    keys[i].0 = rng.next_u64() % 40;
                }
                let mut want = keys.clone();
                want.sort_unstable();
                let changed = want != keys;
                assert_eq!(sort_keys(&mut keys), changed);
                assert_eq!(keys, want);
            }
        }
    }

    #[test]
    fn floor_matches_the_library_floor() {
        for v in [-2.5, -2.0, -1e-300, -0.0, 0.0, 0.3, 1.0, 1.999_999_999, 7e15, -7e15] {
            assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
        }
        assert_eq!(floor_i64(f64::NAN), 0);
    }
}
