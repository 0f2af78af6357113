//! `soildoze._core`: the thin PyO3 binding of `soildoze-core`. It converts arguments,
//! calls the core once with the GIL released and maps errors; there is no physics here.

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use soildoze_core::soil::{fee, FeeInput, SingularFallback, SoilMaterial as CoreMaterial};
use soildoze_core::SimError;

mod errors;
mod rig;
mod sim;
mod truth;

/// The physical domain of each `fee` argument: (name, lower, upper, inclusive bounds, text).
const FEE_DOMAIN: [(&str, f64, f64, bool, &str); 9] = [
    ("depth", f64::NEG_INFINITY, f64::INFINITY, true, "a finite depth in m (<= 0 is no contact)"),
    ("blade_angle", 0.0, std::f64::consts::PI, false, "an angle in (0, pi) rad"),
    (
        "surface_angle",
        -std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_2,
        false,
        "an angle in (-pi/2, pi/2) rad",
    ),
    ("friction_angle", 0.0, std::f64::consts::FRAC_PI_2, false, "an angle in [0, pi/2) rad"),
    ("cohesion", 0.0, f64::INFINITY, true, "a finite cohesion >= 0 Pa"),
    ("unit_weight", 0.0, f64::INFINITY, true, "a finite unit weight >= 0 N/m^3"),
    (
        "tool_friction_angle",
        -std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_2,
        false,
        "an angle in (-pi/2, pi/2) rad",
    ),
    ("adhesion", f64::NEG_INFINITY, f64::INFINITY, true, "a finite adhesion in Pa"),
    ("surcharge", 0.0, f64::INFINITY, true, "a finite surcharge >= 0 N/m"),
];

/// Checks one argument array against its domain, naming the first bad element.
fn check_domain(index: usize, values: &[f64]) -> Result<(), SimError> {
    let (name, lo, hi, inclusive, expected) = FEE_DOMAIN[index];
    // friction_angle is closed at 0 (a purely cohesive soil), open at pi/2.
    let lo_ok = |v: f64| if inclusive || name == "friction_angle" { v >= lo } else { v > lo };
    let hi_ok = |v: f64| if inclusive { v <= hi } else { v < hi };
    for (i, &v) in values.iter().enumerate() {
        if !v.is_finite() || !lo_ok(v) || !hi_ok(v) {
            let at = if values.len() > 1 { format!(" at index {i}") } else { String::new() };
            return Err(SimError::invalid(name, expected, format!("{v}{at}")));
        }
    }
    Ok(())
}

/// Column-wise output of a batch of FEE evaluations.
struct FeeColumns {
    force: Vec<f64>,
    fx: Vec<f64>,
    fz: Vec<f64>,
    beta: Vec<f64>,
    n_gamma: Vec<f64>,
    n_c: Vec<f64>,
    n_q: Vec<f64>,
    n_ca: Vec<f64>,
    singular: Vec<bool>,
}

// Nine columns read at one index: a range loop is the clear form here.
#[allow(clippy::needless_range_loop)]
fn fee_columns(cols: &[&[f64]; 9], fallback: &SingularFallback) -> FeeColumns {
    let n = cols[0].len();
    let mut out = FeeColumns {
        force: Vec::with_capacity(n),
        fx: Vec::with_capacity(n),
        fz: Vec::with_capacity(n),
        beta: Vec::with_capacity(n),
        n_gamma: Vec::with_capacity(n),
        n_c: Vec::with_capacity(n),
        n_q: Vec::with_capacity(n),
        n_ca: Vec::with_capacity(n),
        singular: Vec::with_capacity(n),
    };
    for i in 0..n {
        let r = fee(
            &FeeInput {
                depth: cols[0][i],
                blade_angle: cols[1][i],
                surface_angle: cols[2][i],
                friction_angle: cols[3][i],
                cohesion: cols[4][i],
                unit_weight: cols[5][i],
                tool_friction_angle: cols[6][i],
                adhesion: cols[7][i],
                surcharge: cols[8][i],
            },
            fallback,
        );
        out.force.push(r.force);
        out.fx.push(r.fx);
        out.fz.push(r.fz);
        out.beta.push(r.beta);
        out.n_gamma.push(r.n_gamma);
        out.n_c.push(r.n_c);
        out.n_q.push(r.n_q);
        out.n_ca.push(r.n_ca);
        out.singular.push(r.singular);
    }
    out
}

/// Evaluates the FEE over equal-length contiguous float64 arrays (the Python wrapper
/// `soildoze.fee` broadcasts first). Validates every element, then computes with the GIL
/// released. Returns a dict of arrays.
#[pyfunction]
#[pyo3(signature = (depth, blade_angle, surface_angle, friction_angle, cohesion, unit_weight,
    tool_friction_angle, adhesion, surcharge, singular_force_per_depth, singular_depth_offset))]
#[allow(clippy::too_many_arguments)]
fn fee_batch<'py>(
    py: Python<'py>,
    depth: PyReadonlyArray1<'py, f64>,
    blade_angle: PyReadonlyArray1<'py, f64>,
    surface_angle: PyReadonlyArray1<'py, f64>,
    friction_angle: PyReadonlyArray1<'py, f64>,
    cohesion: PyReadonlyArray1<'py, f64>,
    unit_weight: PyReadonlyArray1<'py, f64>,
    tool_friction_angle: PyReadonlyArray1<'py, f64>,
    adhesion: PyReadonlyArray1<'py, f64>,
    surcharge: PyReadonlyArray1<'py, f64>,
    singular_force_per_depth: f64,
    singular_depth_offset: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let arrays = [
        &depth,
        &blade_angle,
        &surface_angle,
        &friction_angle,
        &cohesion,
        &unit_weight,
        &tool_friction_angle,
        &adhesion,
        &surcharge,
    ];
    let mut slices: Vec<&[f64]> = Vec::with_capacity(9);
    for (k, a) in arrays.iter().enumerate() {
        let s = a.as_slice().map_err(|_| {
            errors::to_py(
                py,
                SimError::invalid(FEE_DOMAIN[k].0, "a contiguous float64 array", "a strided array"),
            )
        })?;
        slices.push(s);
    }
    let n = slices[0].len();
    if let Some(k) = slices.iter().position(|s| s.len() != n) {
        return Err(errors::to_py(
            py,
            SimError::invalid(
                FEE_DOMAIN[k].0,
                &format!("an array of length {n}"),
                format!("length {}", slices[k].len()),
            ),
        ));
    }
    if !(singular_force_per_depth.is_finite() && singular_force_per_depth > 0.0) {
        return Err(errors::to_py(
            py,
            SimError::invalid(
                "singular_force_per_depth",
                "a finite value > 0 N/m^2",
                singular_force_per_depth,
            ),
        ));
    }
    if !(singular_depth_offset.is_finite() && singular_depth_offset >= 0.0) {
        return Err(errors::to_py(
            py,
            SimError::invalid("singular_depth_offset", "a finite offset >= 0 m", singular_depth_offset),
        ));
    }
    let cols: [&[f64]; 9] = slices.try_into().expect("nine arguments");
    let fallback =
        SingularFallback { force_per_depth: singular_force_per_depth, depth_offset: singular_depth_offset };
    let result = py.detach(|| -> Result<FeeColumns, SimError> {
        for (k, c) in cols.iter().enumerate() {
            check_domain(k, c)?;
        }
        // The wedge needs the blade to meet the surface ahead of its edge: d' > 0.
        if let Some(i) = (0..n).find(|&i| cols[1][i] <= cols[2][i]) {
            return Err(SimError::invalid(
                "blade_angle",
                "an angle greater than surface_angle (the blade must meet the surface ahead of its edge)",
                format!("{} <= surface_angle {} at index {i}", cols[1][i], cols[2][i]),
            ));
        }
        Ok(fee_columns(&cols, &fallback))
    });
    let cols = result.map_err(|e| errors::to_py(py, e))?;
    let out = PyDict::new(py);
    out.set_item("force", PyArray1::from_vec(py, cols.force))?;
    out.set_item("fx", PyArray1::from_vec(py, cols.fx))?;
    out.set_item("fz", PyArray1::from_vec(py, cols.fz))?;
    out.set_item("beta", PyArray1::from_vec(py, cols.beta))?;
    out.set_item("n_gamma", PyArray1::from_vec(py, cols.n_gamma))?;
    out.set_item("n_c", PyArray1::from_vec(py, cols.n_c))?;
    out.set_item("n_q", PyArray1::from_vec(py, cols.n_q))?;
    out.set_item("n_ca", PyArray1::from_vec(py, cols.n_ca))?;
    out.set_item("singular", PyArray1::from_vec(py, cols.singular))?;
    Ok(out)
}

/// A soil material: the preset or file it came from, its raw fields and its derived
/// properties at a relative density.
#[pyclass(name = "SoilMaterial", module = "soildoze", frozen)]
struct PySoilMaterial {
    inner: CoreMaterial,
    source: String,
}

#[pymethods]
impl PySoilMaterial {
    /// One of the embedded presets by name (`clay`, `loam`, `sand`, `gravel`).
    #[staticmethod]
    fn preset(py: Python<'_>, name: &str) -> PyResult<Self> {
        let inner = CoreMaterial::preset(name).map_err(|e| errors::to_py(py, e))?;
        Ok(Self { inner, source: format!("preset:{}", name.to_ascii_lowercase()) })
    }

    /// The names of the embedded presets.
    #[staticmethod]
    fn presets() -> Vec<&'static str> {
        CoreMaterial::preset_names()
    }

    /// A material from a TOML file.
    #[staticmethod]
    fn from_file(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let p = path.to_string_lossy().into_owned();
        let inner = CoreMaterial::from_file(&p).map_err(|e| errors::to_py(py, e))?;
        Ok(Self { inner, source: p })
    }

    /// A material from TOML text; `source` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, source = "<string>"))]
    fn from_toml(py: Python<'_>, text: &str, source: &str) -> PyResult<Self> {
        let inner = CoreMaterial::from_toml(text, source).map_err(|e| errors::to_py(py, e))?;
        Ok(Self { inner, source: source.to_owned() })
    }

    /// The material's name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Where the material came from (`preset:sand` or a path).
    #[getter]
    fn source(&self) -> &str {
        &self.source
    }

    /// Densest and loosest void ratio `(e_min, e_max)`.
    #[getter]
    fn void_ratio_range(&self) -> (f64, f64) {
        (self.inner.density.void_ratio_min, self.inner.density.void_ratio_max)
    }

    /// Default relative density of undisturbed soil, in [0, 1].
    #[getter]
    fn relative_density(&self) -> f64 {
        self.inner.density.relative_density
    }

    /// Angle of repose of loose soil, rad.
    #[getter]
    fn angle_of_repose(&self) -> f64 {
        self.inner.erosion.angle_of_repose_deg.to_radians()
    }

    /// Derived properties (SI units, radians) at relative density `relative_density` in
    /// [0, 1] (default: the material's), or at `void_ratio` if given instead.
    #[pyo3(signature = (relative_density = None, *, void_ratio = None))]
    fn properties<'py>(
        &self,
        py: Python<'py>,
        relative_density: Option<f64>,
        void_ratio: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let e = match (relative_density, void_ratio) {
            (Some(_), Some(_)) => {
                return Err(errors::to_py(
                    py,
                    SimError::invalid(
                        "relative_density",
                        "either relative_density or void_ratio, not both",
                        "both",
                    ),
                ))
            }
            (_, Some(e)) => {
                if !(e.is_finite() && e > 0.0) {
                    return Err(errors::to_py(
                        py,
                        SimError::invalid("void_ratio", "a finite void ratio > 0", e),
                    ));
                }
                e
            }
            (rd, None) => {
                let rd = rd.unwrap_or(self.inner.density.relative_density);
                if !(0.0..=1.0).contains(&rd) {
                    return Err(errors::to_py(
                        py,
                        SimError::invalid("relative_density", "a fraction in [0, 1] (not percent)", rd),
                    ));
                }
                self.inner.void_ratio_at(rd)
            }
        };
        let p = self.inner.properties(e);
        let f = &self.inner.fee;
        let d = PyDict::new(py);
        d.set_item("void_ratio", p.void_ratio)?;
        d.set_item("relative_density", p.relative_density)?;
        d.set_item("unit_weight", p.unit_weight)?;
        d.set_item("friction_angle", p.friction_angle)?;
        d.set_item("cohesion", p.cohesion)?;
        d.set_item("tool_friction_angle", p.tool_friction_angle)?;
        d.set_item("adhesion", p.adhesion)?;
        d.set_item("force_scale", p.force_scale)?;
        d.set_item("surcharge_factor", f.surcharge_factor)?;
        d.set_item("singular_force_per_depth", f.singular_force_per_depth_n_m2)?;
        d.set_item("singular_depth_offset", f.singular_depth_offset_m)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!("SoilMaterial(name={:?}, source={:?})", self.inner.name, self.source)
    }
}

/// The text of an embedded scene or soil file, by its path under `envs/`
/// (e.g. `soils/sand.toml`).
#[pyfunction]
fn asset(py: Python<'_>, path: &str) -> PyResult<&'static str> {
    soildoze_core::assets::get(path).ok_or_else(|| {
        let names: Vec<&str> = soildoze_core::assets::ASSETS.iter().map(|(p, _)| *p).collect();
        errors::to_py(
            py,
            SimError::NotFound {
                kind: "embedded file".into(),
                name: path.to_owned(),
                available: names.join(", "),
            },
        )
    })
}

/// The paths (under `envs/`) of every embedded scene and soil file.
#[pyfunction]
fn asset_paths() -> Vec<&'static str> {
    soildoze_core::assets::ASSETS.iter().map(|(p, _)| *p).collect()
}

/// The native module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_function(wrap_pyfunction!(fee_batch, m)?)?;
    m.add_function(wrap_pyfunction!(asset, m)?)?;
    m.add_function(wrap_pyfunction!(asset_paths, m)?)?;
    m.add_class::<PySoilMaterial>()?;
    m.add_class::<rig::PyBladeRig>()?;
    m.add_class::<sim::PySim>()?;
    m.add_class::<sim::PySimBatch>()?;
    m.add_function(wrap_pyfunction!(rig::scenes, m)?)?;
    m.add_function(wrap_pyfunction!(truth::sim_slice_soil, m)?)?;
    m.add_function(wrap_pyfunction!(truth::sim_soil_at, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The proprioception's names, in their order at the end of every observation.
    m.add("PROPRIO_NAMES", pyo3::types::PyTuple::new(m.py(), soildoze_core::env::task::PROPRIO_NAMES)?)?;
    m.add(
        "SITE_PROPRIO_NAMES",
        pyo3::types::PyTuple::new(m.py(), soildoze_core::env::task::SITE_PROPRIO_NAMES)?,
    )?;
    Ok(())
}
