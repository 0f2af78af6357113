//! Procedural terrain: surface heights from a declarative [`TerrainSpec`] and a seed.
//!
//! The surface is a sum of features, each optional: a plane (`base_height_m`, `slope_x`,
//! `slope_y`), fractal value noise, cosine mounds (or pits), cosine-section ruts along x,
//! and linear ramps. Positions are world coordinates (x forward, y left, z up): the plane
//! passes through `base_height_m` at world (0, 0), ramps and `x_range_m` are world x.
//!
//! Determinism (docs/design.md): everything comes from the one `seed`. Each random feature draws
//! from its own [`Rng::fork`] stream, so adding ruts to a spec does not move its mounds, and
//! the features are summed in a fixed order, so [`heights`] and [`Terrain::height_at`] agree
//! bit for bit.

pub use crate::config::terrain::{
    MoundSpec, NoiseSpec, RampSpec, RutSpec, TerrainSpec, MAX_FEATURE_COUNT, MAX_OCTAVES,
};
use crate::rng::{mix64, Rng};

// Fork streams of the terrain seed, one per random feature. Fixed forever: changing one
// changes every seeded terrain.
const NOISE_STREAM: u64 = 1;
const MOUND_STREAM: u64 = 2;
const RUT_STREAM: u64 = 3;

/// One placed mound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mound {
    /// World (x, y) of the peak, m.
    pub center_m: [f64; 2],
    /// Radius of the support, m.
    pub radius_m: f64,
    /// Peak height above the rest of the surface, m (negative for a pit).
    pub height_m: f64,
}

impl Mound {
    /// The mound's height at (x, y), or `None` outside its support (so callers skip the
    /// add and the bounding-box fill in [`heights`] matches [`Terrain::height_at`] exactly).
    #[inline]
    fn contribution(&self, x: f64, y: f64) -> Option<f64> {
        let dx = x - self.center_m[0];
        let dy = y - self.center_m[1];
        let r2 = dx * dx + dy * dy;
        if r2 >= self.radius_m * self.radius_m {
            return None;
        }
        let r = r2.sqrt();
        Some(self.height_m * 0.5 * (1.0 + (std::f64::consts::PI * r / self.radius_m).cos()))
    }
}

/// One placed rut.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rut {
    /// World y of the centreline, m.
    pub y_m: f64,
    /// Full width, m.
    pub width_m: f64,
    /// Depth at the centreline, m.
    pub depth_m: f64,
}

impl Rut {
    /// The rut's (non-positive) height change at y, or `None` outside it.
    #[inline]
    fn contribution(&self, y: f64) -> Option<f64> {
        let half = 0.5 * self.width_m;
        let dy = y - self.y_m;
        if dy.abs() >= half {
            return None;
        }
        Some(-self.depth_m * 0.5 * (1.0 + (std::f64::consts::PI * dy / half).cos()))
    }
}

/// A realised terrain: a spec with its random features drawn for one seed and one grid
/// extent, evaluable anywhere.
#[derive(Clone, Debug, PartialEq)]
pub struct Terrain {
    spec: TerrainSpec,
    octave_keys: Vec<u64>,
    mounds: Vec<Mound>,
    ruts: Vec<Rut>,
}

impl Terrain {
    /// Draws the random features of `spec` for `seed`, placing them over the rectangle
    /// from `origin` (world x, y of the grid's corner, m) of size `size_m` (x, y extent, m).
    /// `spec` should have passed [`TerrainSpec::validate`].
    pub fn generate(spec: &TerrainSpec, origin: [f64; 2], size_m: [f64; 2], seed: u64) -> Self {
        debug_assert!(spec.validate().is_ok(), "invalid terrain spec: {:?}", spec.validate());
        let root = Rng::new(seed);
        let octave_keys = match &spec.noise {
            Some(n) => {
                let mut rng = root.fork(NOISE_STREAM);
                (0..n.octaves).map(|_| rng.next_u64()).collect()
            }
            None => Vec::new(),
        };
        let (x0, x1) = (origin[0], origin[0] + size_m[0]);
        let (y0, y1) = (origin[1], origin[1] + size_m[1]);
        let mounds = match &spec.mounds {
            Some(m) => {
                let mut rng = root.fork(MOUND_STREAM);
                let [xlo, xhi] = m.x_range_m.unwrap_or([x0, x1]);
                // Fixed draw order per mound: x, y, radius, height.
                (0..m.count)
                    .map(|_| {
                        let x = rng.uniform(xlo, xhi);
                        let y = rng.uniform(y0, y1);
                        let radius_m = rng.uniform(m.radius_m[0], m.radius_m[1]);
                        let height_m = rng.uniform(m.height_m[0], m.height_m[1]);
                        Mound { center_m: [x, y], radius_m, height_m }
                    })
                    .collect()
            }
            None => Vec::new(),
        };
        let ruts = match &spec.ruts {
            Some(r) => {
                let mut rng = root.fork(RUT_STREAM);
                (0..r.count)
                    .map(|_| {
                        let y_m = rng.uniform(y0, y1);
                        let depth_m = rng.uniform(r.depth_m[0], r.depth_m[1]);
                        Rut { y_m, width_m: r.width_m, depth_m }
                    })
                    .collect()
            }
            None => Vec::new(),
        };
        Self { spec: spec.clone(), octave_keys, mounds, ruts }
    }

    /// The spec this terrain realises.
    pub fn spec(&self) -> &TerrainSpec {
        &self.spec
    }

    /// The placed mounds, in draw order.
    pub fn mounds(&self) -> &[Mound] {
        &self.mounds
    }

    /// The placed ruts, in draw order.
    pub fn ruts(&self) -> &[Rut] {
        &self.ruts
    }

    /// Plane plus noise at (x, y): the part of the surface every point has.
    #[inline]
    fn plane_and_noise(&self, x: f64, y: f64) -> f64 {
        let mut z = self.spec.base_height_m + self.spec.slope_x * x + self.spec.slope_y * y;
        if let Some(n) = &self.spec.noise {
            z += n.amplitude_m * fractal_noise(&self.octave_keys, n, x, y);
        }
        z
    }

    /// [`fractal_noise`] at every cell centre, row-major: the same operations in the same
    /// order, so the same bits, but each octave's lattice values are hashed once per
    /// lattice cell a row crosses and its fade once per column and row, not per point (the
    /// noise was most of a reset: a lattice cell spans 20 grid cells at SoilDoze-v0's 2 m
    /// wavelength and 0.1 m cells).
    fn noise_sums(
        &self,
        n: &NoiseSpec,
        nx: usize,
        ny: usize,
        cx: &dyn Fn(usize) -> f64,
        cy: &dyn Fn(usize) -> f64,
    ) -> Vec<f64> {
        let mut sums = vec![0.0; nx * ny];
        let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
        // Lattice index and faded fraction of a coordinate, as `value_noise` takes them.
        let split = |x: f64| {
            let f = x.floor();
            (f as i64, fade(x - f))
        };
        let mut weight = 1.0;
        let mut inv_wavelength = 1.0 / n.wavelength_m;
        for &key in &self.octave_keys {
            let columns: Vec<(i64, f64)> = (0..nx).map(|ix| split(cx(ix) * inv_wavelength)).collect();
            for (iy, row) in sums.chunks_exact_mut(nx.max(1)).enumerate().take(ny) {
                let (j, v) = split(cy(iy) * inv_wavelength);
                let mut corners: Option<(i64, [f64; 4])> = None;
                for (sum, &(i, u)) in row.iter_mut().zip(&columns) {
                    let l = match corners {
                        Some((at, l)) if at == i => l,
                        _ => {
                            let l = [
                                lattice(key, i, j),
                                lattice(key, i + 1, j),
                                lattice(key, i, j + 1),
                                lattice(key, i + 1, j + 1),
                            ];
                            corners = Some((i, l));
                            l
                        }
                    };
                    *sum += weight * lerp(lerp(l[0], l[1], u), lerp(l[2], l[3], u), v);
                }
            }
            weight *= n.persistence;
            inv_wavelength *= 2.0;
        }
        sums
    }

    /// Surface height at world (x, y), m. Summation order (plane, noise, mounds, ruts,
    /// ramps) is the one [`heights`] uses, so the two agree bit for bit.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let mut z = self.plane_and_noise(x, y);
        for m in &self.mounds {
            if let Some(dz) = m.contribution(x, y) {
                z += dz;
            }
        }
        for r in &self.ruts {
            if let Some(dz) = r.contribution(y) {
                z += dz;
            }
        }
        for r in &self.spec.ramps {
            z += r.rise(x);
        }
        z
    }

    /// Surface heights at the centres of an `nx` by `ny` grid of `cell_size` m cells with
    /// its corner at `origin`, row-major `(ny, nx)`.
    pub fn sample(&self, nx: usize, ny: usize, cell_size: f64, origin: [f64; 2]) -> Vec<f64> {
        // Same expression as Grid::cell_center, so centres match the grid's bit for bit.
        let cx = |ix: usize| origin[0] + (ix as f64 + 0.5) * cell_size;
        let cy = |iy: usize| origin[1] + (iy as f64 + 0.5) * cell_size;
        let s = &self.spec;
        let mut z = Vec::with_capacity(nx * ny);
        for iy in 0..ny {
            for ix in 0..nx {
                z.push(s.base_height_m + s.slope_x * cx(ix) + s.slope_y * cy(iy));
            }
        }
        if let Some(n) = &s.noise {
            let sums = self.noise_sums(n, nx, ny, &cx, &cy);
            for (v, sum) in z.iter_mut().zip(sums) {
                *v += n.amplitude_m * sum;
            }
        }
        // Mounds touch only the cells in their bounding box: 10,000 mounds on a large grid
        // stay cheap. The range is a superset of the support; `contribution` decides.
        let cell_range = |lo: f64, hi: f64, o: f64, n: usize| {
            let a = ((lo - o) / cell_size - 0.5).floor().clamp(0.0, n as f64) as usize;
            let b = ((hi - o) / cell_size - 0.5).ceil().clamp(-1.0, n as f64 - 1.0) as isize + 1;
            a..(b.max(0) as usize).max(a)
        };
        for m in &self.mounds {
            let [mx, my] = m.center_m;
            let xs = cell_range(mx - m.radius_m, mx + m.radius_m, origin[0], nx);
            let ys = cell_range(my - m.radius_m, my + m.radius_m, origin[1], ny);
            for iy in ys {
                let y = cy(iy);
                for ix in xs.clone() {
                    if let Some(dz) = m.contribution(cx(ix), y) {
                        z[iy * nx + ix] += dz;
                    }
                }
            }
        }
        for r in &self.ruts {
            for iy in 0..ny {
                if let Some(dz) = r.contribution(cy(iy)) {
                    for v in &mut z[iy * nx..(iy + 1) * nx] {
                        *v += dz;
                    }
                }
            }
        }
        for r in &self.spec.ramps {
            for ix in 0..nx {
                let dz = r.rise(cx(ix));
                for iy in 0..ny {
                    z[iy * nx + ix] += dz;
                }
            }
        }
        z
    }
}

/// Surface heights of `spec` for `seed` at the centres of an `nx` by `ny` grid of
/// `cell_size` m cells with its corner at `origin` (world x, y, m), row-major `(ny, nx)`
/// as [`Grid::new`](super::Grid::new) takes them. Random features are placed over the
/// grid. Same arguments give bit-identical heights.
pub fn heights(
    spec: &TerrainSpec,
    nx: usize,
    ny: usize,
    cell_size: f64,
    origin: [f64; 2],
    seed: u64,
) -> Vec<f64> {
    let size = [nx as f64 * cell_size, ny as f64 * cell_size];
    Terrain::generate(spec, origin, size, seed).sample(nx, ny, cell_size, origin)
}

/// Quintic fade `6t^5 - 15t^4 + 10t^3`: zero slope and curvature at the lattice points, so
/// the noise has no visible grid creases.
#[inline]
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// The lattice value of point (i, j) for an octave key, uniform in [-1, 1).
#[inline]
fn lattice(key: u64, i: i64, j: i64) -> f64 {
    let h = mix64(mix64(key ^ i as u64) ^ j as u64);
    (h >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

/// Value noise of one octave at (x, y) in lattice units: a faded bilinear blend of the four
/// surrounding lattice values, hence within their range [-1, 1).
#[inline]
fn value_noise(key: u64, x: f64, y: f64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (i, j) = (fx as i64, fy as i64);
    let (u, v) = (fade(x - fx), fade(y - fy));
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let bottom = lerp(lattice(key, i, j), lattice(key, i + 1, j), u);
    let top = lerp(lattice(key, i, j + 1), lattice(key, i + 1, j + 1), u);
    lerp(bottom, top, v)
}

/// Fractal sum of the octaves at world (x, y), before scaling by `amplitude_m`.
fn fractal_noise(keys: &[u64], n: &NoiseSpec, x: f64, y: f64) -> f64 {
    let mut sum = 0.0;
    let mut weight = 1.0;
    let mut inv_wavelength = 1.0 / n.wavelength_m;
    for &key in keys {
        sum += weight * value_noise(key, x * inv_wavelength, y * inv_wavelength);
        weight *= n.persistence;
        inv_wavelength *= 2.0;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(base: f64) -> TerrainSpec {
        TerrainSpec {
            base_height_m: base,
            slope_x: 0.0,
            slope_y: 0.0,
            noise: None,
            mounds: None,
            ruts: None,
            ramps: Vec::new(),
        }
    }

    fn rich() -> TerrainSpec {
        TerrainSpec {
            base_height_m: 1.0,
            slope_x: 0.01,
            slope_y: -0.02,
            noise: Some(NoiseSpec { amplitude_m: 0.05, wavelength_m: 3.0, octaves: 3, persistence: 0.5 }),
            mounds: Some(MoundSpec {
                count: 5,
                radius_m: [0.5, 1.5],
                height_m: [-0.2, 0.4],
                x_range_m: None,
            }),
            ruts: Some(RutSpec { count: 2, width_m: 0.4, depth_m: [0.05, 0.1] }),
            ramps: vec![RampSpec { from_x_m: 6.0, to_x_m: 8.0, height_m: 0.3 }],
        }
    }

    fn center(origin: [f64; 2], cell: f64, ix: usize, iy: usize) -> [f64; 2] {
        [origin[0] + (ix as f64 + 0.5) * cell, origin[1] + (iy as f64 + 0.5) * cell]
    }

    #[test]
    fn flat_spec_is_base_height_everywhere() {
        let z = heights(&flat(0.75), 17, 9, 0.1, [-1.0, 2.0], 123);
        assert_eq!(z.len(), 17 * 9);
        assert!(z.iter().all(|&v| v == 0.75));
        assert!(heights(&flat(0.0), 0, 5, 0.1, [0.0, 0.0], 1).is_empty());
    }

    #[test]
    fn slope_is_exact() {
        let spec = TerrainSpec { slope_x: 0.1, slope_y: -0.05, ..flat(2.0) };
        let (nx, ny, cell, origin) = (12, 7, 0.25, [-1.5, 0.5]);
        let z = heights(&spec, nx, ny, cell, origin, 0);
        for iy in 0..ny {
            for ix in 0..nx {
                let [x, y] = center(origin, cell, ix, iy);
                let want = 2.0 + 0.1 * x - 0.05 * y;
                assert!((z[iy * nx + ix] - want).abs() < 1e-12, "cell ({ix}, {iy})");
            }
        }
        // Row-major: x varies fastest.
        assert!(z[1] > z[0] && z[nx] < z[0]);
    }

    #[test]
    fn mound_peak_and_support() {
        let spec = TerrainSpec {
            mounds: Some(MoundSpec { count: 1, radius_m: [1.0, 2.0], height_m: [0.3, 0.6], x_range_m: None }),
            ..flat(0.5)
        };
        let (nx, ny, cell, origin) = (80, 60, 0.1, [0.0, -3.0]);
        let t = Terrain::generate(&spec, origin, [nx as f64 * cell, ny as f64 * cell], 42);
        let m = t.mounds()[0];
        assert!((1.0..2.0).contains(&m.radius_m) && (0.3..0.6).contains(&m.height_m));
        assert!((0.0..8.0).contains(&m.center_m[0]) && (-3.0..3.0).contains(&m.center_m[1]));
        let [mx, my] = m.center_m;
        assert!((t.height_at(mx, my) - (0.5 + m.height_m)).abs() < 1e-12);
        // Half height at half radius (raised cosine).
        assert!((t.height_at(mx + 0.5 * m.radius_m, my) - (0.5 + 0.5 * m.height_m)).abs() < 1e-12);
        let z = t.sample(nx, ny, cell, origin);
        assert_eq!(z, heights(&spec, nx, ny, cell, origin, 42));
        let mut raised = 0;
        for iy in 0..ny {
            for ix in 0..nx {
                let [x, y] = center(origin, cell, ix, iy);
                let r = ((x - mx).powi(2) + (y - my).powi(2)).sqrt();
                let v = z[iy * nx + ix];
                if r >= m.radius_m {
                    assert_eq!(v, 0.5, "cell ({ix}, {iy}) at r = {r} is outside the mound");
                } else {
                    assert!(v >= 0.5 && v <= 0.5 + m.height_m + 1e-12);
                    raised += 1;
                }
            }
        }
        // The support covers about pi R^2 / cell^2 cells (when the mound lies inside).
        assert!(raised > 0);
    }

    #[test]
    fn pits_go_down() {
        let spec = TerrainSpec {
            mounds: Some(MoundSpec {
                count: 3,
                radius_m: [1.0, 1.0],
                height_m: [-0.4, -0.4],
                x_range_m: Some([4.0, 5.0]),
            }),
            ..flat(0.0)
        };
        let t = Terrain::generate(&spec, [0.0, 0.0], [10.0, 10.0], 7);
        for m in t.mounds() {
            assert!((4.0..5.0).contains(&m.center_m[0]), "x_range_m restricts placement");
            assert_eq!((m.radius_m, m.height_m), (1.0, -0.4));
        }
        let z = heights(&spec, 100, 100, 0.1, [0.0, 0.0], 7);
        assert!(z.iter().all(|&v| v <= 0.0));
        assert!(z.iter().any(|&v| v < -0.3));
        // Nothing outside x in [3, 6] (centres in [4, 5], radius 1).
        for iy in 0..100 {
            for ix in (0..30).chain(60..100) {
                assert_eq!(z[iy * 100 + ix], 0.0);
            }
        }
    }

    #[test]
    fn ruts_lower_the_centreline_by_their_depth() {
        let spec =
            TerrainSpec { ruts: Some(RutSpec { count: 3, width_m: 0.5, depth_m: [0.1, 0.2] }), ..flat(1.0) };
        let t = Terrain::generate(&spec, [0.0, 0.0], [10.0, 6.0], 5);
        assert_eq!(t.ruts().len(), 3);
        for (k, r) in t.ruts().iter().enumerate() {
            assert!((0.0..6.0).contains(&r.y_m) && (0.1..0.2).contains(&r.depth_m));
            let overlaps = t.ruts().iter().enumerate().any(|(j, o)| j != k && (o.y_m - r.y_m).abs() < 0.5);
            if !overlaps {
                for x in [0.3, 4.7, 9.9] {
                    assert!((t.height_at(x, r.y_m) - (1.0 - r.depth_m)).abs() < 1e-12);
                }
            }
            assert!(t.height_at(5.0, r.y_m) <= 1.0 - r.depth_m + 1e-12);
        }
        // Away from every rut, the surface is untouched.
        let z = t.sample(100, 60, 0.1, [0.0, 0.0]);
        for iy in 0..60 {
            let y = (iy as f64 + 0.5) * 0.1;
            let far = t.ruts().iter().all(|r| (y - r.y_m).abs() >= 0.25);
            let row = &z[iy * 100..(iy + 1) * 100];
            if far {
                assert!(row.iter().all(|&v| v == 1.0));
            } else {
                assert!(row.iter().all(|&v| v == row[0] && v < 1.0), "ruts are uniform along x");
            }
        }
    }

    #[test]
    fn ramp_rises_linearly_onto_a_plateau() {
        let spec =
            TerrainSpec { ramps: vec![RampSpec { from_x_m: 2.0, to_x_m: 4.0, height_m: 0.5 }], ..flat(0.0) };
        let t = Terrain::generate(&spec, [0.0, 0.0], [6.0, 1.0], 0);
        assert_eq!(t.height_at(1.0, 0.3), 0.0);
        assert_eq!(t.height_at(2.0, 0.3), 0.0);
        assert!((t.height_at(3.0, 0.3) - 0.25).abs() < 1e-15);
        assert!((t.height_at(3.5, 0.7) - 0.375).abs() < 1e-15);
        assert_eq!(t.height_at(4.0, 0.3), 0.5);
        assert_eq!(t.height_at(5.5, 0.3), 0.5);
    }

    #[test]
    fn noise_is_bounded_and_has_zero_mean() {
        for (octaves, persistence) in [(1, 0.5), (3, 0.5), (5, 0.8), (2, 0.0)] {
            let amp = 0.2;
            let spec = TerrainSpec {
                noise: Some(NoiseSpec { amplitude_m: amp, wavelength_m: 2.0, octaves, persistence }),
                ..flat(1.0)
            };
            let bound = amp * (0..octaves).map(|k| persistence.powi(k as i32)).sum::<f64>();
            let (nx, ny) = (256, 256);
            let z = heights(&spec, nx, ny, 0.25, [-32.0, -32.0], 2024);
            let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
            for &v in &z {
                let n = v - 1.0;
                assert!(n.abs() <= bound + 1e-12, "noise {n} beyond bound {bound}");
                lo = lo.min(n);
                hi = hi.max(n);
                sum += n;
            }
            let mean = sum / z.len() as f64;
            // 32 x 32 lattice points in the first octave: the mean's spread is ~0.02 * amp.
            assert!(mean.abs() < 0.1 * amp, "mean {mean} (octaves {octaves}, persistence {persistence})");
            // And it does vary: a good part of the bound is used.
            assert!(hi - lo > 0.8 * amp, "range [{lo}, {hi}]");
        }
    }

    #[test]
    fn noise_is_smooth_between_cells() {
        let spec = TerrainSpec {
            noise: Some(NoiseSpec { amplitude_m: 0.1, wavelength_m: 4.0, octaves: 1, persistence: 0.5 }),
            ..flat(0.0)
        };
        let t = Terrain::generate(&spec, [0.0, 0.0], [10.0, 10.0], 1);
        // Slope of a faded blend is at most 1.875 * 2 / wavelength per unit amplitude.
        let max_slope = 0.1 * 1.875 * 2.0 * 2.0 / 4.0;
        let h = 1e-3;
        for k in 0..1000 {
            let x = k as f64 * 0.0097;
            let d = (t.height_at(x + h, 3.3) - t.height_at(x, 3.3)).abs() / h;
            assert!(d <= max_slope * 1.01, "slope {d} at x = {x}");
        }
    }

    #[test]
    fn same_seed_same_bits_other_seed_other_terrain() {
        let spec = rich();
        let a = heights(&spec, 64, 48, 0.125, [0.0, -3.0], 9);
        let b = heights(&spec, 64, 48, 0.125, [0.0, -3.0], 9);
        let c = heights(&spec, 64, 48, 0.125, [0.0, -3.0], 10);
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert!(a.iter().zip(&c).filter(|(x, y)| x != y).count() > a.len() / 2);
        assert!(a.iter().all(|v| v.is_finite()));
        // The grid samples agree bit for bit with point evaluation.
        let t = Terrain::generate(&spec, [0.0, -3.0], [8.0, 6.0], 9);
        for iy in 0..48 {
            for ix in 0..64 {
                let [x, y] = center([0.0, -3.0], 0.125, ix, iy);
                assert_eq!(a[iy * 64 + ix].to_bits(), t.height_at(x, y).to_bits());
            }
        }
    }

    #[test]
    fn mound_bounding_boxes_cover_their_support() {
        // Many mounds, some hanging off the grid's edges, on an off-centre grid: the
        // bounding-box fill must equal brute-force point evaluation everywhere.
        let spec = TerrainSpec {
            mounds: Some(MoundSpec {
                count: 200,
                radius_m: [0.05, 2.0],
                height_m: [-0.5, 0.5],
                x_range_m: Some([-9.0, 3.0]),
            }),
            ..flat(0.1)
        };
        let (nx, ny, cell, origin) = (53, 41, 0.17, [-7.3, 1.9]);
        let t = Terrain::generate(&spec, origin, [nx as f64 * cell, ny as f64 * cell], 31);
        let z = t.sample(nx, ny, cell, origin);
        for iy in 0..ny {
            for ix in 0..nx {
                let [x, y] = center(origin, cell, ix, iy);
                assert_eq!(z[iy * nx + ix].to_bits(), t.height_at(x, y).to_bits(), "cell ({ix}, {iy})");
            }
        }
    }

    #[test]
    fn sampled_noise_equals_point_evaluation_bit_for_bit() {
        // The grid sampler hashes each lattice cell once per row; it must give the bits
        // `height_at` gives, with lattice cells wider than a grid cell and narrower, on a
        // grid straddling the origin (negative lattice indices).
        for wavelength_m in [3.0, 0.4, 0.05] {
            let noise = NoiseSpec { amplitude_m: 0.05, wavelength_m, octaves: 3, persistence: 0.5 };
            let spec = TerrainSpec { noise: Some(noise), ..rich() };
            let (nx, ny, cell, origin) = (61, 37, 0.13, [-4.1, -2.3]);
            let t = Terrain::generate(&spec, origin, [nx as f64 * cell, ny as f64 * cell], 11);
            let z = t.sample(nx, ny, cell, origin);
            for iy in 0..ny {
                for ix in 0..nx {
                    let [x, y] = center(origin, cell, ix, iy);
                    let (got, want) = (z[iy * nx + ix], t.height_at(x, y));
                    assert_eq!(got.to_bits(), want.to_bits(), "wavelength {wavelength_m}, cell ({ix}, {iy})");
                }
            }
        }
    }

    #[test]
    fn each_feature_has_its_own_stream() {
        let base = TerrainSpec { ruts: None, noise: None, ..rich() };
        let with_more = rich();
        let a = Terrain::generate(&base, [0.0, 0.0], [8.0, 6.0], 77);
        let b = Terrain::generate(&with_more, [0.0, 0.0], [8.0, 6.0], 77);
        assert_eq!(a.mounds(), b.mounds(), "adding noise and ruts must not move the mounds");
        let more_ruts =
            TerrainSpec { ruts: Some(RutSpec { count: 4, width_m: 0.4, depth_m: [0.05, 0.1] }), ..rich() };
        let c = Terrain::generate(&more_ruts, [0.0, 0.0], [8.0, 6.0], 77);
        assert_eq!(b.mounds(), c.mounds());
        assert_eq!(&c.ruts()[..2], b.ruts(), "more ruts extend the sequence, the first stay");
    }

    #[test]
    fn validation_names_the_field() {
        assert_eq!(rich().validate(), Ok(()));
        assert_eq!(flat(0.0).validate(), Ok(()));
        let cases: Vec<(TerrainSpec, &str)> = vec![
            (flat(f64::NAN), "terrain.base_height_m"),
            (TerrainSpec { slope_x: f64::INFINITY, ..flat(0.0) }, "terrain.slope_x"),
            (TerrainSpec { slope_y: f64::NAN, ..flat(0.0) }, "terrain.slope_y"),
            (
                TerrainSpec {
                    noise: Some(NoiseSpec {
                        amplitude_m: -0.1,
                        wavelength_m: 1.0,
                        octaves: 3,
                        persistence: 0.5,
                    }),
                    ..flat(0.0)
                },
                "terrain.noise.amplitude_m",
            ),
            (
                TerrainSpec {
                    noise: Some(NoiseSpec {
                        amplitude_m: 0.1,
                        wavelength_m: 0.0,
                        octaves: 3,
                        persistence: 0.5,
                    }),
                    ..flat(0.0)
                },
                "terrain.noise.wavelength_m",
            ),
            (
                TerrainSpec {
                    noise: Some(NoiseSpec {
                        amplitude_m: 0.1,
                        wavelength_m: 1.0,
                        octaves: 0,
                        persistence: 0.5,
                    }),
                    ..flat(0.0)
                },
                "terrain.noise.octaves",
            ),
            (
                TerrainSpec {
                    noise: Some(NoiseSpec {
                        amplitude_m: 0.1,
                        wavelength_m: 1.0,
                        octaves: 3,
                        persistence: 1.5,
                    }),
                    ..flat(0.0)
                },
                "terrain.noise.persistence",
            ),
            (
                TerrainSpec {
                    mounds: Some(MoundSpec {
                        count: 10_001,
                        radius_m: [1.0, 2.0],
                        height_m: [0.0, 1.0],
                        x_range_m: None,
                    }),
                    ..flat(0.0)
                },
                "terrain.mounds.count",
            ),
            (
                TerrainSpec {
                    mounds: Some(MoundSpec {
                        count: 1,
                        radius_m: [2.0, 1.0],
                        height_m: [0.0, 1.0],
                        x_range_m: None,
                    }),
                    ..flat(0.0)
                },
                "terrain.mounds.radius_m",
            ),
            (
                TerrainSpec {
                    mounds: Some(MoundSpec {
                        count: 1,
                        radius_m: [0.0, 1.0],
                        height_m: [0.0, 1.0],
                        x_range_m: None,
                    }),
                    ..flat(0.0)
                },
                "terrain.mounds.radius_m",
            ),
            (
                TerrainSpec {
                    mounds: Some(MoundSpec {
                        count: 1,
                        radius_m: [1.0, 1.0],
                        height_m: [0.5, f64::NAN],
                        x_range_m: None,
                    }),
                    ..flat(0.0)
                },
                "terrain.mounds.height_m",
            ),
            (
                TerrainSpec {
                    mounds: Some(MoundSpec {
                        count: 1,
                        radius_m: [1.0, 1.0],
                        height_m: [0.5, 0.5],
                        x_range_m: Some([3.0, 2.0]),
                    }),
                    ..flat(0.0)
                },
                "terrain.mounds.x_range_m",
            ),
            (
                TerrainSpec {
                    ruts: Some(RutSpec { count: 1, width_m: 0.0, depth_m: [0.1, 0.1] }),
                    ..flat(0.0)
                },
                "terrain.ruts.width_m",
            ),
            (
                TerrainSpec {
                    ruts: Some(RutSpec { count: 1, width_m: 0.3, depth_m: [-0.1, 0.1] }),
                    ..flat(0.0)
                },
                "terrain.ruts.depth_m",
            ),
            (
                TerrainSpec {
                    ruts: Some(RutSpec { count: 20_000, width_m: 0.3, depth_m: [0.1, 0.1] }),
                    ..flat(0.0)
                },
                "terrain.ruts.count",
            ),
            (
                TerrainSpec {
                    ramps: vec![
                        RampSpec { from_x_m: 0.0, to_x_m: 1.0, height_m: 0.1 },
                        RampSpec { from_x_m: 3.0, to_x_m: 3.0, height_m: 0.1 },
                    ],
                    ..flat(0.0)
                },
                "terrain.ramps[1].to_x_m",
            ),
            (
                TerrainSpec {
                    ramps: vec![RampSpec { from_x_m: f64::NEG_INFINITY, to_x_m: 1.0, height_m: 0.1 }],
                    ..flat(0.0)
                },
                "terrain.ramps[0].from_x_m",
            ),
            (
                TerrainSpec {
                    ramps: vec![RampSpec { from_x_m: 0.0, to_x_m: 1.0, height_m: f64::NAN }],
                    ..flat(0.0)
                },
                "terrain.ramps[0].height_m",
            ),
        ];
        for (spec, field) in cases {
            let msg = spec.validate().expect_err(field);
            assert!(msg.starts_with(&format!("{field}: expected ")), "{field}: {msg}");
            assert!(msg.contains("got "), "{msg}");
        }
        let msg = TerrainSpec {
            mounds: Some(MoundSpec { count: 1, radius_m: [2.0, 1.0], height_m: [0.0, 1.0], x_range_m: None }),
            ..flat(0.0)
        }
        .validate()
        .unwrap_err();
        assert_eq!(
            msg,
            "terrain.mounds.radius_m: expected a range [lo, hi] with 0 < lo <= hi <= 1e6 (m), got [2, 1]"
        );
    }

    const EXAMPLE: &str = r#"
[terrain]
base_height_m = 0.0
slope_x = 0.02

[terrain.noise]
amplitude_m = 0.05
wavelength_m = 4.0

[terrain.mounds]
count = 3
radius_m = [0.5, 1.5]
height_m = [-0.2, 0.4]
x_range_m = [2.0, 10.0]

[terrain.ruts]
count = 2
width_m = 0.4
depth_m = [0.05, 0.1]

[[terrain.ramps]]
from_x_m = 12.0
to_x_m = 15.0
height_m = 0.5
"#;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Scene {
        terrain: TerrainSpec,
    }

    #[test]
    fn toml_table_parses_with_defaults() {
        let scene: Scene = toml::from_str(EXAMPLE).unwrap();
        let t = &scene.terrain;
        assert_eq!(t.validate(), Ok(()));
        assert_eq!((t.base_height_m, t.slope_x, t.slope_y), (0.0, 0.02, 0.0));
        assert_eq!(
            t.noise,
            Some(NoiseSpec { amplitude_m: 0.05, wavelength_m: 4.0, octaves: 3, persistence: 0.5 })
        );
        assert_eq!(
            t.mounds,
            Some(MoundSpec {
                count: 3,
                radius_m: [0.5, 1.5],
                height_m: [-0.2, 0.4],
                x_range_m: Some([2.0, 10.0])
            })
        );
        assert_eq!(t.ruts, Some(RutSpec { count: 2, width_m: 0.4, depth_m: [0.05, 0.1] }));
        assert_eq!(t.ramps, vec![RampSpec { from_x_m: 12.0, to_x_m: 15.0, height_m: 0.5 }]);

        let minimal: TerrainSpec = toml::from_str("base_height_m = 1.5").unwrap();
        assert_eq!(minimal, flat(1.5));
    }

    #[test]
    fn toml_round_trip() {
        for spec in [rich(), flat(0.25), toml::from_str::<Scene>(EXAMPLE).unwrap().terrain] {
            let text = toml::to_string(&Scene { terrain: spec.clone() }).unwrap();
            let back: Scene = toml::from_str(&text).unwrap();
            assert_eq!(back.terrain, spec, "{text}");
        }
    }

    #[test]
    fn toml_rejects_unknown_and_missing_keys() {
        for (text, word) in [
            ("base_height_m = 0.0\nslope = 0.1", "slope"),
            ("base_height_m = 0.0\n[noise]\namplitude_m = 0.1\nwavelength_m = 1.0\nwavelength = 2.0", "wavelength"),
            ("base_height_m = 0.0\n[mounds]\ncount = 1\nradius_m = [1.0, 2.0]\nheight_m = [0.0, 1.0]\nradius = 1", "radius"),
            ("base_height_m = 0.0\n[ruts]\ncount = 1\nwidth_m = 0.3\ndepth_m = [0.1, 0.2]\nlength_m = 3", "length_m"),
            ("base_height_m = 0.0\n[[ramps]]\nfrom_x_m = 0.0\nto_x_m = 1.0\nheight_m = 0.1\nslope = 1", "slope"),
        ] {
            let err = toml::from_str::<TerrainSpec>(text).unwrap_err().to_string();
            assert!(err.contains(&format!("unknown field `{word}`")), "{err}");
        }
        let err = toml::from_str::<TerrainSpec>("slope_x = 0.1").unwrap_err().to_string();
        assert!(err.contains("base_height_m"), "{err}");
        let err = toml::from_str::<TerrainSpec>(
            "base_height_m = 0.0\n[mounds]\ncount = 1\nradius_m = [1.0]\nheight_m = [0.0, 1.0]",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("radius_m") || err.contains("length 2"), "{err}");
    }
}
