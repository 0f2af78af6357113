//! Piecewise-linear tables of a soil property against void ratio (the seed's `f_phi(e)`,
//! `f_c(e)`, `f_F(e)`), clamped at their ends.

use serde::Deserialize;

/// Most rows in a table: material tables hold a handful, and every evaluation scans them.
pub const MAX_ROWS: usize = 256;

/// A piecewise-linear function given by points `(x, y)` with strictly increasing `x`.
/// Outside `[x_first, x_last]` it is constant (clamped at its ends).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(try_from = "Vec<[f64; 2]>")]
pub struct PiecewiseLinear {
    xs: Vec<f64>,
    ys: Vec<f64>,
}

impl PiecewiseLinear {
    /// A table from its points; `x` must increase strictly and every value be finite.
    pub fn new(points: &[[f64; 2]]) -> Result<Self, String> {
        if points.is_empty() {
            return Err("expected at least one [x, y] row, got an empty table".into());
        }
        if points.len() > MAX_ROWS {
            return Err(format!("expected at most {MAX_ROWS} rows, got {}", points.len()));
        }
        for (i, [x, y]) in points.iter().enumerate() {
            if !x.is_finite() || !y.is_finite() {
                return Err(format!("row {i}: expected finite numbers, got [{x}, {y}]"));
            }
            if i > 0 && *x <= points[i - 1][0] {
                return Err(format!(
                    "row {i}: expected void ratios sorted strictly increasing, got {x} after {}",
                    points[i - 1][0]
                ));
            }
        }
        Ok(Self { xs: points.iter().map(|p| p[0]).collect(), ys: points.iter().map(|p| p[1]).collect() })
    }

    /// A table that is `y` everywhere.
    pub fn constant(y: f64) -> Self {
        Self { xs: vec![0.0], ys: vec![y] }
    }

    /// The table's value at `x`, linearly interpolated, clamped at the ends.
    pub fn eval(&self, x: f64) -> f64 {
        let n = self.xs.len();
        if x <= self.xs[0] {
            return self.ys[0];
        }
        if x >= self.xs[n - 1] {
            return self.ys[n - 1];
        }
        // Tables are a handful of rows: a linear scan beats a binary search here.
        let i = self.xs.iter().position(|&xi| xi > x).unwrap();
        let t = (x - self.xs[i - 1]) / (self.xs[i] - self.xs[i - 1]);
        self.ys[i - 1] + t * (self.ys[i] - self.ys[i - 1])
    }

    /// The table's rows as `[x, y]` pairs.
    pub fn points(&self) -> Vec<[f64; 2]> {
        self.xs.iter().zip(&self.ys).map(|(&x, &y)| [x, y]).collect()
    }

    /// The smallest and largest `y` of the table.
    pub fn y_range(&self) -> (f64, f64) {
        let lo = self.ys.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self.ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    }
}

impl TryFrom<Vec<[f64; 2]>> for PiecewiseLinear {
    type Error = String;
    fn try_from(points: Vec<[f64; 2]>) -> Result<Self, String> {
        Self::new(&points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_clamps() {
        let t = PiecewiseLinear::new(&[[0.5, 1.0], [0.7, 0.6], [0.9, 0.5]]).unwrap();
        assert_eq!(t.eval(0.1), 1.0);
        assert_eq!(t.eval(0.5), 1.0);
        assert!((t.eval(0.6) - 0.8).abs() < 1e-15);
        assert!((t.eval(0.8) - 0.55).abs() < 1e-15);
        assert_eq!(t.eval(0.9), 0.5);
        assert_eq!(t.eval(5.0), 0.5);
    }

    #[test]
    fn rejects_unsorted_and_non_finite_rows() {
        let err = PiecewiseLinear::new(&[[0.7, 1.0], [0.5, 2.0]]).unwrap_err();
        assert!(err.contains("row 1") && err.contains("0.5 after 0.7"), "{err}");
        assert!(PiecewiseLinear::new(&[[0.5, f64::NAN]]).is_err());
        assert!(PiecewiseLinear::new(&[]).is_err());
    }
}
