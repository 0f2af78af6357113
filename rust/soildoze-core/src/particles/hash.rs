//! A uniform-grid spatial hash for the particles' neighbour search.
//!
//! Cells of a fixed size are hashed into a table of buckets (a power of two, about twice
//! the particle count); particles are counting-sorted into the buckets in index order, so
//! a bucket lists its particles in ascending index. A query visits a particle's own cell
//! and the 13 cells of the forward half of its 3x3x3 neighbourhood, and keeps only the
//! entries whose cell matches (buckets shared by hash collisions are filtered), so every
//! unordered pair is found exactly once, in a fixed order. No hash map, no iteration order
//! that depends on anything but the positions: the same positions give the same pairs.

/// Integer cell coordinates.
type Key = [i32; 3];

/// The 13 offsets of the forward half of the 26 neighbours (lexicographically after the
/// centre in (z, y, x)).
const HALF_SHELL: [Key; 13] = [
    [1, 0, 0],
    [-1, 1, 0],
    [0, 1, 0],
    [1, 1, 0],
    [-1, -1, 1],
    [0, -1, 1],
    [1, -1, 1],
    [-1, 0, 1],
    [0, 0, 1],
    [1, 0, 1],
    [-1, 1, 1],
    [0, 1, 1],
    [1, 1, 1],
];

/// The spatial hash; its buffers are kept between builds.
#[derive(Clone, Debug, Default)]
pub struct SpatialHash {
    inv_cell: f64,
    mask: usize,
    /// Bucket `b` holds `entries[start[b]..start[b + 1]]`.
    start: Vec<u32>,
    entries: Vec<u32>,
    keys: Vec<Key>,
    buckets: Vec<u32>,
}

#[inline]
fn bucket_of(k: Key, mask: usize) -> usize {
    let h = (k[0] as u32).wrapping_mul(73_856_093)
        ^ (k[1] as u32).wrapping_mul(19_349_663)
        ^ (k[2] as u32).wrapping_mul(83_492_791);
    (h as usize) & mask
}

impl SpatialHash {
    /// An empty hash.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sorts `pos` into cells of size `cell` (m).
    pub fn build(&mut self, pos: &[[f64; 3]], cell: f64) {
        let n = pos.len();
        self.inv_cell = 1.0 / cell;
        let size = (2 * n).next_power_of_two().max(16);
        self.mask = size - 1;
        self.start.clear();
        self.start.resize(size + 1, 0);
        self.keys.clear();
        self.buckets.clear();
        for p in pos {
            let k = [
                (p[0] * self.inv_cell).floor() as i32,
                (p[1] * self.inv_cell).floor() as i32,
                (p[2] * self.inv_cell).floor() as i32,
            ];
            let b = bucket_of(k, self.mask);
            self.keys.push(k);
            self.buckets.push(b as u32);
            self.start[b + 1] += 1;
        }
        for b in 0..size {
            self.start[b + 1] += self.start[b];
        }
        self.entries.clear();
        self.entries.resize(n, 0);
        // Fill from a copy of the starts, in index order: each bucket ends up ascending.
        let mut fill: Vec<u32> = self.start[..size].to_vec();
        for (i, &b) in self.buckets.iter().enumerate() {
            let slot = &mut fill[b as usize];
            self.entries[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    /// Every unordered pair (i, j) of the built positions closer than `range` (at most
    /// the cell size), appended to `out`, grouped by the first index in ascending order.
    pub fn pairs(&self, pos: &[[f64; 3]], range: f64, out: &mut Vec<(u32, u32)>) {
        let r2 = range * range;
        for (i, (&k, p)) in self.keys.iter().zip(pos).enumerate() {
            let visit = |key: Key, own: bool, out: &mut Vec<(u32, u32)>| {
                let b = bucket_of(key, self.mask);
                let (s, e) = (self.start[b] as usize, self.start[b + 1] as usize);
                for &j in &self.entries[s..e] {
                    let ju = j as usize;
                    if (own && ju <= i) || self.keys[ju] != key {
                        continue;
                    }
                    let q = &pos[ju];
                    let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                    if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r2 {
                        out.push((i as u32, j));
                    }
                }
            };
            visit(k, true, out);
            for o in HALF_SHELL {
                visit([k[0] + o[0], k[1] + o[1], k[2] + o[2]], false, out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn finds_exactly_the_brute_force_pairs_once() {
        let mut rng = Rng::new(1);
        let pos: Vec<[f64; 3]> = (0..600)
            .map(|_| [rng.uniform(-1.0, 1.0), rng.uniform(-0.5, 0.5), rng.uniform(0.0, 0.4)])
            .collect();
        let mut h = SpatialHash::new();
        let range = 0.09;
        h.build(&pos, 0.1);
        let mut got = Vec::new();
        h.pairs(&pos, range, &mut got);
        let mut sorted: Vec<(u32, u32)> = got.iter().map(|&(a, b)| (a.min(b), a.max(b))).collect();
        sorted.sort_unstable();
        let before = sorted.len();
        sorted.dedup();
        assert_eq!(before, sorted.len(), "a pair was found twice");
        let mut brute = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                let d: f64 = (0..3).map(|c| (pos[i][c] - pos[j][c]).powi(2)).sum();
                if d < range * range {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        assert!(!brute.is_empty());
        assert_eq!(sorted, brute);
    }
}
