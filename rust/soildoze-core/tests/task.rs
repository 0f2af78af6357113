//! The grading task with each carrier: the scripted feedback on the edge's height grades
//! the lane, stays finite and loses no soil; the compact track loader stalls where the
//! point-mass carrier's drawbar pull would too.

use soildoze_core::config::{OverrideValue, Scene};
use soildoze_core::env::task::{GradingTask, PROPRIO_LEN};
use soildoze_core::vehicle::Part;

/// The scripted law of `soildoze.grade_controller`: lift against the edge's height above
/// the target, pitch back to zero.
fn scripted(obs: &[f64]) -> [f64; 2] {
    let p = obs.len() - PROPRIO_LEN;
    [(-obs[p + 1] / 0.1).clamp(-1.0, 1.0), (-obs[p + 2] / 0.2).clamp(-1.0, 1.0)]
}

/// SoilDoze-v0's scene (the compact track loader), or SoilDozeBlade-v0's (the point-mass
/// carrier).
fn load(machine: bool) -> Scene {
    Scene::load(if machine { "soildoze_v0" } else { "soildoze_blade_v0" }, &[]).unwrap()
}

/// Runs an episode (at most 600 steps) and returns (return, final RMS error, steps).
fn episode(machine: bool, seed: u64, policy: impl Fn(&[f64]) -> [f64; 2]) -> (f64, f64, usize) {
    let scene = load(machine);
    let mut task = GradingTask::new(&scene, seed, None).unwrap();
    let total0 = task.ledger().total();
    let mut obs = vec![0.0; task.observation_len()];
    let mut ret = 0.0;
    for step in 0..600 {
        task.observe(&mut obs);
        assert!(obs.iter().all(|v| v.is_finite()), "non-finite observation at step {step}");
        let info = task.step(policy(&obs));
        let r = info.reward.total();
        assert!(r.is_finite());
        ret += r;
        let drift = (info.ledger.total() - total0).abs();
        assert!(drift < 1e-9 * total0, "ledger drifted by {drift} m^3");
        if info.terminated {
            return (ret, info.rms_error, step + 1);
        }
    }
    (ret, task.last().rms_error, 600)
}

#[test]
fn the_scripted_grader_grades_the_lane_with_either_carrier() {
    for scene in [true, false] {
        for seed in 0..3 {
            let (_, rms0, _) = episode(scene, seed, |_| [1.0, 0.0]);
            let (ret, rms, steps) = episode(scene, seed, scripted);
            eprintln!(
                "machine {scene} seed {seed}: return {ret:.3}, rms {rms:.4} (raised blade {rms0:.4}), {steps} steps"
            );
            assert!(ret > 0.2, "machine {scene} seed {seed}: return {ret}");
            assert!(rms < 0.7 * rms0, "machine {scene} seed {seed}: rms {rms} vs {rms0} untouched");
        }
    }
}

#[test]
fn the_machine_carries_the_blade_along_the_lane() {
    let task = GradingTask::new(&load(true), 0, None).unwrap();
    let has_tracks = |t: &GradingTask| t.carrier().outlines().0.iter().any(|(p, _)| *p == Part::Track);
    assert!(has_tracks(&task), "the CTL scene's carrier is the loader");
    let edge = task.carrier().edge();
    assert!((edge[0] - task.config.lane_start_x_m).abs() < 1e-3, "edge starts at x = {}", edge[0]);
    let above = edge[2] - task.world.grid.sample(edge[0], edge[1]);
    assert!((above - task.config.start_edge_height_m).abs() < 1e-3, "edge starts {above} m above the ground");
    let point = GradingTask::new(&load(false), 0, None).unwrap();
    assert!(!has_tracks(&point));
    // `vehicle = false` takes the machine out of a scene that has one.
    let off = [("vehicle".to_string(), OverrideValue::Bool(false))];
    let bare = GradingTask::new(&Scene::load("soildoze_v0", &off).unwrap(), 0, None).unwrap();
    assert!(!has_tracks(&bare));
}

#[test]
fn grade_errors_are_the_sums_over_every_lane_cell() {
    for machine in [true, false] {
        let mut task = GradingTask::new(&load(machine), 4, None).unwrap();
        for _ in 0..120 {
            task.step([-0.5, 0.1]); // dig in, so the lane holds a cut and a pile's spill
        }
        let (volume, rms) = task.grade_errors();
        // The lane by its definition, cell by cell: centres within the lane and the blade.
        let g = &task.world.grid;
        let c = &task.config;
        let half = 0.5 * task.world.blade.width;
        let (mut abs, mut sq, mut n) = (0.0, 0.0, 0usize);
        for iy in 0..g.ny() {
            for ix in 0..g.nx() {
                let [x, y] = g.cell_center(ix, iy);
                if x >= c.lane_start_x_m && x <= c.lane_end_x_m && y.abs() <= half {
                    let e = g.height(g.index(ix, iy)) - c.target_height_m;
                    (abs, sq, n) = (abs + e.abs(), sq + e * e, n + 1);
                }
            }
        }
        let (v0, r0) = (abs * g.cell_area(), (sq / n as f64).sqrt());
        assert!(n > 1000 && v0 > 0.1, "machine {machine}: {n} cells, {v0} m^3");
        assert!((volume - v0).abs() <= 1e-12 * v0, "machine {machine}: {volume} vs {v0}");
        assert!((rms - r0).abs() <= 1e-12 * r0, "machine {machine}: {rms} vs {r0}");
    }
}

#[test]
fn every_task_value_is_checked_and_the_error_names_its_key() {
    let cases: [(&str, OverrideValue); 7] = [
        ("task.pitch_limit_rad", OverrideValue::Float(-1.0)),
        ("task.target_height_m", OverrideValue::Float(f64::NAN)),
        ("task.effort_penalty", OverrideValue::Float(f64::NAN)),
        ("task.lane_end_x_m", OverrideValue::Float(f64::INFINITY)),
        ("task.frame_skip", OverrideValue::Int(0)),
        ("task.map_ahead", OverrideValue::Int(0)),
        ("task.stall_steps", OverrideValue::Int(0)),
    ];
    for (key, value) in cases {
        let err = Scene::load("soildoze_v0", &[(key.to_string(), value.clone())]).unwrap_err();
        match &err {
            soildoze_core::SimError::Scene { field, message, .. } => {
                assert_eq!(field, key, "{key} = {value:?}: {message}");
                assert!(message.starts_with("expected"), "{key}: {message}");
            }
            other => panic!("{key}: expected a scene error, got {other:?}"),
        }
    }
    // The defaults pass.
    assert!(Scene::load("soildoze_v0", &[]).is_ok());
}

#[test]
fn a_scene_extends_its_base_and_states_only_what_differs() {
    let base = Scene::load("soildoze_v0", &[]).unwrap();
    let blade = Scene::load("soildoze_blade_v0", &[]).unwrap();
    assert!(base.vehicle.is_some() && blade.vehicle.is_none(), "vehicle = false removes the machine");
    assert_eq!((blade.grid.length_m, blade.grid.origin_m, blade.blade.width_m), (20.0, [0.0, -2.0], 2.0));
    assert_eq!((blade.grid.width_m, blade.grid.cell_size_m), (base.grid.width_m, base.grid.cell_size_m));
    assert_eq!(
        (&blade.task, &blade.terrain, &blade.soil, &blade.fee),
        (&base.task, &base.terrain, &base.soil, &base.fee)
    );
    let particles = Scene::load("soildoze_particles_v0", &[]).unwrap();
    assert_eq!(particles.name, "soildoze_particles_v0");
    assert!(particles.particles.is_some() && particles.vehicle == base.vehicle);
    // Overrides apply over the merged scene.
    let ov = [("task.speed_m_s".to_string(), OverrideValue::Float(0.5))];
    assert_eq!(Scene::load("soildoze_blade_v0", &ov).unwrap().task.unwrap().speed_m_s, 0.5);
    // A cycle of scenes extending each other is refused, naming `extends`.
    let dir = std::env::temp_dir().join(format!("soildoze_extends_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a.toml"), dir.join("b.toml"));
    std::fs::write(&a, format!("extends = {:?}\nname = \"a\"\n", b.to_string_lossy())).unwrap();
    std::fs::write(&b, format!("extends = {:?}\nname = \"b\"\n", a.to_string_lossy())).unwrap();
    let err = Scene::load(&a.to_string_lossy(), &[]).unwrap_err();
    std::fs::remove_dir_all(&dir).unwrap();
    match err {
        soildoze_core::SimError::Scene { field, message, .. } => {
            assert_eq!(field, "extends");
            assert!(message.contains("cycle"), "{message}");
        }
        other => panic!("expected a scene error, got {other:?}"),
    }
}

#[test]
fn a_replayed_episode_is_the_original_bit_for_bit() {
    for machine in [true, false] {
        let scene = load(machine);
        let mut task = GradingTask::new(&scene, 11, None).unwrap();
        // Out-of-range commands are logged clipped; the replay steps what was applied.
        let actions = (0..40).map(|k| [((k * 7 % 11) as f64 - 5.0) / 3.0, ((k % 5) as f64 - 2.0) / 2.0]);
        for a in actions {
            task.step(a);
        }
        assert_eq!(task.seed(), 11);
        assert_eq!(task.actions().len(), 40);
        assert!(task.actions().iter().flat_map(|a| a.as_slice()).all(|v| (-1.0..=1.0).contains(v)));
        let mut copy = GradingTask::replay(&scene, task.seed(), task.actions(), None).unwrap();
        let (mut a, mut b) = (vec![0.0; task.observation_len()], vec![0.0; task.observation_len()]);
        for k in 0..20 {
            task.observe(&mut a);
            copy.observe(&mut b);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "machine {machine}: observation {k} differs");
            let (sa, sb) = (task.step([0.3, -0.1]), copy.step([0.3, -0.1]));
            assert_eq!(sa.reward.total().to_bits(), sb.reward.total().to_bits());
        }
        assert_eq!(task.world.grid.surface(), copy.world.grid.surface());
    }
}

#[test]
fn a_soil_that_is_neither_a_preset_nor_a_file_names_both_forms() {
    let mut scene = load(true);
    scene.replace_soil("mud");
    let err = GradingTask::new(&scene, 0, None).expect_err("mud is no soil").to_string();
    for part in
        ["mud: material:", "clay, gravel, loam, sand", "path of a material TOML file", "no file at mud"]
    {
        assert!(err.contains(part), "{part:?} not in {err:?}");
    }
}

/// Everything of two episodes that their state shows: the grid, the observation, the info,
/// the ledger, the seed and the actions.
fn assert_same_episode(a: &GradingTask, b: &GradingTask, what: &str) {
    assert_eq!(a.world.grid, b.world.grid, "{what}: grids differ");
    let (mut oa, mut ob) = (vec![0.0; a.observation_len()], vec![0.0; b.observation_len()]);
    a.observe(&mut oa);
    b.observe(&mut ob);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&oa), bits(&ob), "{what}: observations differ");
    // Debug text: NaN entries (no soil under an edge off the grid) compare equal there.
    assert_eq!(format!("{:?}", a.info()), format!("{:?}", b.info()), "{what}: infos differ");
    assert_eq!(a.ledger(), b.ledger(), "{what}: ledgers differ");
    assert_eq!((a.seed(), a.actions()), (b.seed(), b.actions()), "{what}: records differ");
}

#[test]
fn a_reset_in_place_is_a_fresh_episode_bit_for_bit() {
    let with = |name: &str, ov: &[(&str, OverrideValue)]| {
        let ov: Vec<(String, OverrideValue)> = ov.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
        Scene::load(name, &ov).unwrap()
    };
    let scenes = [
        ("the loader", load(true)),
        ("the point mass", load(false)),
        (
            "erosion and compaction",
            with(
                "soildoze_v0",
                &[("erosion", OverrideValue::Bool(true)), ("compaction", OverrideValue::Bool(true))],
            ),
        ),
        (
            "random soils",
            with("soildoze_v0", &[("task.random_soils", OverrideValue::Str("sand,clay,gravel".into()))]),
        ),
        ("particles", with("soildoze_particles_v0", &[])),
    ];
    for (what, scene) in &scenes {
        let mut task = GradingTask::new(scene, 3, None).unwrap();
        for k in 0..40 {
            task.step([-0.8, if k % 2 == 0 { 0.3 } else { -0.3 }]); // dig: cuts, a pile, spill
        }
        for seed in [8, 9, 3] {
            task.reset(seed);
            let mut fresh = GradingTask::new(scene, seed, None).unwrap();
            assert_same_episode(&task, &fresh, &format!("{what}, seed {seed}, after the reset"));
            for k in 0..25 {
                let a = [((k * 7 % 11) as f64 - 5.0) / 5.0, ((k % 5) as f64 - 2.0) / 2.0];
                task.step(a);
                fresh.step(a);
            }
            assert_same_episode(&task, &fresh, &format!("{what}, seed {seed}, 25 steps on"));
        }
        let mut replayed = GradingTask::new(scene, 0, None).unwrap();
        replayed.replay_in_place(task.seed(), task.actions());
        assert_same_episode(&task, &replayed, &format!("{what}: replayed in place"));
    }
}
