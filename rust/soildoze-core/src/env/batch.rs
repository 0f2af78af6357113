//! A batch of grading episodes stepped in parallel, for the native vector env. Episode `i`
//! of a batch reset with `seed` uses `seed + i`, and each episode is stepped by exactly
//! the code a single env runs, so a batch's trajectories equal those of N single envs.
//!
//! The calling thread and `threads - 1` helpers ([`Helpers`]) share out the episodes one
//! at a time, the calling thread taking them from the front of the batch and the helpers
//! from the back, each the next as it finishes one: the call ends with the workers
//! finishing together rather than one waiting on a fixed half, and an episode is mostly
//! stepped by the same thread from call to call, its world in that core's cache. Sharing
//! them out from one end, or the costliest first, moved the worlds between the cores: in
//! one run of `cargo bench -p soildoze-core --bench batch` with those orderings, 1.40x and
//! 1.68x at 2 threads against this one's 1.82x. Which thread ran an episode never changes its result, and results are written
//! in index order. The calling thread asks
//! its `interrupted` callback every [`INTERRUPT_POLL`] (between physics steps when it is
//! stepping an episode itself); when it answers true, every worker stops at its next
//! physics step and the call returns [`SimError::Interrupted`], the episodes then at
//! different points (some stepped, some not, some part way through a step): reset the
//! batch ([`TaskBatch::needs_reset`]).

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use crate::config::Scene;
use crate::env::helpers::Helpers;
use crate::env::task::{Action, GradingTask, TaskTemplate};
use crate::error::{SimError, SimResult};
use crate::info::Info;

/// Most episodes in a batch.
pub const MAX_ENVS: usize = 4096;
/// Most worker threads: far above any machine's cores, low enough that a typo does not
/// spend minutes starting threads.
pub const MAX_THREADS: usize = 256;
/// How often the calling thread asks whether a batch call should stop (a batch call
/// shorter than this never asks).
pub const INTERRUPT_POLL: Duration = Duration::from_millis(25);

/// N grading episodes of one scene.
pub struct TaskBatch {
    template: Arc<TaskTemplate>,
    /// The episodes.
    pub tasks: Vec<GradingTask>,
    /// The seed each episode was last reset with.
    pub seeds: Vec<u64>,
    /// The helpers of the calling thread (`threads - 1` of them; none for one thread).
    helpers: Option<Helpers>,
    /// A call that changes episodes was interrupted (or panicked) part way: they are at
    /// different points until [`TaskBatch::reset_all`].
    needs_reset: bool,
}

impl std::fmt::Debug for TaskBatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TaskBatch").field("n", &self.tasks.len()).field("threads", &self.threads()).finish()
    }
}

/// What one episode does in a batch step.
struct Job<'a> {
    task: &'a mut GradingTask,
    seed: &'a mut u64,
    action: Action,
    reset: Option<u64>,
    obs: &'a mut [f64],
    info: &'a mut Option<Info>,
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
        Self::new_with(scene, n, seed, threads, base_dir, &mut || false)
    }

    /// [`Self::new`], asking `interrupted` every [`INTERRUPT_POLL`] while the episodes are
    /// built (thousands of large grids take a while): when it answers true the build stops
    /// with [`SimError::Interrupted`].
    pub fn new_with(
        scene: &Scene,
        n: usize,
        seed: u64,
        threads: usize,
        base_dir: Option<std::path::PathBuf>,
        interrupted: &mut dyn FnMut() -> bool,
    ) -> SimResult<Self> {
        if !(1..=MAX_ENVS).contains(&n) {
            return Err(SimError::invalid("num_envs", &format!("1 to {MAX_ENVS}"), n));
        }
        if !(1..=MAX_THREADS).contains(&threads) {
            return Err(SimError::invalid("num_threads", &format!("1 to {MAX_THREADS}"), threads));
        }
        let template = Arc::new(TaskTemplate::new(scene, base_dir.as_deref())?);
        let helpers =
            match threads {
                1 => None,
                _ => Some(Helpers::new(threads - 1).map_err(|e| {
                    SimError::invalid("num_threads", "helper threads that start", e.to_string())
                })?),
            };
        let seeds: Vec<u64> = (0..n as u64).map(|i| seed.wrapping_add(i)).collect();
        let mut built: Vec<Option<GradingTask>> = (0..n).map(|_| None).collect();
        let jobs: Vec<_> = built.iter_mut().zip(&seeds).collect();
        let done = run_parallel(helpers.as_ref(), jobs, interrupted, |(out, &s), _| {
            *out = Some(GradingTask::start(Arc::clone(&template), s));
        });
        if !done {
            return Err(SimError::Interrupted);
        }
        let tasks = built.into_iter().flatten().collect();
        Ok(Self { template, tasks, seeds, helpers, needs_reset: false })
    }

    /// Worker threads (the calling thread among them).
    pub fn threads(&self) -> usize {
        self.helpers.as_ref().map_or(1, |h| h.len() + 1)
    }

    /// True after a call that changes episodes was interrupted or panicked part way: the
    /// episodes are then at different points (one may be part way through a step, its
    /// actions no longer replaying to its state), so the batch wants [`Self::reset_all`]
    /// before it steps again. Partial resets leave it as it is.
    pub fn needs_reset(&self) -> bool {
        self.needs_reset
    }

    /// Runs `change` flagged [`Self::needs_reset`] until it returns (so a panic leaves the
    /// flag set); afterwards the flag is `after` (None: as it was) when `change` finished,
    /// set when it was interrupted.
    fn changing<T>(
        &mut self,
        after: Option<bool>,
        change: impl FnOnce(&mut Self) -> SimResult<T>,
    ) -> SimResult<T> {
        let before = std::mem::replace(&mut self.needs_reset, true);
        let result = change(self);
        if !matches!(result, Err(SimError::Interrupted)) {
            self.needs_reset = after.unwrap_or(before);
        }
        result
    }

    /// Resets episode `i` with `seed` (in place: `GradingTask::reset`).
    pub fn reset_one(&mut self, i: usize, seed: u64) -> SimResult<()> {
        let n = self.tasks.len();
        if i >= n {
            return Err(SimError::invalid("index", &format!("an index below {n}"), i));
        }
        self.changing(None, |b| {
            b.tasks[i].reset(seed);
            b.seeds[i] = seed;
            Ok(())
        })
    }

    /// Puts episode `i` in the state of one reset with `seed` and stepped with `actions`
    /// (`GradingTask::replay_in_place`); with `i` out of range nothing changes.
    pub fn replay_one(&mut self, i: usize, seed: u64, actions: &[Action]) -> SimResult<()> {
        let n = self.tasks.len();
        if i >= n {
            return Err(SimError::invalid("index", &format!("an index below {n}"), i));
        }
        self.changing(None, |b| {
            b.tasks[i].replay_in_place(seed, actions);
            b.seeds[i] = seed;
            Ok(())
        })
    }

    /// Resets episode `indices[k]` with `seeds[k]` for every k, in parallel (an autoreset
    /// of the episodes that ended, which would otherwise build their worlds one by one
    /// while the workers wait). With bad arguments nothing is reset.
    pub fn reset_some(&mut self, indices: &[usize], seeds: &[u64]) -> SimResult<()> {
        self.reset_some_with(indices, seeds, &mut || false)
    }

    /// [`Self::reset_some`], asking `interrupted` as [`Self::step_with`] does.
    pub fn reset_some_with(
        &mut self,
        indices: &[usize],
        seeds: &[u64],
        interrupted: &mut dyn FnMut() -> bool,
    ) -> SimResult<()> {
        let n = self.tasks.len();
        if seeds.len() != indices.len() {
            return Err(SimError::invalid(
                "seeds",
                &format!("{} seeds, one per index", indices.len()),
                seeds.len().to_string(),
            ));
        }
        let mut chosen: Vec<Option<u64>> = vec![None; n];
        for (&i, &seed) in indices.iter().zip(seeds) {
            if i >= n || chosen[i].replace(seed).is_some() {
                let expected = format!("distinct indices below {n}");
                return Err(SimError::invalid("indices", &expected, format!("{indices:?}")));
            }
        }
        self.changing(None, |b| b.reset_chosen(&chosen, interrupted))
    }

    /// Resets every episode, `i` with `seeds[i]`, in parallel.
    pub fn reset_all(&mut self, seeds: &[u64]) -> SimResult<()> {
        self.reset_all_with(seeds, &mut || false)
    }

    /// [`Self::reset_all`], asking `interrupted` as [`Self::step_with`] does.
    pub fn reset_all_with(&mut self, seeds: &[u64], interrupted: &mut dyn FnMut() -> bool) -> SimResult<()> {
        if seeds.len() != self.tasks.len() {
            return Err(SimError::invalid(
                "seeds",
                &format!("{} seeds, one per episode", self.tasks.len()),
                seeds.len().to_string(),
            ));
        }
        let chosen: Vec<Option<u64>> = seeds.iter().copied().map(Some).collect();
        self.changing(Some(false), |b| b.reset_chosen(&chosen, interrupted))
    }

    /// Resets episode `i` with `chosen[i]` where that is given, in parallel.
    fn reset_chosen(
        &mut self,
        chosen: &[Option<u64>],
        interrupted: &mut dyn FnMut() -> bool,
    ) -> SimResult<()> {
        let jobs: Vec<_> = self
            .tasks
            .iter_mut()
            .zip(self.seeds.iter_mut())
            .zip(chosen)
            .filter_map(|(t, c)| c.map(|s| (t, s)))
            .collect();
        let done = run_parallel(self.helpers.as_ref(), jobs, interrupted, |((task, seed), s), _| {
            task.reset(s);
            *seed = s;
        });
        if done {
            Ok(())
        } else {
            Err(SimError::Interrupted)
        }
    }

    /// Steps episode `i` under `actions[i]`, or resets it with seed `resets[i]` when that
    /// is given (the vector env's autoreset: the step's action is ignored), all in
    /// parallel; writes each observation into its row of `obs` (row-major,
    /// `n x observation_len`) and returns each episode's info, fresh after a reset.
    pub fn step(
        &mut self,
        actions: &[Action],
        resets: &[Option<u64>],
        obs: &mut [f64],
    ) -> SimResult<Vec<Info>> {
        self.step_with(actions, resets, obs, &mut || false)
    }

    /// [`Self::step`], the calling thread asking `interrupted` every [`INTERRUPT_POLL`]
    /// while the workers run: when it answers true they stop at their next physics step
    /// and the call returns [`SimError::Interrupted`] (the episodes are then at different
    /// points, one perhaps part way through its step: reset them before stepping again).
    /// Bad arguments change nothing.
    pub fn step_with(
        &mut self,
        actions: &[Action],
        resets: &[Option<u64>],
        obs: &mut [f64],
        interrupted: &mut dyn FnMut() -> bool,
    ) -> SimResult<Vec<Info>> {
        let n = self.tasks.len();
        if actions.len() != n || resets.len() != n {
            let got = format!("{} actions and {} resets", actions.len(), resets.len());
            return Err(SimError::invalid("actions", &format!("{n} actions and {n} resets"), got));
        }
        let len = self.tasks.first().map_or(0, GradingTask::observation_len);
        if obs.len() != n * len {
            let expected = format!("room for {n} observations of {len} values");
            return Err(SimError::invalid("obs", &expected, obs.len()));
        }
        self.changing(None, |b| b.step_jobs(actions, resets, obs, len, interrupted))
    }

    /// The parallel part of [`Self::step_with`], its arguments checked.
    fn step_jobs(
        &mut self,
        actions: &[Action],
        resets: &[Option<u64>],
        obs: &mut [f64],
        len: usize,
        interrupted: &mut dyn FnMut() -> bool,
    ) -> SimResult<Vec<Info>> {
        let n = self.tasks.len();
        let mut infos: Vec<Option<Info>> = (0..n).map(|_| None).collect();
        let jobs: Vec<Job> = self
            .tasks
            .iter_mut()
            .zip(self.seeds.iter_mut())
            .zip(actions.iter().zip(resets))
            .zip(obs.chunks_mut(len.max(1)).zip(infos.iter_mut()))
            .map(|(((task, seed), (&action, &reset)), (obs, info))| Job {
                task,
                seed,
                action,
                reset,
                obs,
                info,
            })
            .collect();
        let done = run_parallel(self.helpers.as_ref(), jobs, interrupted, |job, stop| {
            match job.reset {
                Some(seed) => {
                    job.task.reset(seed);
                    *job.seed = seed;
                }
                None => {
                    if job.task.step_until(job.action, stop).is_none() {
                        return;
                    }
                }
            }
            job.task.observe(job.obs);
            *job.info = Some(job.task.info());
        });
        if !done {
            return Err(SimError::Interrupted);
        }
        Ok(infos.into_iter().flatten().collect())
    }

    /// Every episode's info now.
    pub fn infos(&self) -> Vec<Info> {
        self.tasks.iter().map(GradingTask::info).collect()
    }

    /// Writes every observation into `obs`.
    pub fn observe(&self, obs: &mut [f64]) {
        let len = self.tasks.first().map_or(0, GradingTask::observation_len);
        for (t, out) in self.tasks.iter().zip(obs.chunks_mut(len.max(1))) {
            t.observe(out);
        }
    }

    /// What every episode of the batch shares.
    pub fn template(&self) -> &Arc<TaskTemplate> {
        &self.template
    }
}

/// Sets `stop` when the calling thread unwinds from a panic, so the helpers stop too.
struct StopOnPanic<'a>(&'a AtomicBool);

impl Drop for StopOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.store(true, Ordering::Relaxed);
        }
    }
}

/// Runs `work(job, stopped)` for every job: the calling thread takes the next from the
/// front and `helpers` from the back, each as it finishes one. The calling thread asks
/// `interrupted` every [`INTERRUPT_POLL`]: between its jobs, whenever a job of its own
/// asks `stopped` (the task asks before each physics step), and while it waits for the
/// helpers. Once it answers true, `stopped` answers true everywhere, no further job starts,
/// and the result is false once the running ones returned. A panic in `work` reaches the
/// caller after every helper has stopped.
fn run_parallel<J: Send>(
    helpers: Option<&Helpers>,
    jobs: Vec<J>,
    interrupted: &mut dyn FnMut() -> bool,
    work: impl Fn(J, &dyn Fn() -> bool) + Sync,
) -> bool {
    let n = jobs.len();
    let slots: Vec<Mutex<Option<J>>> = jobs.into_iter().map(|j| Mutex::new(Some(j))).collect();
    // The calling thread takes jobs from the front, the helpers from the back.
    let ends = Mutex::new((0usize, n));
    let stop = AtomicBool::new(false);
    let take_at = |front: bool| {
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        let k = {
            let mut e = ends.lock().unwrap_or_else(PoisonError::into_inner);
            if e.0 >= e.1 {
                return None;
            }
            if front {
                e.0 += 1;
                e.0 - 1
            } else {
                e.1 -= 1;
                e.1
            }
        };
        slots[k].lock().unwrap_or_else(PoisonError::into_inner).take()
    };
    let take = || take_at(true);
    let take_back = || take_at(false);
    // The calling thread's own check: `interrupted` once per poll interval, never again
    // once it answered true.
    let interrupted = RefCell::new(interrupted);
    let polled = Cell::new(Instant::now());
    let poll = || {
        if !stop.load(Ordering::Relaxed) && polled.get().elapsed() >= INTERRUPT_POLL {
            polled.set(Instant::now());
            if (interrupted.borrow_mut())() {
                stop.store(true, Ordering::Relaxed);
            }
        }
        stop.load(Ordering::Relaxed)
    };
    let own_share = || {
        let _stop = StopOnPanic(&stop);
        while let Some(job) = take() {
            work(job, &poll);
            poll();
        }
    };
    match helpers {
        Some(helpers) if n > 1 => {
            let helper_stopped = || stop.load(Ordering::Relaxed);
            let body = || {
                while let Some(job) = take_back() {
                    work(job, &helper_stopped);
                }
            };
            helpers.run(
                &body,
                own_share,
                || {
                    let _ = poll();
                },
                INTERRUPT_POLL,
            );
        }
        _ => own_share(),
    }
    !stop.load(Ordering::Relaxed)
}
