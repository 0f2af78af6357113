//! The native vector env's batch step without Python: SoilDoze-v0's 8 sub-envs stepped by
//! 1 and 2 threads, in the same run, best of 5 windows each, episodes reset as they end
//! (as the vector env's autoreset does), and one sub-env's reset: `cargo bench -p
//! soildoze-core --bench batch`.
//! What `python -m soildoze.research.bench` measures on top is the binding and Python.
use std::hint::black_box;
use std::time::Instant;

use soildoze_core::config::Scene;
use soildoze_core::env::task::Action;
use soildoze_core::env::TaskBatch;

fn per_call_us(scene: &Scene, n: usize, threads: usize) -> f64 {
    let mut batch = TaskBatch::new(scene, n, 0, threads, None).unwrap();
    let len = batch.tasks[0].observation_len();
    let mut obs = vec![0.0; n * len];
    let mut best = f64::INFINITY;
    let mut seed = 1000;
    // Steps since each episode's reset: the vector env truncates at the task's limit.
    let limit = 600;
    let mut elapsed = vec![0usize; n];
    for window in 0..6 {
        let calls = 400;
        let t = Instant::now();
        for k in 0..calls {
            // A slow, varied cut: the lift oscillates, the pitch holds.
            let lift = ((k as f64) * 0.05).sin() * 0.3 - 0.1;
            let actions = vec![Action::from([lift, 0.0]); n];
            let resets: Vec<Option<u64>> = batch
                .tasks
                .iter()
                .zip(elapsed.iter_mut())
                .map(|(t, e)| {
                    *e += 1;
                    (t.last().terminated || *e > limit).then(|| {
                        *e = 0;
                        seed += 1;
                        seed
                    })
                })
                .collect();
            black_box(batch.step(&actions, &resets, &mut obs).unwrap());
        }
        if window > 0 {
            best = best.min(t.elapsed().as_secs_f64() / calls as f64);
        }
    }
    best * 1e6
}

/// One episode's reset (the terrain drawn, the world built, the machine placed), best of
/// 5 windows: a reset is one sub-env's job in the batch step that autoresets it, and a
/// job longer than the others' leaves the other thread waiting.
fn reset_us(scene: &Scene) -> f64 {
    let mut batch = TaskBatch::new(scene, 1, 0, 1, None).unwrap();
    let mut best = f64::INFINITY;
    for window in 0..6 {
        let calls = 200;
        let t = Instant::now();
        for k in 0..calls {
            batch.reset_one(0, 5000 + k).unwrap();
        }
        if window > 0 {
            best = best.min(t.elapsed().as_secs_f64() / calls as f64);
        }
    }
    best * 1e6
}

fn main() {
    let scene = Scene::load("soildoze_v0", &[]).unwrap();
    let n = 8;
    let reset = reset_us(&scene);
    let one = per_call_us(&scene, n, 1);
    let two = per_call_us(&scene, n, 2);
    println!("SoilDoze-v0, {n} sub-envs, 1 thread   {one:>8.1} us per batch step");
    println!("SoilDoze-v0, {n} sub-envs, 2 threads  {two:>8.1} us per batch step");
    println!("speed-up                             {:>8.2}x", one / two);
    println!("one sub-env's reset                  {reset:>8.1} us");
}
