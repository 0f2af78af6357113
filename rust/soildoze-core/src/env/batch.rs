//! A batch of grading episodes stepped in parallel on a pool of worker threads (rayon),
//! for the native vector env. Episode `i` of a batch reset with `seed` uses `seed + i`,
//! and each episode is stepped by exactly the code a single env runs, so a batch's
//! trajectories equal those of N single envs.

use rayon::prelude::*;

use crate::config::Scene;
use crate::env::task::GradingTask;
use crate::error::{SimError, SimResult};
use crate::info::Info;

/// Most episodes in a batch.
pub const MAX_ENVS: usize = 4096;
/// Most worker threads: far above any machine's cores, low enough that a typo does not
/// spend minutes starting threads.
pub const MAX_THREADS: usize = 256;

/// N grading episodes of one scene.
pub struct TaskBatch {
    scene: Scene,
    base_dir: Option<std::path::PathBuf>,
    /// The episodes.
    pub tasks: Vec<GradingTask>,
    /// The seed each episode was last reset with.
    pub seeds: Vec<u64>,
    pool: rayon::ThreadPool,
}

impl std::fmt::Debug for TaskBatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TaskBatch").field("n", &self.tasks.len()).field("threads", &self.threads()).finish()
    }
}

impl TaskBatch {
    /// `n` episodes of `scene` seeded `seed + i`, stepped on `threads` workers.
    pub fn new(
        scene: &Scene,
        n: usize,
        seed: u64,
        threads: usize,
        base_dir: Option<std::path::PathBuf>,
    ) -> SimResult<Self> {
        if !(1..=MAX_ENVS).contains(&n) {
            return Err(SimError::invalid("num_envs", &format!("1 to {MAX_ENVS}"), n));
        }
        if !(1..=MAX_THREADS).contains(&threads) {
            return Err(SimError::invalid("num_threads", &format!("1 to {MAX_THREADS}"), threads));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| SimError::invalid("num_threads", "a thread pool that starts", e.to_string()))?;
        let seeds: Vec<u64> = (0..n as u64).map(|i| seed.wrapping_add(i)).collect();
        let tasks = pool.install(|| {
            seeds
                .par_iter()
                .map(|&s| GradingTask::new(scene, s, base_dir.as_deref()))
                .collect::<SimResult<Vec<_>>>()
        })?;
        Ok(Self { scene: scene.clone(), base_dir, tasks, seeds, pool })
    }

    /// Worker threads.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Resets episode `i` with `seed`.
    pub fn reset_one(&mut self, i: usize, seed: u64) -> SimResult<()> {
        self.tasks[i] = GradingTask::new(&self.scene, seed, self.base_dir.as_deref())?;
        self.seeds[i] = seed;
        Ok(())
    }

    /// Puts episode `i` in the state of one reset with `seed` and stepped with `actions`
    /// (`GradingTask::replay`); on an error it is left as it was.
    pub fn replay_one(&mut self, i: usize, seed: u64, actions: &[[f64; 2]]) -> SimResult<()> {
        self.tasks[i] = GradingTask::replay(&self.scene, seed, actions, self.base_dir.as_deref())?;
        self.seeds[i] = seed;
        Ok(())
    }

    /// Resets episode `indices[k]` with `seeds[k]` for every k, in parallel (an autoreset
    /// of the episodes that ended, which would otherwise build their worlds one by one
    /// while the workers wait). On an error nothing is reset.
    pub fn reset_some(&mut self, indices: &[usize], seeds: &[u64]) -> SimResult<()> {
        let n = self.tasks.len();
        if seeds.len() != indices.len() {
            return Err(SimError::invalid(
                "seeds",
                &format!("{} seeds, one per index", indices.len()),
                seeds.len().to_string(),
            ));
        }
        let mut seen = vec![false; n];
        for &i in indices {
            if i >= n || std::mem::replace(&mut seen[i], true) {
                let expected = format!("distinct indices below {n}");
                return Err(SimError::invalid("indices", &expected, format!("{indices:?}")));
            }
        }
        for ((&i, &seed), task) in indices.iter().zip(seeds).zip(self.fresh(seeds)?) {
            self.tasks[i] = task;
            self.seeds[i] = seed;
        }
        Ok(())
    }

    /// New episodes of the scene, one per seed, built in parallel.
    fn fresh(&self, seeds: &[u64]) -> SimResult<Vec<GradingTask>> {
        let (scene, base) = (&self.scene, self.base_dir.as_deref());
        self.pool.install(|| seeds.par_iter().map(|&s| GradingTask::new(scene, s, base)).collect())
    }

    /// Resets every episode, `i` with `seeds[i]`, in parallel.
    pub fn reset_all(&mut self, seeds: &[u64]) -> SimResult<()> {
        if seeds.len() != self.tasks.len() {
            return Err(SimError::invalid(
                "seeds",
                &format!("{} seeds, one per episode", self.tasks.len()),
                seeds.len().to_string(),
            ));
        }
        self.tasks = self.fresh(seeds)?;
        self.seeds = seeds.to_vec();
        Ok(())
    }

    /// Steps episode `i` under `actions[i]`, or resets it with seed `resets[i]` when that
    /// is given (the vector env's autoreset: the step's action is ignored), all in
    /// parallel; writes each observation into its row of `obs` (row-major,
    /// `n x observation_len`) and returns each episode's info, fresh after a reset.
    pub fn step(
        &mut self,
        actions: &[[f64; 2]],
        resets: &[Option<u64>],
        obs: &mut [f64],
    ) -> SimResult<Vec<Info>> {
        let n = self.tasks.len();
        if actions.len() != n || resets.len() != n {
            let got = format!("{} actions and {} resets", actions.len(), resets.len());
            return Err(SimError::invalid("actions", &format!("{n} actions and {n} resets"), got));
        }
        let len = self.tasks.first().map_or(0, GradingTask::observation_len);
        let (scene, base) = (&self.scene, self.base_dir.as_deref());
        let tasks = &mut self.tasks;
        let infos = self.pool.install(|| {
            tasks
                .par_iter_mut()
                .zip(actions.par_iter().zip(resets.par_iter()))
                .zip(obs.par_chunks_mut(len))
                .map(|((t, (a, reset)), out)| {
                    match reset {
                        Some(seed) => *t = GradingTask::new(scene, *seed, base)?,
                        None => {
                            t.step(*a);
                        }
                    }
                    t.observe(out);
                    Ok(t.info())
                })
                .collect::<SimResult<Vec<Info>>>()
        })?;
        for (seed, reset) in self.seeds.iter_mut().zip(resets) {
            if let Some(s) = reset {
                *seed = *s;
            }
        }
        Ok(infos)
    }

    /// Every episode's info now.
    pub fn infos(&self) -> Vec<Info> {
        self.tasks.iter().map(GradingTask::info).collect()
    }

    /// Writes every observation into `obs`.
    pub fn observe(&self, obs: &mut [f64]) {
        let len = self.tasks.first().map_or(0, GradingTask::observation_len);
        for (t, out) in self.tasks.iter().zip(obs.chunks_mut(len)) {
            t.observe(out);
        }
    }
}
