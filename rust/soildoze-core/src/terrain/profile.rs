//! The 1.5D surface profile ahead of a blade slice and its weighted least-squares line
//! (seed, "FEE Geometric Parameters"): points at distance `s` ahead of the edge weigh
//! `exp(-lambda s)`, and only points within `d_cutoff` count.

use super::grid::Grid;

/// The fitted surface line `z(s) = z0 + slope * s` along a slice's travel direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceLine {
    /// Height of the line above the cutting edge's (x, y), m.
    pub z0: f64,
    /// Rise per metre ahead, `tan(alpha)`.
    pub slope: f64,
}

/// How a profile is sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileSampling {
    /// Distance of the first sample ahead of the edge, m.
    pub start: f64,
    /// Spacing of samples, m.
    pub spacing: f64,
    /// `d_cutoff`: no sample beyond this distance, m.
    pub cutoff: f64,
    /// `lambda`, 1/m.
    pub lambda: f64,
}

impl ProfileSampling {
    /// Number of samples: every `start + j * spacing <= cutoff`, at least two.
    pub fn count(&self) -> usize {
        (((self.cutoff - self.start) / self.spacing).floor() as usize + 1).max(2)
    }
}

/// Samples the grid surface from `(x, y)` along the unit direction `dir` and fits the
/// weighted least-squares line.
pub fn fit_line(grid: &Grid, x: f64, y: f64, dir: [f64; 2], p: &ProfileSampling) -> SurfaceLine {
    let n = p.count();
    let (mut s0, mut s1, mut s2, mut t0, mut t1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    // The weights' common scale (the seed's C3) cancels in the fit, so it is left out.
    let decay = (-p.lambda * p.spacing).exp();
    let mut w = (-p.lambda * p.start).exp();
    for j in 0..n {
        let s = p.start + j as f64 * p.spacing;
        let z = grid.sample(x + s * dir[0], y + s * dir[1]);
        s0 += w;
        s1 += w * s;
        s2 += w * s * s;
        t0 += w * z;
        t1 += w * s * z;
        w *= decay;
    }
    let det = s0 * s2 - s1 * s1;
    // Weights that vanish past the first point (huge lambda) leave one point: flat line.
    let slope = if det > 1e-12 * s0 * s2 { (s0 * t1 - s1 * t0) / det } else { 0.0 };
    SurfaceLine { z0: (t0 - slope * s1) / s0, slope }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::grid::Layer;

    fn plane(slope: f64) -> Grid {
        let mut g = Grid::new(80, 10, 0.05, [0.0, 0.0], vec![-1.0; 800]);
        for iy in 0..10 {
            for ix in 0..80 {
                let [x, _] = g.cell_center(ix, iy);
                let i = g.index(ix, iy);
                g.push_layer(
                    i,
                    Layer { thickness: 1.0 + slope * x, void_ratio: 0.7, material: 0, disturbed: false },
                );
            }
        }
        g
    }

    #[test]
    fn recovers_a_plane_exactly_for_any_weights() {
        let g = plane(0.2);
        for lambda in [0.0, 2.0, 10.0] {
            let p = ProfileSampling { start: 0.075, spacing: 0.05, cutoff: 2.0, lambda };
            let line = fit_line(&g, 1.0, 0.25, [1.0, 0.0], &p);
            assert!((line.slope - 0.2).abs() < 1e-10, "lambda {lambda}: {}", line.slope);
            assert!((line.z0 - 0.2).abs() < 1e-10);
        }
    }

    #[test]
    fn weights_favour_the_near_surface() {
        // A step down 0.5 m ahead: a strong decay keeps the line near the blade's height.
        let mut g = plane(0.0);
        for iy in 0..10 {
            for ix in 40..80 {
                let i = g.index(ix, iy);
                g.cut_to(i, -0.5, |_, _, _| {});
            }
        }
        let flat = ProfileSampling { start: 0.075, spacing: 0.05, cutoff: 2.0, lambda: 0.0 };
        let near = ProfileSampling { lambda: 20.0, ..flat };
        let a = fit_line(&g, 0.5, 0.25, [1.0, 0.0], &flat);
        let b = fit_line(&g, 0.5, 0.25, [1.0, 0.0], &near);
        assert!(b.z0.abs() < 0.01 && b.slope.abs() < a.slope.abs());
    }
}
