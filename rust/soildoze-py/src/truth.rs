//! Ground truth of a grading episode for soil-property estimation: the soil each blade
//! slice cut in the last physics step, and the soil at given elevations of the grid.
//! Read-only views of a `Sim`; conversion only.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;
use crate::sim::PySim;

/// Per blade slice (across the blade, from its right end, -y, to its left): the soil the
/// FEE cut in the last physics step (the layer at the cut's mid-depth just ahead of the
/// edge) and the FEE's inputs and terms. Keys: `depth` (m, <= 0 out of contact),
/// `material` (stratum index, -1 out of contact), `void_ratio`, `relative_density`,
/// `friction_angle` (rad), `cohesion` (Pa), `unit_weight` (N/m^3),
/// `tool_friction_angle` (rad, the material's, before velocity smoothing), `adhesion`
/// (Pa, the material's), `delta` and `adhesion_used` (after smoothing), `alpha`, `rho`,
/// `beta` (rad), `surcharge` (N/m), `singular`, `term_gamma`, `term_c`, `term_q`,
/// `term_ca` (N/m), and `slice_width` (m).
#[pyfunction]
pub fn sim_slice_soil<'py>(py: Python<'py>, sim: PyRef<'py, PySim>) -> PyResult<Bound<'py, PyDict>> {
    let world = &sim.task.world;
    let slices = &world.blade.slices;
    let n = slices.len();
    let mut cols: Vec<(&str, Vec<f64>)> = [
        "depth",
        "void_ratio",
        "relative_density",
        "friction_angle",
        "cohesion",
        "unit_weight",
        "tool_friction_angle",
        "adhesion",
        "delta",
        "adhesion_used",
        "alpha",
        "rho",
        "beta",
        "surcharge",
        "term_gamma",
        "term_c",
        "term_q",
        "term_ca",
    ]
    .iter()
    .map(|k| (*k, Vec::with_capacity(n)))
    .collect();
    let mut material = Vec::with_capacity(n);
    let mut singular = Vec::with_capacity(n);
    for s in slices {
        let g = &s.diag;
        let cut = g.depth > 0.0;
        let m = &world.materials[g.material as usize];
        let p = m.material.properties(g.void_ratio);
        let (nan, off) = (f64::NAN, !cut);
        let pick = |v: f64| if off { nan } else { v };
        let row = [
            g.depth,
            pick(g.void_ratio),
            pick(p.relative_density),
            pick(p.friction_angle),
            pick(p.cohesion),
            pick(p.unit_weight),
            pick(m.tool_friction_angle),
            pick(p.adhesion),
            pick(g.delta),
            pick(g.adhesion),
            g.alpha,
            g.rho,
            g.beta,
            g.surcharge,
            g.terms[0],
            g.terms[1],
            g.terms[2],
            g.terms[3],
        ];
        for ((_, col), v) in cols.iter_mut().zip(row) {
            col.push(v);
        }
        material.push(if cut { g.material as i32 } else { -1 });
        singular.push(g.singular);
    }
    let d = PyDict::new(py);
    for (k, v) in cols {
        d.set_item(k, PyArray1::from_vec(py, v))?;
    }
    d.set_item("material", PyArray1::from_vec(py, material))?;
    d.set_item("singular", PyArray1::from_vec(py, singular))?;
    d.set_item("slice_width", world.blade.slice_width())?;
    Ok(d)
}

/// The soil of the grid at elevation `z[iy, ix]` of every cell (the layer holding it, as
/// the FEE picks the soil it cuts; above the surface the top layer, below bedrock the
/// bottom one): `material` (stratum index, -1 on an empty column), `void_ratio`, `relative_density`, `friction_angle` (rad), `cohesion`
/// (Pa), `unit_weight` (N/m^3), `tool_friction_angle` (rad), `adhesion` (Pa), each of
/// the grid's shape (NaN where there is no soil), and `materials` (the strata's names).
#[pyfunction]
pub fn sim_soil_at<'py>(
    py: Python<'py>,
    sim: PyRef<'py, PySim>,
    z: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let world = &sim.task.world;
    let g = &world.grid;
    let (ny, nx) = (g.ny(), g.nx());
    if z.shape() != [ny, nx] {
        let t = errors::types(py)?;
        return Err(errors::raise(
            py,
            &t.invalid_argument,
            format!("z: expected the grid's shape ({ny}, {nx}), got {:?}", z.shape()),
        ));
    }
    let z = z.as_array();
    let keys = [
        "void_ratio",
        "relative_density",
        "friction_angle",
        "cohesion",
        "unit_weight",
        "tool_friction_angle",
        "adhesion",
    ];
    let mut cols: Vec<Vec<f64>> = keys.iter().map(|_| Vec::with_capacity(nx * ny)).collect();
    let mut material = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let i = g.index(ix, iy);
            let row = match g.layer_at(i, z[[iy, ix]]) {
                Some(l) => {
                    let m = &world.materials[l.material as usize];
                    let p = m.material.properties(l.void_ratio);
                    material.push(l.material as i32);
                    [
                        l.void_ratio,
                        p.relative_density,
                        p.friction_angle,
                        p.cohesion,
                        p.unit_weight,
                        m.tool_friction_angle,
                        p.adhesion,
                    ]
                }
                None => {
                    material.push(-1);
                    [f64::NAN; 7]
                }
            };
            for (col, v) in cols.iter_mut().zip(row) {
                col.push(v);
            }
        }
    }
    let d = PyDict::new(py);
    for (k, v) in keys.iter().zip(cols) {
        d.set_item(*k, PyArray1::from_vec(py, v).reshape([ny, nx])?)?;
    }
    d.set_item("material", PyArray1::from_vec(py, material).reshape([ny, nx])?)?;
    let names: Vec<String> = world.materials.iter().map(|m| m.material.name.clone()).collect();
    d.set_item("materials", names)?;
    Ok(d)
}
