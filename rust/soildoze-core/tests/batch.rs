//! The native vector env's batch: an interrupted call stops part way and says the batch
//! wants a reset; after one it steps as a fresh batch does.

use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::env::task::Action;
use soildoze_core::env::TaskBatch;
use soildoze_core::SimError;

/// SoilDoze-v0 with 1,000 physics steps per env step: 16 sub-envs' step is a few hundred
/// ms of work for one thread, ten times the first poll's 25 ms.
fn long_steps() -> Scene {
    Scene::load("soildoze_v0", &[("task.frame_skip".into(), OverrideValue::Int(1000))]).unwrap()
}

#[test]
fn an_interrupted_batch_step_stops_part_way_and_wants_a_reset() {
    let scene = long_steps();
    let n = 16;
    let mut batch = TaskBatch::new(&scene, n, 0, 1, None).unwrap();
    let len = batch.tasks[0].observation_len();
    let mut obs = vec![0.0; n * len];
    let actions = vec![Action::from([-0.5, 0.2]); n];
    let mut asked = 0;
    let r = batch.step_with(&actions, &vec![None; n], &mut obs, &mut || {
        asked += 1;
        true
    });
    assert_eq!(r.unwrap_err(), SimError::Interrupted);
    assert_eq!(asked, 1, "asked again after it answered");
    assert!(batch.needs_reset());
    // The workers took the sub-envs in order and stopped: the last never started.
    let started: Vec<usize> = batch.tasks.iter().map(|t| t.actions().len()).collect();
    assert_eq!(started[n - 1], 0, "{started:?}");
    // A partial reset leaves the flag; a full one clears it, and the batch steps as a
    // fresh one does.
    batch.reset_some(&[0], &[5]).unwrap();
    assert!(batch.needs_reset());
    let seeds: Vec<u64> = (0..n as u64).map(|i| 100 + i).collect();
    batch.reset_all(&seeds).unwrap();
    assert!(!batch.needs_reset());
    let mut fresh = TaskBatch::new(&scene, n, 100, 2, None).unwrap();
    let mut obs2 = vec![0.0; n * len];
    let acts: Vec<Action> = (0..n).map(|i| Action::from([0.1 * i as f64 / n as f64, 0.0])).collect();
    let a = batch.step(&acts, &vec![None; n], &mut obs).unwrap();
    let b = fresh.step(&acts, &vec![None; n], &mut obs2).unwrap();
    assert_eq!(
        obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        obs2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
}

#[test]
fn a_batch_step_that_is_never_interrupted_equals_its_sub_envs_stepped_alone() {
    // Resets first, then steps, shared out one index at a time over 3 workers: each
    // sub-env's result is the one it gets alone.
    let scene = Scene::load("soildoze_blade_v0", &[]).unwrap();
    let n = 7;
    let mut batch = TaskBatch::new(&scene, n, 40, 3, None).unwrap();
    let len = batch.tasks[0].observation_len();
    let mut obs = vec![0.0; n * len];
    let resets: Vec<Option<u64>> =
        (0..n).map(|i| if i % 3 == 1 { Some(90 + i as u64) } else { None }).collect();
    let actions: Vec<Action> = (0..n).map(|i| Action::from([i as f64 / n as f64 - 0.5, 0.1])).collect();
    let mut asked = 0;
    let infos = batch.step_with(&actions, &resets, &mut obs, &mut || {
        asked += 1;
        false
    });
    let infos = infos.unwrap();
    assert!(!batch.needs_reset());
    for i in 0..n {
        let mut alone =
            soildoze_core::GradingTask::new(&scene, resets[i].unwrap_or(40 + i as u64), None).unwrap();
        if resets[i].is_none() {
            alone.step(actions[i]);
        }
        let mut o = vec![0.0; len];
        alone.observe(&mut o);
        assert_eq!(&obs[i * len..(i + 1) * len], &o[..], "sub-env {i}");
        assert_eq!(format!("{:?}", infos[i]), format!("{:?}", alone.info()), "sub-env {i}");
        assert_eq!(batch.seeds[i], resets[i].unwrap_or(40 + i as u64));
    }
}
