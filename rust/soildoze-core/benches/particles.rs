//! Cost of the particles: a 2 m blade pushing a pile of about 5,000 particles, per 1/60 s
//! physics step on one core, beside the particle-free blade step of the same scene.
//!
//! Then the task scenes: one env of SoilDozeParticles-v0 and of SoilDoze-v0 with uniform
//! random actions (the throughput bench's policy), us per env step (4 physics steps), same
//! run.
//!
//! `cargo bench -p soildoze-core --bench particles [-- --env | --variants]` (`--env`: the task
//! scenes only; `--variants`: the task at other particle settings too).
use std::time::Instant;

use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::env::task::GradingTask;
use soildoze_core::rng::Rng;
use soildoze_core::tool::blade::BladePose;
use soildoze_core::world::SoilWorld;

/// Steps the blade at 0.5 m/s, 0.15 m deep, from x = 1 m; returns the mean time of the
/// steps after `warm` (us) and the mean particle count over them.
fn run(scene: &Scene, warm: usize, measured: usize) -> (f64, f64) {
    let mut w = SoilWorld::new(scene, 1, None).unwrap();
    let dt = scene.dt_s;
    let ground = w.grid.sample(1.2, 0.0);
    let mut pose = BladePose { edge: [1.0, 0.0, ground - 0.15], yaw: 0.0, angle: 80f64.to_radians() };
    let v = [0.5, 0.0, 0.0];
    for _ in 0..warm {
        pose.edge[0] += v[0] * dt;
        w.step(pose, v);
    }
    let mut count = 0.0;
    let t0 = Instant::now();
    for _ in 0..measured {
        pose.edge[0] += v[0] * dt;
        w.step(pose, v);
        count += w.particles.as_ref().map_or(0, |p| p.len()) as f64;
    }
    (t0.elapsed().as_secs_f64() * 1e6 / measured as f64, count / measured as f64)
}

/// One env of `scene` (a task scene) stepped with uniform random actions for `steps` env
/// steps, as the Python env does it: each step also builds the info and the observation
/// (what the binding's `Sim.step` returns), and a new episode (seed + 1) starts whenever
/// one ends or after 600 steps (the registered time limit). Returns us per env step, the
/// mean particle count and the episodes begun.
fn env_run(scene: &Scene, steps: usize) -> (f64, f64, usize) {
    let mut rng = Rng::new(0);
    let mut seed = 0;
    let mut task = GradingTask::new(scene, seed, None).unwrap();
    let mut obs = vec![0.0; task.observation_len()];
    let (mut count, mut in_episode, mut keys) = (0.0, 0, 0);
    let t0 = Instant::now();
    for _ in 0..steps {
        let info = task.step([rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)]);
        keys += task.info().entries().len();
        task.observe(&mut obs);
        count += task.world.particles.as_ref().map_or(0, |p| p.len()) as f64;
        in_episode += 1;
        if info.terminated || in_episode == 600 {
            seed += 1;
            task.reset(seed);
            in_episode = 0;
        }
    }
    let t = t0.elapsed().as_secs_f64() * 1e6 / steps as f64;
    assert!(keys > 0 && obs.iter().all(|v| v.is_finite()));
    (t, count / steps as f64, seed as usize + 1)
}

fn main() {
    // `--env`: only the task scenes (for a profiler).
    if !std::env::args().any(|a| a == "--env") {
        blade_runs();
    }
    // About 40 episodes: the particles' cost differs tenfold from episode to episode (0 to
    // 300 particles), and 3,000 steps (10 episodes) gave 62 particles on average where
    // 12,000 give about 100, as the Python env's random seeds do.
    let steps = 12_000;
    let (t_env, _, _) = env_run(&Scene::load("soildoze_v0", &[]).unwrap(), steps);
    let (t_part, n, episodes) = env_run(&Scene::load("soildoze_particles_v0", &[]).unwrap(), steps);
    println!(
        "SoilDoze-v0, random actions: {t_env:.1} us per env step; SoilDozeParticles-v0: {t_part:.1} us \
         ({episodes} episodes, {n:.0} particles on average, {:.2}x SoilDoze-v0's time; {:.2} us per \
         particle per physics step beyond SoilDoze-v0's)",
        t_part / t_env,
        (t_part - t_env) / 4.0 / n
    );
    // `--variants`: the task at other particle settings (radius m, substeps, passes), the
    // first the task's default before 0.07 m x 1 x 1.
    if std::env::args().any(|a| a == "--variants") {
        for (r, subs, iters) in [(0.05, 2, 2), (0.05, 1, 1), (0.06, 1, 1), (0.07, 1, 2), (0.08, 1, 1)] {
            let ov = [
                ("particles.radius_m".to_owned(), OverrideValue::Float(r)),
                ("particles.substeps".to_owned(), OverrideValue::Int(subs)),
                ("particles.iterations".to_owned(), OverrideValue::Int(iters)),
            ];
            let scene = Scene::load("soildoze_particles_v0", &ov).unwrap();
            let (t, n, _) = env_run(&scene, steps);
            println!(
                "  r {r} m, {subs} substeps x {iters} passes: {t:.1} us ({n:.0} particles, {:.2}x SoilDoze-v0)",
                t / t_env
            );
        }
    }
}

/// The blade pushing a growing pile, at three solver settings, beside the plain step.
fn blade_runs() {
    let plain = Scene::load("blade_default", &[]).unwrap();
    // Merging off so that the pile in front of the blade keeps growing: the figure is the
    // cost of pushing the particles, not of merging them away.
    let with = |subs: i64, iters: i64| {
        let ov = [
            ("particles.merge".into(), OverrideValue::Bool(false)),
            ("particles.substeps".into(), OverrideValue::Int(subs)),
            ("particles.iterations".into(), OverrideValue::Int(iters)),
        ];
        Scene::load("blade_particles", &ov).unwrap()
    };
    let (t_plain, _) = run(&plain, 300, 300);
    println!("blade step without particles: {t_plain:.1} us per 1/60 s step");
    // 0.15 m x 2 m at 0.5 m/s carves about 1,300 particles a second (r = 25 mm, the
    // loose soil bulks): over steps 150 to 270 there are about 5,000 on average.
    for (subs, iters) in [(2, 2), (1, 2), (1, 1)] {
        let (t_parts, n) = run(&with(subs, iters), 150, 120);
        println!(
            "blade step pushing {n:.0} particles ({subs} substeps x {iters} passes): {t_parts:.1} us per \
             1/60 s step ({:.1} us for the particles, {:.2} us per particle)",
            t_parts - t_plain,
            (t_parts - t_plain) / n
        );
    }
}
