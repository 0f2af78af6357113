//! `soildoze._core.Sim`: one grading episode (`soildoze_core::task`) behind `reset` and
//! `step`. Conversion only: each call checks its arguments, runs the core once with the
//! GIL released, and writes the observation into a numpy array.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use soildoze_core::batch::TaskBatch;
use soildoze_core::render::{render_top_down, Overlay, Polygon, Segment, Style, View};
use soildoze_core::scene::Scene;
use soildoze_core::task::{GradingTask, StepInfo, MAP_CLIP_M, PROPRIO_LEN};
use soildoze_core::SimError;

use crate::errors;
use crate::rig::{load_scene, overrides_from};

/// One grading episode over a scene: `reset(seed)` builds the terrain from the seed,
/// `step(action)` advances `frame_skip` physics steps.
#[pyclass(name = "Sim", module = "soildoze")]
pub struct PySim {
    scene: Scene,
    base_dir: Option<std::path::PathBuf>,
    pub(crate) task: GradingTask,
}

/// Runs `f`, turning a Rust panic into a `SoilDozeError` (never a crash or a
/// `PanicException` the env's callers would not expect).
fn guarded<T>(py: Python<'_>, what: &str, f: impl FnOnce() -> T + Send) -> PyResult<T>
where
    T: Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(f))).map_err(|p| {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
            .unwrap_or_else(|| "unknown panic".into());
        match errors::types(py) {
            Ok(t) => errors::raise(py, &t.base, format!("internal error in {what}: {msg}")),
            Err(e) => e,
        }
    })
}

fn info_dict<'py>(py: Python<'py>, task: &GradingTask, s: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("reward_progress", s.reward.progress)?;
    d.set_item("reward_stall", s.reward.stall)?;
    d.set_item("reward_effort", s.reward.effort)?;
    d.set_item("stalled", s.stalled)?;
    d.set_item("blade_force_n", s.blade_force.to_vec())?;
    d.set_item("speed_m_s", s.speed)?;
    d.set_item("volume_error_m3", s.volume_error)?;
    d.set_item("rms_error_m", s.rms_error)?;
    let ledger = s.ledger;
    d.set_item("soil_solid_volume_m3", ledger.grid + ledger.pile + ledger.particles)?;
    d.set_item("spilled_solid_volume_m3", ledger.spilled)?;
    let edge = task.edge();
    d.set_item("edge_m", edge.to_vec())?;
    // The FEE of the last step, summed over the blade's slices in contact.
    let blade = &task.world.blade;
    let w_s = blade.slice_width();
    let names = ["fee_term_gamma_n", "fee_term_c_n", "fee_term_q_n", "fee_term_ca_n"];
    for (j, name) in names.iter().enumerate() {
        let v: f64 = blade.slices.iter().filter(|k| k.diag.depth > 0.0).map(|k| k.diag.terms[j] * w_s).sum();
        d.set_item(*name, v)?;
    }
    let cutting: Vec<_> = blade.slices.iter().filter(|k| k.diag.depth > 0.0).collect();
    let mean = |f: &dyn Fn(&soildoze_core::tool::blade::SliceDiag) -> f64| {
        if cutting.is_empty() {
            0.0
        } else {
            cutting.iter().map(|k| f(&k.diag)).sum::<f64>() / cutting.len() as f64
        }
    };
    d.set_item("fee_depth_m", mean(&|g| g.depth))?;
    d.set_item("fee_beta_rad", mean(&|g| g.beta))?;
    d.set_item("fee_surcharge_n_m", mean(&|g| g.surcharge))?;
    // Ground truth of the soil just ahead of the edge.
    if let Some((m, p)) = task.world.soil_at(edge[0] + 0.1, edge[1]) {
        d.set_item("soil_material", task.world.materials[m].material.name.clone())?;
        d.set_item("soil_friction_angle_rad", p.friction_angle)?;
        d.set_item("soil_cohesion_pa", p.cohesion)?;
        d.set_item("soil_unit_weight_n_m3", p.unit_weight)?;
        d.set_item("soil_void_ratio", p.void_ratio)?;
        d.set_item("soil_relative_density", p.relative_density)?;
    }
    // The machine's state, when the scene has one.
    if let Some(m) = task.machine() {
        let c = &m.state;
        d.set_item("chassis_position_m", c.position.to_vec())?;
        d.set_item("chassis_yaw_pitch_roll_rad", vec![c.yaw, c.chassis_pitch, c.chassis_roll])?;
        d.set_item("arm_lift_rad", c.lift)?;
        d.set_item("track_slip", c.slip.to_vec())?;
        d.set_item("track_sinkage_m", c.sinkage.to_vec())?;
        d.set_item("track_load_n", c.track_load.to_vec())?;
        d.set_item("track_traction_n", c.traction.to_vec())?;
        d.set_item("traction_limit_n", c.traction_limit)?;
    }
    Ok(d)
}

impl PySim {
    fn observe<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let mut buf = vec![0.0; self.task.observation_len()];
        self.task.observe(&mut buf);
        PyArray1::from_vec(py, buf.into_iter().map(|v| v as f32).collect())
    }
}

#[pymethods]
impl PySim {
    /// A grading episode of `scene` (a name in `envs/` or a path), every stratum's soil
    /// replaced by `soil` when given, scene values overridden by keyword (`cell_size_m`,
    /// `task.speed_m_s`, `particles=False`, ...). The terrain comes from `seed`.
    #[new]
    #[pyo3(signature = (scene = "soildoze_v0", soil = None, seed = 0, **overrides))]
    fn new(
        py: Python<'_>,
        scene: &str,
        soil: Option<&str>,
        seed: u64,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let ov = overrides_from(py, overrides)?;
        let (scene, base_dir) = load_scene(py, scene, soil, &ov)?;
        let task = GradingTask::new(&scene, seed, base_dir.as_deref()).map_err(|e| errors::to_py(py, e))?;
        Ok(Self { scene, base_dir, task })
    }

    /// Starts a new episode with terrain from `seed`; returns (observation, info).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        let (scene, base) = (&self.scene, self.base_dir.clone());
        let task = guarded(py, "reset", || GradingTask::new(scene, seed, base.as_deref()))?
            .map_err(|e| errors::to_py(py, e))?;
        self.task = task;
        let info = info_dict(py, &self.task, self.task.last())?;
        Ok((self.observe(py), info))
    }

    /// One env step under `action` = (lift, pitch) in [-1, 1] (clipped). A NaN, infinite
    /// or wrongly sized action raises `InvalidAction` and leaves the state unchanged.
    /// Returns (observation, reward, terminated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: Vec<f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, Bound<'py, PyDict>)> {
        let t = errors::types(py)?;
        if action.len() != 2 {
            return Err(errors::raise(
                py,
                &t.invalid_action,
                format!("action: expected 2 values (lift, pitch), got {}", action.len()),
            ));
        }
        if let Some((i, v)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(errors::raise(
                py,
                &t.invalid_action,
                format!("action: expected finite values, got {v} at index {i}"),
            ));
        }
        let a = [action[0], action[1]];
        let task = &mut self.task;
        let info = guarded(py, "step", || task.step(a))?;
        let d = info_dict(py, &self.task, &info)?;
        Ok((self.observe(py), info.reward.total(), info.terminated, d))
    }

    /// A top-down frame (height, width, 3) uint8: terrain shaded and coloured by cut (red)
    /// and fill (blue) against the target, the machine (its tracks and body, or the
    /// point-mass carrier's outline), the blade, particles.
    #[pyo3(signature = (width = 640, height = 128))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: usize,
        height: usize,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let task = &self.task;
        let frame = guarded(py, "render", || {
            let g = &task.world.grid;
            let target = vec![task.config.target_height_m; g.nx() * g.ny()];
            let e = task.edge();
            let half = 0.5 * task.world.blade.width;
            let yellow = [240, 180, 20];
            let (polygons, yaw) = match task.machine() {
                // The tracks first, the body over them.
                Some(m) => {
                    let [body, left, right] = m.outlines();
                    let track = |p: [[f64; 2]; 4]| Polygon { points: p.to_vec(), color: [60, 60, 60] };
                    (
                        vec![track(left), track(right), Polygon { points: body.to_vec(), color: yellow }],
                        m.state.yaw,
                    )
                }
                None => (
                    vec![Polygon {
                        points: vec![
                            [e[0] - 4.0, -0.9],
                            [e[0] - 1.1, -0.9],
                            [e[0] - 1.1, 0.9],
                            [e[0] - 4.0, 0.9],
                        ],
                        color: yellow,
                    }],
                    0.0,
                ),
            };
            let (s, c) = yaw.sin_cos();
            let blade = Segment {
                a: [e[0] + s * half, e[1] - c * half],
                b: [e[0] - s * half, e[1] + c * half],
                width_m: 0.12,
                color: [30, 30, 30],
            };
            let particles: Vec<[f64; 3]> =
                task.world.particles.as_ref().map_or_else(Vec::new, |p| p.pos.clone());
            let segments = [blade];
            let overlay = Overlay { polygons: &polygons, segments: &segments, particles: &particles };
            render_top_down(g, Some(&target), &View::of_grid(g), &overlay, width, height, &Style::default())
        })?
        .map_err(|e| errors::to_py(py, e))?;
        let arr = numpy::ndarray::Array3::from_shape_vec((frame.height, frame.width, 3), frame.rgb)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(PyArray3::from_owned_array(py, arr))
    }

    /// Length of the observation vector.
    #[getter]
    fn observation_len(&self) -> usize {
        self.task.observation_len()
    }

    /// Shape of the height map in the observation, (along travel, across).
    #[getter]
    fn map_shape(&self) -> (usize, usize) {
        (self.task.config.map_ahead, self.task.config.map_across)
    }

    /// Length of the proprioception vector.
    #[getter]
    fn proprio_len(&self) -> usize {
        PROPRIO_LEN
    }

    /// Observations are clipped to +- this.
    #[getter]
    fn obs_bound(&self) -> f64 {
        MAP_CLIP_M
    }

    /// Physics time step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.scene.dt_s
    }

    /// Physics steps per env step.
    #[getter]
    fn frame_skip(&self) -> usize {
        self.task.config.frame_skip
    }

    /// Env steps a blade at the commanded speed needs to cross the lane.
    #[getter]
    fn lane_steps(&self) -> usize {
        let c = &self.task.config;
        ((c.lane_end_x_m - c.lane_start_x_m) / (c.speed_m_s * self.scene.dt_s * c.frame_skip as f64)).ceil()
            as usize
    }

    /// The scene's name.
    #[getter]
    fn scene_name(&self) -> String {
        self.scene.name.clone()
    }

    /// Surface heights, (ny, nx), m.
    #[getter]
    fn heights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let g = &self.task.world.grid;
        let arr = numpy::ndarray::Array2::from_shape_vec((g.ny(), g.nx()), g.surface().to_vec())
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(numpy::PyArray2::from_owned_array(py, arr))
    }
}

/// `n` observations of `len` values, row-major, as an (n, len) float32 array.
fn rows_f32(py: Python<'_>, n: usize, len: usize, obs: Vec<f64>) -> PyResult<Bound<'_, PyArray2<f32>>> {
    let arr = numpy::ndarray::Array2::from_shape_vec((n, len), obs.into_iter().map(|v| v as f32).collect())
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, arr))
}

/// N grading episodes stepped in parallel in Rust (the native vector env's core).
#[pyclass(name = "SimBatch", module = "soildoze")]
pub struct PySimBatch {
    batch: TaskBatch,
}

#[pymethods]
impl PySimBatch {
    /// `num_envs` episodes of `scene` on `num_threads` workers; episode `i` starts from
    /// terrain seed `seed + i` until reset. Other arguments as for `Sim`.
    #[new]
    #[pyo3(signature = (scene = "soildoze_v0", num_envs = 1, num_threads = 1, soil = None, seed = 0, **overrides))]
    fn new(
        py: Python<'_>,
        scene: &str,
        num_envs: usize,
        num_threads: usize,
        soil: Option<&str>,
        seed: u64,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let ov = overrides_from(py, overrides)?;
        let (scene, base_dir) = load_scene(py, scene, soil, &ov)?;
        let batch =
            guarded(py, "SimBatch", || TaskBatch::new(&scene, num_envs, seed, num_threads, base_dir))?
                .map_err(|e| errors::to_py(py, e))?;
        Ok(Self { batch })
    }

    /// Resets episode `i` with terrain seed `seeds[i]`; returns the observations (N, L).
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Vec<u64>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let batch = &mut self.batch;
        guarded(py, "reset", || batch.reset_all(&seeds))?.map_err(|e| errors::to_py(py, e))?;
        self.observations(py)
    }

    /// Resets one episode with terrain seed `seed`.
    fn reset_one(&mut self, py: Python<'_>, index: usize, seed: u64) -> PyResult<()> {
        if index >= self.batch.tasks.len() {
            let expected = format!("an index below {}", self.batch.tasks.len());
            return Err(errors::to_py(py, SimError::invalid("index", &expected, index)));
        }
        let batch = &mut self.batch;
        guarded(py, "reset_one", || batch.reset_one(index, seed))?.map_err(|e| errors::to_py(py, e))
    }

    /// Resets episode `indices[k]` with terrain seed `seeds[k]`, in parallel (indices
    /// distinct and below N; on an error nothing is reset).
    fn reset_some(&mut self, py: Python<'_>, indices: Vec<usize>, seeds: Vec<u64>) -> PyResult<()> {
        let batch = &mut self.batch;
        guarded(py, "reset_some", || batch.reset_some(&indices, &seeds))?.map_err(|e| errors::to_py(py, e))
    }

    /// Steps every episode under its row of `actions` (N, 2), in parallel. Returns
    /// (observations (N, L) float32, rewards (N,), terminated (N,), info: dict of arrays).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let t = errors::types(py)?;
        let n = self.batch.tasks.len();
        let a = actions.as_array();
        if a.shape() != [n, 2] {
            return Err(errors::raise(
                py,
                &t.invalid_action,
                format!("actions: expected shape ({n}, 2), got {:?}", a.shape()),
            ));
        }
        if let Some(v) = a.iter().find(|v| !v.is_finite()) {
            return Err(errors::raise(
                py,
                &t.invalid_action,
                format!("actions: expected finite values, got {v}"),
            ));
        }
        let acts: Vec<[f64; 2]> = a.outer_iter().map(|r| [r[0], r[1]]).collect();
        let len = self.batch.tasks[0].observation_len();
        let mut obs = vec![0.0; n * len];
        let batch = &mut self.batch;
        let infos = guarded(py, "step", || batch.step(&acts, &mut obs))?;
        let d = PyDict::new(py);
        let col = |f: &dyn Fn(&StepInfo) -> f64| PyArray1::from_vec(py, infos.iter().map(f).collect());
        d.set_item("reward_progress", col(&|s| s.reward.progress))?;
        d.set_item("reward_stall", col(&|s| s.reward.stall))?;
        d.set_item("reward_effort", col(&|s| s.reward.effort))?;
        d.set_item("volume_error_m3", col(&|s| s.volume_error))?;
        d.set_item("rms_error_m", col(&|s| s.rms_error))?;
        d.set_item("speed_m_s", col(&|s| s.speed))?;
        let ledgers: Vec<_> = infos.iter().map(|s| s.ledger).collect();
        d.set_item(
            "soil_solid_volume_m3",
            PyArray1::from_vec(py, ledgers.iter().map(|l| l.grid + l.pile + l.particles).collect()),
        )?;
        d.set_item(
            "spilled_solid_volume_m3",
            PyArray1::from_vec(py, ledgers.iter().map(|l| l.spilled).collect()),
        )?;
        let rewards = PyArray1::from_vec(py, infos.iter().map(|s| s.reward.total()).collect());
        let terminated = PyArray1::from_vec(py, infos.iter().map(|s| s.terminated).collect());
        Ok((rows_f32(py, n, len, obs)?, rewards, terminated, d))
    }

    /// The observations now, (N, L) float32.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.batch.tasks.len();
        let len = self.batch.tasks[0].observation_len();
        let mut obs = vec![0.0; n * len];
        self.batch.observe(&mut obs);
        rows_f32(py, n, len, obs)
    }

    /// Episodes in the batch.
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.tasks.len()
    }

    /// Worker threads.
    #[getter]
    fn num_threads(&self) -> usize {
        self.batch.threads()
    }
}
